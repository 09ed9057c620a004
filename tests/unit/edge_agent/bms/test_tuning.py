"""The setpoint loop's tuning rule (edge_agent/bms/tuning.py): the loop gain at the kick and the
integral's crossover against the dead time, as the rule states them."""

from __future__ import annotations

import math

import pytest
from numpy.testing import assert_allclose

from edge_agent.bms.tuning import (
    INTEGRAL_SHARE,
    PROPORTIONAL_SHARE,
    eq1_kick_kw_per_c,
    setpoint_loop_tuning,
)


def test_the_kick_sets_the_gain_and_the_dead_time_the_integral() -> None:
    # the EnergyPlus medium office: 39 kW shed in the first minutes of a 1 °C step, read 100 s
    # behind
    tuning = setpoint_loop_tuning(39.0, 100.0)
    assert_allclose(tuning.gain_c_per_kw * 39.0, PROPORTIONAL_SHARE)
    assert_allclose(tuning.gain_c_per_kw / tuning.integral_time_s,
                    INTEGRAL_SHARE / (39.0 * 100.0))
    # twice the dead time: the same gain, half the integral rate
    slower = setpoint_loop_tuning(39.0, 200.0)
    assert slower.gain_c_per_kw == tuning.gain_c_per_kw
    assert_allclose(slower.integral_time_s, 2.0 * tuning.integral_time_s)


def test_the_eq1_kick_is_the_first_period_of_an_ideal_thermostat() -> None:
    # 1/g = 24.9 kW/°C, τ = 107 s: the thermostat lands θ on the new setpoint within the minute,
    # (1/g)/(1 − e^{−60/107}) = 58 kW
    assert_allclose(eq1_kick_kw_per_c(24.9, 107.0, 60.0), 24.9 / (1 - math.exp(-60 / 107)))
    assert 57.0 < eq1_kick_kw_per_c(24.9, 107.0, 60.0) < 59.0
    # a slow node (τ ≫ h) kicks by about (1/g)·τ/h; a fast one by 1/g
    assert_allclose(eq1_kick_kw_per_c(4.6, 1620.0, 60.0), 4.6 * 1620.0 / 60.0, rtol=0.02)
    assert_allclose(eq1_kick_kw_per_c(25.0, 1.0, 60.0), 25.0)


@pytest.mark.parametrize(("kick", "dead"), [(0.0, 100.0), (40.0, 0.0), (math.inf, 100.0),
                                             (math.nan, 100.0), (-1.0, 100.0)])
def test_a_bad_kick_or_dead_time_is_refused(kick: float, dead: float) -> None:
    with pytest.raises(ValueError, match="positive and finite"):
        setpoint_loop_tuning(kick, dead)
