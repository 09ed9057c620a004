"""The fixed-offset baseline's thermostat against eq. (1)'s analytic steady states."""

from __future__ import annotations

import datetime as dt
from dataclasses import replace

import numpy as np
from numpy.testing import assert_allclose

from edge_agent.core.fixed_offset import FIXED_OFFSET_C, FixedOffsetThermostat
from edge_agent.core.schedule import SCENARIOS
from edge_agent.core.thermal import BuildingParameters, ThermalPlant
from leader_console.simulation.simulate import Campus, SimulationOptions, simulate

H = 5.0


def hold(params: BuildingParameters, active: bool, steps: int, ambient: float = 30.0
         ) -> ThermalPlant:
    plant = ThermalPlant.at_setpoint(params, ambient)
    thermostat = FixedOffsetThermostat(params, H)
    for _ in range(steps):
        plant.step(thermostat.ramp(plant.temperature, plant.power, ambient, active), ambient, H)
    return plant


def test_inactive_it_holds_the_setpoint_at_the_counterfactual_power(campus: Campus) -> None:
    plant = hold(campus.params, active=False, steps=720)
    assert_allclose(plant.temperature, campus.params.setpoint, atol=1e-9)
    assert_allclose(plant.power, campus.params.counterfactual_power(30.0), rtol=1e-9)


def test_active_it_settles_at_the_raised_setpoint_where_the_room_can_get_there(
        campus: Campus) -> None:
    """With the campus's capacitance / 100 (τ of 4–11 min) the room reaches θset + 1.1 °C in
    the hour and draws n(θamb − θset − 1.1)/(ηR) there."""
    fast = replace(campus.params, capacitance=campus.params.capacitance / 100.0)
    plant = hold(fast, active=True, steps=720)
    assert_allclose(plant.temperature, fast.setpoint + FIXED_OFFSET_C, atol=1e-6)
    raised = replace(fast, setpoint=fast.setpoint + FIXED_OFFSET_C)
    assert_allclose(plant.power, raised.counterfactual_power(30.0), rtol=1e-6)


def test_on_the_campus_it_sheds_everything_for_the_hour_then_snaps_back(campus: Campus) -> None:
    """The campus's rooms (τ of 7–19 h) warm less than 1.1 °C in an hour with the cooling
    off: a fixed offset sheds the whole baseline whatever was committed, and its end brings
    back every building at once."""
    schedule = SCENARIOS["A"].on(campus.calendar, dt.date(2026, 7, 15))
    result = simulate(campus, schedule, SimulationOptions(mode="fixed-offset"))
    t, power = result.time, result.power.sum(axis=1)
    plateau = (t >= schedule.start_s + 600.0) & (t < schedule.end_s - 300.0)
    assert_allclose(power[plateau], 0.0, atol=1e-9)
    rise = result.temperature[plateau][-1] - campus.params.setpoint
    assert np.all((rise > 0.05) & (rise < FIXED_OFFSET_C)), rise
    before = power[t < schedule.start_s][-1]
    assert power[t >= schedule.end_s].max() > 2.0 * before  # the snap-back

