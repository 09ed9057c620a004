"""Consensus controller eq. (13)–(15): pole placement, closed-loop eigenvalues, saturation."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from edge_agent.core.controller import (
    ControllerGains,
    control_explicit,
    control_implicit,
    saturate,
)
from leader_console.planning.certify import closed_loop_matrix, lyapunov
from leader_console.simulation.simulate import Campus


def design(campus: Campus, slow: float = 1800.0, fraction: float = 0.05
           ) -> tuple[ControllerGains, list[int]]:
    followers = campus.graph.followers
    model = campus.params.subset(followers)
    degree = campus.graph.in_degree()[followers]
    gains = ControllerGains.design(model.a, model.b, degree, model.ramp_limit, 60.0, slow,
                                   fraction)
    return gains, followers


def test_each_buildings_loop_has_the_placed_poles(campus: Campus) -> None:
    gains, followers = design(campus)
    model = campus.params.subset(followers)
    degree = campus.graph.in_degree()[followers]
    for i in range(len(followers)):
        a_i = np.array([[0.0, 1.0], [0.0, model.a[i]]])
        b_i = np.array([[0.0], [model.b[i]]])
        loop = a_i - degree[i] * b_i @ gains.gain[i][None, :]
        assert_allclose(sorted(np.linalg.eigvals(loop).real), [-1 / 60, -1 / 1800], rtol=1e-9)


def test_campus_closed_loop_eigenvalues_are_the_placed_poles(campus: Campus) -> None:
    """Followers' graph is acyclic, so L + D0 is triangular in topological order and eq. (20)'s
    𝒜 has exactly the per-building poles."""
    gains, followers = design(campus)
    model = campus.params.subset(followers)
    laplacian, pinning = campus.graph.paper_matrices()
    closed = closed_loop_matrix(model.a, model.b, gains.gain, laplacian + pinning)
    eig = np.sort(np.linalg.eigvals(closed).real)
    # repeated poles with coupling form Jordan blocks, whose computed eigenvalues move by
    # ~sqrt(machine eps) relative; 1e-4 is far below the 30x gap between the two poles
    assert_allclose(eig, [-1 / 60] * 5 + [-1 / 1800] * 5, rtol=1e-4)
    p = lyapunov(closed, np.eye(10))
    assert_allclose(closed.T @ p + p @ closed, -np.eye(10), atol=1e-6)
    assert np.all(np.linalg.eigvalsh(p) > 0)


def test_saturation_bounds_the_input(campus: Campus) -> None:
    gains, _ = design(campus)
    huge = np.array([[1.0, 1.0]] * 5)
    for fn in (control_explicit, control_implicit):
        u = saturate(fn(gains, huge, np.zeros(5), 5.0), gains.ramp_limit)
        assert np.all(np.abs(u) <= gains.ramp_limit + 1e-15)
        assert np.all(np.abs(u) == gains.ramp_limit)


def test_switching_gain_meets_eq_16_exactly_below_the_campus_bound(campus: Campus) -> None:
    """ρ_i = f·ū_i, so eq. (16) ρ_max < min ū_i holds iff f < min ū / max ū (35/50 here)."""
    for fraction, holds in ((0.05, True), (0.69, True), (0.71, False), (0.95, False)):
        gains, _ = design(campus, fraction=fraction)
        assert_allclose(gains.switching, fraction * gains.ramp_limit, rtol=1e-15)
        assert (np.max(gains.switching) < np.min(gains.ramp_limit)) == holds, fraction


def test_implicit_sign_stops_the_chattering_of_the_explicit_one(campus: Campus) -> None:
    """One building following a fixed neighbour: δ̇1 = δ2, δ̇2 = a δ2 + b d u."""
    gains, followers = design(campus)
    model = campus.params.subset(followers)
    a, b = model.a[:1], model.b[:1]
    h = 5.0
    reversals = {}
    for name, fn in (("explicit", control_explicit), ("implicit", control_implicit)):
        single = ControllerGains(gain=gains.gain[:1], switching=gains.switching[:1],
                                 ramp_limit=gains.ramp_limit[:1],
                                 normalized_rate_gain=gains.normalized_rate_gain[:1])
        delta = np.array([[1e-3, 0.0]])
        inputs = []
        for _ in range(4000):
            u = saturate(fn(single, delta, a, h), single.ramp_limit)
            delta = np.array([[delta[0, 0] + h * delta[0, 1],
                               delta[0, 1] + h * (a[0] * delta[0, 1] + b[0] * u[0])]])
            inputs.append(u[0])
        late = np.sign(np.array(inputs[2000:]))
        reversals[name] = int(np.count_nonzero(late[1:] != late[:-1]))
        assert abs(delta[0, 0]) < 1e-5
    assert reversals["explicit"] > 500
    assert reversals["implicit"] < 5
