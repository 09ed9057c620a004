"""ConsensusCore never lets a non-finite measurement into its state, nor disables the guard."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from edge_agent.core.consensus import ConsensusCore, PlanReference, initial_row
from edge_agent.core.finite import LastFinite
from edge_agent.core.modes import get_mode
from leader_console.simulation.simulate import Campus


def core_for_b3(campus: Campus, mode: str) -> ConsensusCore:
    model = campus.params.subset([3])  # B3: 25 ± 2 °C, guard 1 °C beyond the band
    return ConsensusCore(model, campus.graph.in_edges([3]), get_mode(mode), campus.control,
                         source_ramp_limit=campus.params.ramp_limit[[1]], campus_size=6)


def test_last_finite_holds_and_counts() -> None:
    held = LastFinite(np.array([1.0, 2.0]))
    assert_allclose(held.hold(np.array([np.nan, 5.0])), [1.0, 5.0])
    assert_allclose(held.hold(np.array([3.0, np.inf])), [3.0, 5.0])
    assert_allclose(held.hold(np.array([-np.inf, -np.inf])), [3.0, 5.0])
    assert list(held.rejected) == [2, 2] and held.total_rejected == 4
    assert_allclose(held.hold(7.0), [7.0, 7.0])  # a scalar broadcasts


@pytest.mark.parametrize("mode", ["meter-campus", "paper", "sta-input", "fd-lowpass"])
def test_nan_readings_never_reach_the_observer_state(campus: Campus, mode: str) -> None:
    core = core_for_b3(campus, mode)
    neighbour = np.array([initial_row(0.5)])
    power = np.array([100.0])
    readings = [25.0, 25.01, np.nan, np.inf, -np.inf, 25.02, np.nan, 25.0]
    for theta in readings:
        result = core.step(np.array([theta]), power, 30.0, neighbour, PlanReference())
        assert np.all(np.isfinite(result.ramp)), (mode, theta)
        assert np.all(np.isfinite(result.shared)), (mode, theta)
        assert np.all(np.isfinite(core.estimate)), (mode, theta)
        assert np.all(np.isfinite(core.power_observer.comfort_estimate))
        assert np.all(np.isfinite(core.power_observer.bias))
    assert core.held_temperature.total_rejected == 4
    # a non-finite power reading or ambient is held the same way
    core.step(np.array([25.0]), np.array([np.nan]), float("nan"), neighbour, PlanReference())
    assert core.held_power.total_rejected == 1 and core.held_ambient.total_rejected == 1
    assert np.all(np.isfinite(core.estimate))


def test_a_nan_temperature_does_not_turn_the_comfort_guard_off(campus: Campus) -> None:
    core = core_for_b3(campus, "meter")
    neighbour = np.array([initial_row(0.5)])
    power = np.array([100.0])
    step = lambda theta: core.step(np.array([theta]), power, 30.0, neighbour,  # noqa: E731
                                   PlanReference())
    step(25.0)
    assert step(28.2).guard[0] == 1  # too warm: cool at full ramp
    for bad in (np.nan, np.inf, np.nan):
        result = step(bad)
        assert result.guard[0] == 1, bad  # held on the last finite reading (28.2 °C)
        assert_allclose(result.ramp, core.model.ramp_limit)
    assert step(26.9).guard[0] == 0  # back inside the band: released as before
    # the first reading of all non-finite: the setpoint is assumed, nothing is switched on
    fresh = core_for_b3(campus, "meter")
    assert fresh.step(np.array([np.nan]), power, 30.0, neighbour, PlanReference()).guard[0] == 0


def test_a_neighbours_non_finite_row_is_dropped_like_a_stale_one(campus: Campus) -> None:
    core = core_for_b3(campus, "meter")
    power = np.array([100.0])
    bad = np.array([[np.nan, 0.0, 0.0, 1.0]])
    result = core.step(np.array([25.0]), power, 30.0, bad, PlanReference())
    assert result.isolated[0]  # its only source has no usable data: back to baseline
    assert np.all(np.isfinite(result.ramp)) and np.all(np.isfinite(core.estimate))
