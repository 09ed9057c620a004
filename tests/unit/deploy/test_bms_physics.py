"""The virtual BMS's building (deploy/virtual_bms/physics.py) and watchdog against analytic
results."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from deploy.virtual_bms.physics import Thermostat, ThermostatBuilding, thermostat_for
from deploy.virtual_bms.watchdog import HeartbeatWatchdog
from edge_agent.config.campus import CampusConfig
from edge_agent.core.thermal import AmbientProfile, BuildingParameters

AMBIENT_C = 30.0
CONSTANT_AMBIENT = AmbientProfile(np.array([0.0]), np.array([AMBIENT_C]))


def building(campus_config: CampusConfig, building_id: str) -> ThermostatBuilding:
    row = [b for b in campus_config.buildings if b.id == building_id]
    return ThermostatBuilding(BuildingParameters.from_config(row),
                              CONSTANT_AMBIENT, 0.0)


def baseline(b: ThermostatBuilding, setpoint_c: float) -> float:
    """n(θamb − θset)/(ηR): eq. (1) with dθ/dt = 0 at θ = θset."""
    p = b.params
    return float(p.tcl_count[0] * (AMBIENT_C - setpoint_c) / (p.cop[0] * p.resistance[0]))


@pytest.mark.parametrize("building_id", ["B0", "B2", "B3"])
def test_starts_and_stays_at_steady_state(campus_config: CampusConfig, building_id: str) -> None:
    b = building(campus_config, building_id)
    assert_allclose(b.power_kw, baseline(b, b.own_setpoint_c), rtol=1e-12)
    b.MAX_SUBSTEP_S = 10.0
    b.advance(4 * 3600.0, b.own_setpoint_c)
    assert_allclose(b.temperature_c, b.own_setpoint_c, atol=1e-9)
    assert_allclose(b.power_kw, baseline(b, b.own_setpoint_c), rtol=1e-9)
    assert b.time_s == pytest.approx(4 * 3600.0)


@pytest.mark.parametrize(("building_id", "step_c"), [("B3", 1.0), ("B1", -1.5), ("B5", 0.5)])
def test_setpoint_step_settles_at_new_setpoint_and_baseline(campus_config: CampusConfig,
                                                            building_id: str,
                                                            step_c: float) -> None:
    b = building(campus_config, building_id)
    b.MAX_SUBSTEP_S = 30.0
    setpoint = b.own_setpoint_c + step_c
    b.advance(80 * 3600.0, setpoint)  # >10 closed-loop time constants 2C/(1/R + g)
    assert_allclose(b.temperature_c, setpoint, atol=2e-3)
    assert_allclose(b.power_kw, baseline(b, setpoint), rtol=2e-3)


def test_setpoint_step_first_moves_power_by_the_proportional_gain(
        campus_config: CampusConfig) -> None:
    """A small step: the fleet moves by K_p·δ within the ramp limit, before θ has moved."""
    b = building(campus_config, "B3")
    start = b.power_kw
    delta = 0.1  # K_p δ = 8.75 kW: 15 s at ū = 35 kW/min
    b.advance(60.0, b.own_setpoint_c + delta)
    assert_allclose(start - b.power_kw, b.thermostat.gain_kw_per_c * delta, rtol=0.02)


def test_ramp_limit_holds(campus_config: CampusConfig) -> None:
    b = building(campus_config, "B2")  # K_p = 250 kW/°C: a 1 °C step asks for everything
    powers = [b.power_kw]
    for k in range(1, 601):
        b.advance(float(k), b.own_setpoint_c + 1.0)
        powers.append(b.power_kw)
    rates = np.diff(powers)
    assert np.all(np.abs(rates) <= b.ramp_limit_kw_per_s + 1e-9)
    assert_allclose(rates[:60], -b.ramp_limit_kw_per_s, rtol=1e-9)  # saturated at first
    assert min(powers) == 0.0  # clamped at 0, never negative


def test_critically_damped_tuning(campus_config: CampusConfig) -> None:
    for row in campus_config.buildings:
        p = BuildingParameters.from_config([row])
        t = thermostat_for(p)
        assert_allclose(t.gain_kw_per_c, row.max_power_kw / (2 * row.comfort_tolerance))
        g = p.cop[0] * t.gain_kw_per_c / p.tcl_count[0]
        c, k, ki = p.capacitance[0], 1 / p.resistance[0] + g, g / t.integral_time_s
        assert_allclose(k ** 2 - 4 * c * ki, 0.0, atol=1e-9 * k ** 2)  # a double root


def test_bad_inputs_are_refused(campus_config: CampusConfig) -> None:
    with pytest.raises(ValueError, match="positive"):
        Thermostat(0.0, 10.0)
    with pytest.raises(ValueError, match="finite"):
        building(campus_config, "B0").advance(10.0, float("nan"))
    with pytest.raises(ValueError, match="one building"):
        ThermostatBuilding(BuildingParameters.from_config(campus_config.buildings),
                           CONSTANT_AMBIENT, 0.0)


def test_watchdog_trips_once_per_silence_and_only_when_armed() -> None:
    w = HeartbeatWatchdog(5.0)
    assert not w.observe(0.0, False, 0.0)
    assert not w.observe(0.0, False, 100.0)  # nothing to release: never trips
    assert not w.observe(0.0, True, 101.0)  # armed now: silence counts from here
    assert not w.observe(0.0, True, 105.9)
    assert w.observe(0.0, True, 106.0)
    assert not w.observe(0.0, True, 107.0)  # one trip, then counted anew
    for t in range(108, 130):  # beating: never trips
        assert not w.observe(float(t), True, float(t))
    assert w.observe(129.0, True, 134.0)
    with pytest.raises(ValueError):
        HeartbeatWatchdog(0.0)
