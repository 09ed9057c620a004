"""The commissioning fit recovers what eq. (1) identifies from trends made by the project's own
ThermalPlant (a proportional thermostat on it), a known base load and sensor noise."""

from __future__ import annotations

import datetime as dt
import functools
import math

import numpy as np
from numpy.testing import assert_allclose

from edge_agent.clock.calendar import CampusCalendar
from edge_agent.core.arrays import FloatArray
from edge_agent.core.thermal import BuildingParameters, ThermalPlant
from leader_console.commission.bump import bump_tests, find_bumps
from leader_console.commission.fit import Fit, fit_building, usual_setpoint
from leader_console.commission.holdout import holdout_report
from leader_console.commission.row import Conventions, build_row
from leader_console.commission.trends import Trends

CALENDAR = CampusCalendar("Etc/GMT+7")
START = CALENDAR.midnight(dt.date(2026, 7, 13))  # a Monday
R, C_KWH, N, COP, RATED = 2.0, 0.25, 70, 2.5, 5.0  # τ = R·C = 30 min, g = ηR/n
TAU, GAIN = R * C_KWH * 3600.0, COP * R / N
SETPOINT = 24.0
BASE_WEEKDAY = np.array([20.0] * 7 + [60.0] * 11 + [35.0] * 6)  # lights, plugs: by local hour
def synthetic(days: int, bumps: list[tuple[int, int]], seed: int = 1) -> Trends:
    """1-min trend rows from ThermalPlant at 20-s steps under a thermostat of 400 kW/°C around
    eq. (1)'s steady power, plus the base load and noise (0.02 °C, 0.5 kW).  ``bumps``: (day,
    local minute) of +1 °C for 30 min."""
    rng = np.random.default_rng(seed)
    params = BuildingParameters(
        ids=("B3",), cop=np.array([COP]), tolerance=np.array([1.0]),
        setpoint=np.array([SETPOINT]), resistance=np.array([R]),
        capacitance=np.array([C_KWH * 3600.0]), tcl_count=np.array([float(N)]),
        max_power=np.array([N * RATED]), ramp_limit=np.array([N * RATED / 60.0]))
    minutes = days * 1440
    minute = np.arange(minutes)
    # a warm day, the second 2 °C warmer: the outdoor-air term has something to fit
    outdoor: FloatArray = 27.0 + 5.0 * np.sin(2 * np.pi * ((minute % 1440) / 1440 - 0.375)) \
        + 2.0 * (minute >= 1440)
    setpoint = np.full(minutes, SETPOINT)
    for day, at in bumps:
        setpoint[day * 1440 + at:day * 1440 + at + 30] += 1.0
    plant = ThermalPlant.at_setpoint(params, float(outdoor[0]))
    step, sub = 20.0, 3
    temperature, power = np.empty(minutes), np.empty(minutes)
    for k in range(minutes):
        energy = 0.0
        for _ in range(sub):
            steady = (outdoor[k] - setpoint[k]) / GAIN
            target = float(np.clip(steady + 400.0 * (plant.temperature[0] - setpoint[k]),
                                   0.0, N * RATED))
            before = plant.power[0]
            plant.step(np.array([(target - before) / step]), float(outdoor[k]), step)
            energy += 0.5 * (before + plant.power[0]) * step
        temperature[k], power[k] = plant.temperature[0], energy / 60.0
    hour = (minute % 1440) // 60
    meter = power + BASE_WEEKDAY[hour] + 0.5 * rng.standard_normal(minutes)
    measured = temperature + 0.02 * rng.standard_normal(minutes)
    return Trends("synthetic", START + 60.0 * minute.astype(np.float64), measured, setpoint,
                  meter, outdoor, minutes)


HELD_OUT = dt.date(2026, 7, 15)


@functools.cache
def three_days() -> Trends:
    """Bumps on days 2 and 3; the fit holds day 3 out."""
    return synthetic(days=3, bumps=[(1, 14 * 60), (2, 14 * 60)])


@functools.cache
def fitted() -> tuple[Trends, Fit]:
    start = CALENDAR.midnight(HELD_OUT)
    training = three_days().without(start, start + 86400.0)
    return training, fit_building(training, CALENDAR)


def test_fit_recovers_tau_gain_and_base_load() -> None:
    _, fit = fitted()
    assert len(fit.bumps) == 1
    # stated tolerances (docs/commissioning.md): τ and g within 10 %, base load within 3 kW
    assert_allclose(fit.dynamics.time_constant_s, TAU, rtol=0.10)
    assert_allclose(fit.dynamics.gain, GAIN, rtol=0.10)
    assert_allclose(fit.base.table[0], BASE_WEEKDAY, atol=3.0)
    assert abs(fit.base.outdoor_kw_per_c) < 1.0
    assert fit.base.weekend_assumed  # no weekend in the log: the weekday profile
    assert_allclose(fit.base.table[1], fit.base.table[0])


def test_row_follows_the_conventions() -> None:
    trends, fit = fitted()
    hour = CALENDAR.seconds_of_day(trends.time) // 3600.0
    row = build_row("B3", fit, trends, hour, Conventions(cop=COP, unit_kw=RATED))
    # only g = ηR/n and τ = RC are identified: with the true η, R·C and R/n come back
    assert_allclose(row.resistance / row.tcl_count, R / N, rtol=0.10)
    assert_allclose(row.resistance * row.capacitance, TAU, rtol=0.10)
    assert row.setpoint_c == SETPOINT == usual_setpoint(trends)
    assert row.weekend_assumed
    assert_allclose(row.base_table[1], row.base_table[0])
    assert math.isfinite(row.ramp_kw_per_s) and row.ramp_kw_per_s > 0


def test_holdout_predicts_the_bump_response() -> None:
    _, fit = fitted()
    twin = synthetic(days=3, bumps=[(1, 14 * 60)])  # the same noise, no bump on day 3
    report = holdout_report(fit, three_days(), CALENDAR, HELD_OUT, twin)
    assert report.minutes == 1440
    assert report.temperature.rms < 0.1
    assert report.power.rms < 5.0
    (bump,) = report.bumps
    assert bump.observed_bump_kwh > 5.0
    assert abs(bump.bump_error) < 0.10, bump
    assert abs(bump.hour_error) < 0.10, bump
    # without the twin, the meter's own trend before the bump is the reference: rougher
    (rough,) = holdout_report(fit, three_days(), CALENDAR, HELD_OUT).bumps
    assert abs(rough.bump_error) < 0.25, rough


HELD_SHARE = 0.4  # of the floor area: the zones held on the setpoint; the rest in setback
SETBACK_C, FLOATING_C = 29.4, 21.5


def multi_schedule(trends: Trends) -> Trends:
    """The synthetic building as 40 % of a floor whose other 60 % floats at 21.5 °C below a
    29.4 °C setback setpoint (a school in summer): weighted means, as a BMS trend shows them;
    the bumps raise every zone's setpoint, the meter is the held zones'."""
    w = HELD_SHARE
    bump = trends.setpoint - SETPOINT
    return Trends(trends.source, trends.time, w * trends.temperature + (1 - w) * FLOATING_C,
                  w * trends.setpoint + (1 - w) * (SETBACK_C + bump), trends.power,
                  trends.outdoor, trends.rows)


def test_a_multi_schedule_building_fits_its_participation_and_held_temperature() -> None:
    start = CALENDAR.midnight(HELD_OUT)
    training = multi_schedule(three_days()).without(start, start + 86400.0)
    fit = fit_building(training, CALENDAR)
    # the weighted temperature follows 40 % of a step; per °C of it, 1/0.4 of the held zones'
    # power: g = 0.4·g_zone.  (τ is not the zones': eq. (1)'s node sees the outdoor air with
    # the weighted temperature, 1.5 °C below the held zones', so its own power level and the
    # time its thermostat sits at zero after a step differ; the fit trades τ for them.)
    assert fit.multi_schedule
    assert_allclose(fit.dynamics.participation, HELD_SHARE, atol=0.05)
    assert_allclose(fit.dynamics.gain, HELD_SHARE * GAIN, rtol=0.15)
    held = HELD_SHARE * SETPOINT + (1 - HELD_SHARE) * FLOATING_C
    assert abs(fit.held_c - held) < 0.05  # the row's setpoint: where the building is
    twin = multi_schedule(synthetic(days=3, bumps=[(1, 14 * 60)]))
    (bump,) = holdout_report(fit, multi_schedule(three_days()), CALENDAR, HELD_OUT, twin).bumps
    # the response within the hour, what DR uses, to 20 %; over the bump itself the model's
    # thermostat leaves zero sooner than the held zones' (the τ above): 30 % short here, as on
    # the EnergyPlus hotel (docs/commissioning.md).  Before f, the prediction was nothing.
    assert bump.observed_bump_kwh > 5.0
    assert abs(bump.hour_error) < 0.20, bump
    assert -0.40 < bump.bump_error < 0.0, bump


def test_only_the_largest_rises_are_bump_tests() -> None:
    setpoint = np.full(600, 24.0)
    setpoint[100:130] += 1.0  # the integrator's tests
    setpoint[400:430] += 1.0
    setpoint[250:320] += 0.55  # the building's own evening programme
    tests = bump_tests(find_bumps(setpoint))
    assert [(b.start, b.end) for b in tests] == [(100, 130), (400, 430)]
    assert len(find_bumps(setpoint)) == 3
