"""The paper's scenarios on the in-process campus: what issue 2 says the product must show."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from campus_time import MIDNIGHT, scenario_schedule

from leader_console.simulation.kpi import event_kpis
from leader_console.simulation.simulate import Campus, SimulationOptions, SimulationResult, simulate


def run(campus: Campus, scenario: str, **options: Any) -> tuple[SimulationResult, dict[str, Any]]:
    # the leader still recovers after the event; simulating only its first 30 min keeps these
    # tests quick (simulation/test_rebound.py follows the recovery to its end)
    options.setdefault("follow_recovery", False)
    result = simulate(campus, scenario_schedule(scenario), SimulationOptions(**options))
    return result, event_kpis(result, scenario)


def test_paper_mode_noise_free_meets_scenario_a_in_consensus(campus: Campus) -> None:
    result, kpis = run(campus, "A", mode="paper")
    assert kpis["commitment"]["rms_error_kw"] < 1.0
    assert kpis["step_s"] == 1.0  # the explicit discretization needs the faster loop
    assert kpis["comfort"]["consensus_gap_max_settled"] < 2e-3
    # observers converge: after settling the observer error is small against the signal
    assert kpis["observer"]["rate_error_max_per_s"] < 0.2 * np.abs(result.reference[:, 1]).max()


# ε spread limit under realistic sensors: the consensus modes stay below 0.001, the equal cut
# (open-loop) exceeds it 2.7× (B), 7.7× (A) and 20× (C): see the test after the next
SPREAD_LIMIT = 0.005


@pytest.mark.parametrize("scenario", ["A", "B", "C"])
@pytest.mark.parametrize(("condition", "limit_pct", "spread"), [
    ({"sensor_noise": 0.01}, 1.0, SPREAD_LIMIT),
    ({"quantization": 0.1}, 1.5, SPREAD_LIMIT),
    # with wrong R and C each building's ε̂ drifts from its true ε: consensus holds on what
    # the buildings believe, the true comfort indices spread a little more
    ({"model_error": 0.15, "sensor_noise": 0.01}, 2.0, 0.03),
])
def test_default_mode_under_realistic_sensors(campus: Campus, scenario: str,
                                              condition: dict[str, float],
                                              limit_pct: float, spread: float) -> None:
    _, kpis = run(campus, scenario, **condition)
    assert kpis["mode"] == "meter-campus"
    assert kpis["commitment"]["rms_error_pct"] <= limit_pct, kpis["commitment"]
    assert kpis["comfort"]["comfort_spread_max"] < spread


@pytest.mark.parametrize("scenario", ["A", "B", "C"])
def test_the_equal_cut_fails_the_spread_limit_by_a_margin(campus: Campus, scenario: str
                                                          ) -> None:
    _, kpis = run(campus, scenario, mode="open-loop", sensor_noise=0.01)
    assert kpis["comfort"]["comfort_spread_max"] > 2.5 * SPREAD_LIMIT


def test_shares_follow_thermal_flexibility_not_equal_fractions(campus: Campus) -> None:
    _, kpis = run(campus, "A", sensor_noise=0.01)
    shares = np.array([b["reduction_share"] for b in kpis["buildings"].values()])
    flexibility = campus.params.flexibility / campus.params.flexibility.sum()
    np.testing.assert_allclose(shares, flexibility, atol=0.02)
    assert np.abs(shares - 1 / 6).max() > 0.1
    _, open_loop = run(campus, "A", mode="open-loop", sensor_noise=0.01)
    equal = np.array([b["reduction_share"] for b in open_loop["buildings"].values()])
    np.testing.assert_allclose(equal, 1 / 6, atol=0.01)
    # the equal cut spreads comfort use far more than consensus does
    assert open_loop["comfort"]["comfort_spread_max"] > 3 * kpis["comfort"]["comfort_spread_max"]


def test_paper_mode_breaks_down_under_sensor_noise(campus: Campus) -> None:
    """The information bottleneck (docs/design.md), measured (docs/reproduction.md)."""
    _, paper = run(campus, "A", mode="paper", sensor_noise=0.01)
    _, ours = run(campus, "A", sensor_noise=0.01)
    assert paper["commitment"]["rms_error_kw"] > 10 * ours["commitment"]["rms_error_kw"]
    # the noisy δ̂ drives the actuators bang-bang between the ramp limits
    variation = paper["actuation"]["power_variation_kw_per_h"]
    assert variation > 5 * ours["actuation"]["power_variation_kw_per_h"]


def test_scenario_b_revision_and_c_second_stage_take_effect(campus: Campus) -> None:
    result, _ = run(campus, "B")
    reduction = (result.counterfactual - result.power).sum(axis=1)
    t = result.time
    at = lambda clock: reduction[np.searchsorted(t, MIDNIGHT + clock)]  # noqa: E731
    assert abs(at(16.5 * 3600) - 100) < 3
    result, _ = run(campus, "C")
    reduction = (result.counterfactual - result.power).sum(axis=1)
    t = result.time
    assert abs(reduction[np.searchsorted(t, MIDNIGHT + 16.9 * 3600)] - 300) < 3
    assert abs(reduction[np.searchsorted(t, MIDNIGHT + 17.9 * 3600)] - 500) < 3
    # after the event the recovery draws up to its cap (250 kW) above baseline
    assert -250 <= reduction[np.searchsorted(t, MIDNIGHT + 18.4 * 3600)] < -230


def test_same_seed_same_result(campus: Campus) -> None:
    a, _ = run(campus, "A", sensor_noise=0.01, seed=7)
    b, _ = run(campus, "A", sensor_noise=0.01, seed=7)
    np.testing.assert_array_equal(a.power, b.power)
