"""The commissioning fit recovers what eq. (1) identifies from trends made by the project's own
ThermalPlant (a proportional thermostat on it), a known base load and sensor noise."""

from __future__ import annotations

import datetime as dt
import functools
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from edge_agent.bms.tuning import eq1_kick_kw_per_c, setpoint_loop_tuning
from edge_agent.clock.calendar import CampusCalendar
from edge_agent.config.campus import DEFAULT_CAMPUS, BaseLoadProfile, HourlySlopes, parse_campus
from edge_agent.core.arrays import FloatArray
from edge_agent.core.thermal import BuildingParameters, ThermalPlant
from leader_console.cli import main
from leader_console.commission.bump import bump_tests, find_bumps
from leader_console.commission.fit import Fit, fit_building, local_hours, usual_setpoint
from leader_console.commission.holdout import holdout_report, predict_meter
from leader_console.commission.row import Conventions, build_row, campus_with_row, row_toml
from leader_console.commission.trends import Trends

CALENDAR = CampusCalendar("Etc/GMT+7")
START = CALENDAR.midnight(dt.date(2026, 7, 13))  # a Monday
R, C_KWH, N, COP, RATED = 2.0, 0.25, 70, 2.5, 5.0  # τ = R·C = 30 min, g = ηR/n
TAU, GAIN = R * C_KWH * 3600.0, COP * R / N
SETPOINT = 24.0
BASE_WEEKDAY = np.array([20.0] * 7 + [60.0] * 11 + [35.0] * 6)  # lights, plugs: by local hour
def synthetic(days: int, bumps: list[tuple[int, int]], seed: int = 1,
              base_slope: FloatArray | None = None, warmer_c: float = 0.0) -> Trends:
    """1-min trend rows from ThermalPlant at 20-s steps under a thermostat of 400 kW/°C around
    eq. (1)'s steady power, plus the base load and noise (0.02 °C, 0.5 kW).  ``bumps``: (day,
    local minute) of +1 °C for 30 min; ``base_slope``: the base load's kW per °C of outdoor air
    above the setpoint, by local hour (0); ``warmer_c``: the third day's outdoor air above the
    second's."""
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
        + 2.0 * (minute >= 1440) + warmer_c * (minute >= 2880)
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
    slope = np.zeros(24) if base_slope is None else base_slope
    meter = power + BASE_WEEKDAY[hour] + slope[hour] * (outdoor - SETPOINT) \
        + 0.5 * rng.standard_normal(minutes)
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
    assert np.max(np.abs(fit.base.slopes)) < 1.0
    assert fit.base.weekend_assumed  # no weekend in the log: the weekday profile
    assert_allclose(fit.base.table[1], fit.base.table[0])


def test_each_hour_fits_its_own_outdoor_air_slope() -> None:
    """β by local hour, as the time-of-week-and-temperature baseline has it: −3 kW/°C of base
    load in the occupied hours, 0 at night.  Fitted on two days 2 °C apart, the meter of a
    held-out day 3 °C warmer still (a hot DR day beyond the log) is predicted within 1 kW over
    8–13 h; one slope for every hour (the fit before 2026-12-25) was 4.7 kW off."""
    slope = np.where((np.arange(24) >= 7) & (np.arange(24) < 18), -3.0, 0.0)
    trends = synthetic(days=3, bumps=[(1, 14 * 60), (2, 14 * 60)], seed=2, base_slope=slope,
                       warmer_c=3.0)
    start = CALENDAR.midnight(HELD_OUT)
    fit = fit_building(trends.without(start, start + 86400.0), CALENDAR)
    # 14 h is seen on one training day only (the other's bump and its response are left out):
    # it shares the pooled slope
    assert fit.base.own_slopes == 23
    held = trends.window(start, start + 86400.0)
    _, meter, _ = predict_meter(fit, held, CALENDAR, np.full(held.rows, SETPOINT),
                                float(held.temperature[0]))
    _, hour = local_hours(held, CALENDAR)
    morning = (hour >= 8) & (hour < 13)
    assert abs(float(np.mean(meter[morning] - held.power[morning]))) < 1.0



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
    # the kick of the first minutes: more than the steady 1/g, less than an ideal thermostat's
    # (this one is proportional, 400 kW/°C)
    assert 1.0 / GAIN < bump.observed_kick_kw_per_c < eq1_kick_kw_per_c(1.0 / GAIN, TAU, 60.0)
    # ... and from 10 min on, what it sheds once its thermostat holds the new setpoint: 1/g
    assert_allclose(bump.observed_settled_kw_per_c, 1.0 / GAIN, rtol=0.05)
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
    # the row carries f: the controller's band is the reach f·Δθ (BuildingParameters)
    _, hour = local_hours(training, CALENDAR)
    row = row_toml(build_row("B3", fit, training, hour, Conventions()), fit, training)
    b3 = parse_campus(tomllib.loads(campus_with_row(DEFAULT_CAMPUS.read_text(), "B3", row))
                      ).building("B3")
    assert b3.setpoint_reach == round(fit.dynamics.participation, 2)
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


def test_the_cli_writes_hourly_slopes_and_the_loop_tuning(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`leader-console commission --bump-size` on a log whose days differ: the row has β by
    local hour, loads in its campus, and the report gives the [actuator] tuning of the kick."""
    trends = synthetic(days=3, bumps=[(1, 14 * 60), (2, 14 * 60)], seed=2,
                       base_slope=np.where((np.arange(24) >= 7) & (np.arange(24) < 18), -3.0,
                                           0.0), warmer_c=3.0)
    log = tmp_path / "b3.csv"
    with log.open("w") as out:
        out.write("time_utc,zone_temperature_c,cooling_setpoint_c,facility_power_kw,"
                  "outdoor_air_c\n")
        for k in range(trends.rows):
            stamp = dt.datetime.fromtimestamp(float(trends.time[k]), dt.UTC)
            out.write(f"{stamp:%Y-%m-%dT%H:%M:%SZ},{trends.temperature[k]:.3f},"
                      f"{trends.setpoint[k]:.2f},{trends.power[k]:.3f},{trends.outdoor[k]:.2f}\n")
    campus = tmp_path / "campus.toml"
    campus.write_text(DEFAULT_CAMPUS.read_text().replace(
        'time_zone = "America/Los_Angeles"', 'time_zone = "Etc/GMT+7"'))
    row = tmp_path / "b3.toml"
    assert main(["commission", "B3", "--trends", str(log), "--campus", str(campus),
                 "--bump-size", "1 degC", "--dead-time", "2 min", "--out", str(row)]) == 0
    report = capsys.readouterr().out
    (line,) = [r for r in report.splitlines() if "[actuator]" in r]
    kick = float(line.split("shed per degC: ")[1].split(" kW")[0])
    settled = float(line.split("min, ")[1].split(" kW")[0])
    tuning = setpoint_loop_tuning(kick, 120.0)  # the rule on the kick as printed (0.1 kW)
    gain = float(line.split("gain = ")[1].split(",")[0])
    assert_allclose(gain, tuning.gain_c_per_kw, rtol=2e-3)
    assert f'integral_time = "{tuning.integral_time_s:.0f} s"' in line
    # the settled shed is the feedforward, if the meter's own trend makes it positive (here
    # the base load's slope on a warming afternoon does not: test_holdout_... measures it)
    assert line.endswith(f'feedforward = "{settled:.3g} kW/degC"') == (settled > 0)
    text = row.read_text()
    assert "[buildings.base_load.outdoor_air]  # FITTED: beta by local hour (23 of 48" in text
    b3 = parse_campus(tomllib.loads(campus_with_row(campus.read_text(), "B3", text))
                      ).building("B3")
    assert isinstance(b3.base_load, BaseLoadProfile)
    assert isinstance(b3.base_load.outdoor_air, HourlySlopes)
