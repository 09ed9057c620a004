"""Fail-safe semantics of the control core: stale neighbours, isolation, the comfort guard."""

from __future__ import annotations

import numpy as np
from campus_time import at, scenario_schedule
from numpy.testing import assert_allclose

from edge_agent.core.consensus import ConsensusCore, PlanReference, initial_row
from edge_agent.core.modes import get_mode
from leader_console.simulation.kpi import day_of_baseline
from leader_console.simulation.simulate import Campus, Outage, SimulationOptions, simulate

T16 = at("16:00")


def test_renormalized_weights_keep_the_in_degree(campus: Campus) -> None:
    edges = campus.graph.in_edges()
    alive = np.array([e != "B3" for e in edges.sources])  # B3's data goes stale
    live, isolated = edges.with_alive(alive)
    degree = np.bincount(live.target, weights=live.weight, minlength=6) + live.pin
    b4, b5 = campus.graph.ids.index("B4"), campus.graph.ids.index("B5")
    assert_allclose(degree[b4], edges.degree[b4])  # B4 now leans on B2 alone, weight 2
    assert not isolated.any()
    dead = np.array([e != "B1" for e in edges.sources])
    _, isolated = edges.with_alive(dead)
    assert list(np.flatnonzero(isolated)) == [campus.graph.ids.index("B3")]
    assert not isolated[b5]


def test_isolated_follower_returns_to_its_baseline_at_its_ramp_limit(campus: Campus) -> None:
    """B3 hears only B1; B1's data stops at 16:20: B3 must go back to baseline, ramp-limited,
    while B5 (three hops down, through B4 that also hears B2) keeps following the leader."""
    result = simulate(campus, scenario_schedule("A"), SimulationOptions(
        outages=(Outage("B1", T16 + 1200),)))
    b3 = campus.graph.ids.index("B3")
    t = result.time
    assert result.isolated[t >= T16 + 1200, b3].all()
    assert not result.isolated[t < T16 + 1200].any()
    assert result.isolated[t >= T16 + 1200].sum(axis=1).max() == 1  # nobody else
    baseline = day_of_baseline(t, result.power, result.counterfactual, T16)
    reduction = baseline - result.power
    before = reduction[np.searchsorted(t, T16 + 1190), b3]
    assert before > 20  # B3 was carrying its share
    later = reduction[np.searchsorted(t, T16 + 1800), b3]
    assert abs(later) < 1.0  # back at its baseline
    slope = np.abs(np.diff(result.power[:, b3])) / np.diff(t)
    assert slope.max() <= campus.params.ramp_limit[b3] * (1 + 1e-9)
    # B5 still follows (through B4, which still hears B2)
    b5 = campus.graph.ids.index("B5")
    gap = np.abs(result.comfort_index[:, b5] - result.comfort_index[:, 0])
    # B3 publishes that it no longer follows, so B4 leans on B2 alone
    assert gap[(t > T16 + 1800) & (t < T16 + 3500)].max() < 2e-3


def test_comfort_guard_overrides_dr_with_hysteresis(campus: Campus) -> None:
    model = campus.params.subset([3])  # B3: 25 ± 2 °C, guard 1 °C beyond
    edges = campus.graph.in_edges([3])
    core = ConsensusCore(model, edges, get_mode("meter"), campus.control,
                         source_ramp_limit=campus.params.ramp_limit[[1]], campus_size=6)
    neighbour = np.array([initial_row(0.5)])
    power = np.array([100.0])
    results = [core.step(np.array([theta]), power, 30.0, neighbour, PlanReference())
               for theta in (25.0, 28.2, 27.5, 26.9, 25.0, 21.9)]
    guard = [int(r.guard[0]) for r in results]
    assert guard == [0, 1, 1, 0, 0, -1]
    assert_allclose(results[1].ramp, model.ramp_limit)  # full cooling ramp
    assert_allclose(results[5].ramp, -model.ramp_limit)
