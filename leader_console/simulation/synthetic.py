"""Random heterogeneous campuses for scale tests (``simulate --synthetic N``).

Buildings are drawn around the ranges of Table 1, the graph is a random spanning tree rooted at
B0 (each building hears one earlier building) plus a few extra edges from earlier buildings, so
Assumption 1 holds and the graph stays acyclic.  The ambient profile and the control design are
the embedded default campus's.
"""

from __future__ import annotations

import numpy as np

from edge_agent.config.campus import CampusConfig, load_campus
from edge_agent.core.graph import CommunicationGraph
from edge_agent.core.thermal import AmbientProfile, BuildingParameters
from leader_console.simulation.simulate import Campus


def synthetic_campus(n: int, seed: int = 0, base: CampusConfig | None = None,
                     extra_edge_fraction: float = 0.2) -> Campus:
    if n < 1:
        raise ValueError("a campus needs at least one building")
    base = base or load_campus()
    rng = np.random.default_rng(seed)
    ids = tuple(f"B{i}" for i in range(n))
    tcl = rng.integers(60, 121, n).astype(np.float64)
    rated = np.full(n, 5.0)
    params = BuildingParameters(
        ids=ids,
        cop=np.full(n, 2.5),
        tolerance=rng.choice([1.0, 2.0, 3.0], n),
        setpoint=rng.choice([23.0, 24.0, 25.0], n),
        resistance=rng.uniform(1.0, 1.5, n),
        capacitance=rng.uniform(7.5, 15.0, n) * 3600.0,
        tcl_count=tcl,
        max_power=tcl * rated,
        ramp_limit=0.1 * tcl * rated / 60.0,
    )
    parents = np.array([int(rng.integers(0, i)) for i in range(1, n)], dtype=np.intp)
    extra = int(extra_edge_fraction * (n - 1))
    extra_targets = rng.integers(2, n, extra) if n > 2 else np.zeros(0, dtype=np.intp)
    extra_sources = np.array([int(rng.integers(0, t)) for t in extra_targets], dtype=np.intp)
    pairs = {(int(s), int(t)) for s, t in zip(parents, range(1, n), strict=True)}
    pairs |= {(int(s), int(t)) for s, t in zip(extra_sources, extra_targets, strict=True)}
    ordered = sorted(pairs, key=lambda st: (st[1], st[0]))
    graph = CommunicationGraph(
        ids=ids, leader=0,
        source=np.array([s for s, _ in ordered], dtype=np.intp),
        target=np.array([t for _, t in ordered], dtype=np.intp),
        weight=np.ones(len(ordered)))
    return Campus(name=f"synthetic-{n}-{seed}", params=params, graph=graph,
                  ambient=AmbientProfile.of_campus(base), control=base.control)
