"""ReadingGuard: bad readings are counted, held, then the building stops following; it rejoins."""

from __future__ import annotations

import math

import numpy as np
import pytest

from edge_agent.config.campus import CampusConfig
from edge_agent.core.consensus import StepResult
from edge_agent.core.thermal import BuildingParameters
from edge_agent.plant.base import Measurement
from edge_agent.reading_guard import GuardSettings, ReadingGuard, release_ramp

MAX_KW = 350.0
GOOD = Measurement(24.0, 200.0, 30.0)


def moving(k: int) -> Measurement:
    """A healthy, slightly changing reading (noisy sensor)."""
    return Measurement(24.0 + 0.01 * math.sin(k), 200.0 + 0.1 * k, 30.0)


def test_healthy_readings_pass_through() -> None:
    guard = ReadingGuard(MAX_KW)
    for k in range(50):
        verdict = guard.check(moving(k))
        assert verdict.following and verdict.fault is None and not verdict.held
        assert verdict.measurement == moving(k)
    # a noise-free constant reading is fine too: the stuck rule is off by default
    for _ in range(50):
        assert guard.check(GOOD).fault is None
    assert not guard.counts


@pytest.mark.parametrize(("bad", "reason"), [
    (Measurement(math.nan, 200.0, 30.0), "non-finite"),
    (Measurement(24.0, math.inf, 30.0), "non-finite"),
    (Measurement(-math.inf, 200.0, 30.0), "non-finite"),
    (Measurement(24.0, 200.0, math.nan), "non-finite"),
    (Measurement(81.0, 200.0, 30.0), "range"),
    (Measurement(24.0, -1.0, 30.0), "range"),
    (Measurement(24.0, 1.2 * MAX_KW + 1.0, 30.0), "range"),
    (Measurement(24.0, 200.0, 30.0, fault="timeout"), "timeout"),
    (Measurement(math.nan, math.nan, 30.0, fault="unreachable"), "unreachable"),
])
def test_bad_reading_is_held_then_the_building_stops_following(bad: Measurement,
                                                               reason: str) -> None:
    settings = GuardSettings(hold_periods=3, rejoin_periods=2)
    guard = ReadingGuard(MAX_KW, settings)
    guard.check(GOOD)
    for k in range(5):
        verdict = guard.check(bad)
        assert verdict.held and verdict.fault == reason
        assert verdict.measurement.temperature_c == GOOD.temperature_c
        assert verdict.measurement.power_kw == GOOD.power_kw
        assert math.isfinite(verdict.measurement.ambient_c)
        assert verdict.following == (k < settings.hold_periods)
    assert guard.counts == {reason: 5}
    first = guard.check(moving(1))
    assert not first.following and first.fault == reason and not first.held
    assert first.measurement == moving(1)  # good again: used, while rejoining
    assert guard.check(moving(2)).following  # after rejoin_periods good readings


def test_jump_allowance_grows_with_the_periods_since_the_last_good_reading() -> None:
    guard = ReadingGuard(MAX_KW, GuardSettings(max_temperature_step_c=2.0))
    guard.check(GOOD)
    assert guard.check(Measurement(27.0, 200.0, 30.0)).fault == "jump"  # +3 °C in one period
    assert guard.check(Measurement(27.0, 200.0, 30.0)).fault is None  # 3 °C in two: plausible
    assert guard.check(Measurement(27.0, 200.0 + 0.5 * MAX_KW + 1, 30.0)).fault == "jump"
    assert guard.counts == {"jump": 2}


def test_stuck_rule_when_enabled() -> None:
    guard = ReadingGuard(MAX_KW, GuardSettings(stuck_periods=4, hold_periods=1))
    for k in range(10):
        guard.check(moving(k))
    frozen = moving(9)
    verdicts = [guard.check(frozen) for _ in range(6)]
    assert [v.fault for v in verdicts] == [None, None, None, "stuck", "stuck", "stuck"]
    assert [v.following for v in verdicts] == [True] * 4 + [False] * 2
    assert guard.counts == {"stuck": 3}


def test_override_releases_at_once_and_keeps_good_values() -> None:
    guard = ReadingGuard(MAX_KW, GuardSettings(rejoin_periods=3))
    guard.check(GOOD)
    overridden = Measurement(24.5, 180.0, 30.0, fault="override")
    verdict = guard.check(overridden)
    assert not verdict.following and verdict.fault == "override" and not verdict.held
    assert verdict.measurement == Measurement(24.5, 180.0, 30.0)  # the observer keeps tracking
    verdict = guard.check(Measurement(math.nan, 180.0, 30.0, fault="override"))
    assert verdict.held and verdict.measurement.temperature_c == 24.5
    assert [guard.check(moving(k)).following for k in range(3)] == [False, False, True]


def test_no_good_reading_yet_uses_the_nominal_reading() -> None:
    nominal = Measurement(25.0, 150.0, 30.0)
    guard = ReadingGuard(MAX_KW, nominal=lambda ambient: nominal)
    verdict = guard.check(Measurement(math.nan, math.nan, 30.0, fault="timeout"))
    assert not verdict.following and verdict.measurement == nominal
    without = ReadingGuard(MAX_KW).check(Measurement(math.nan, 1.0, 30.0))
    assert math.isnan(without.measurement.temperature_c) and not without.following


def test_release_ramp_guard_first_then_back_to_baseline(campus_config: CampusConfig) -> None:
    model = BuildingParameters.from_config(campus_config.buildings).subset([3])
    limit = float(model.ramp_limit[0])

    def result(guard: int) -> StepResult:
        return StepResult(ramp=np.zeros(1), shared=np.zeros((1, 4)),
                          consensus_estimate=np.zeros((1, 2)), own_state=np.zeros((1, 2)),
                          guard=np.array([guard], dtype=np.int8), isolated=np.zeros(1, bool))

    reading = Measurement(29.0, 100.0, 30.0)
    assert release_ramp(model, result(1), reading, 5.0) == limit
    assert release_ramp(model, result(-1), reading, 5.0) == -limit
    baseline = float(model.counterfactual_power(30.0)[0])
    near = Measurement(25.0, baseline - 1.0, 30.0)
    assert release_ramp(model, result(0), near, 5.0) == pytest.approx(1.0 / 5.0)
    assert release_ramp(model, result(0), Measurement(25.0, 0.0, 30.0), 5.0) == limit
