"""Fit quality on a held-out day: what the fitted row predicts from the setpoint and the outdoor
air alone, against what the building did (docs/commissioning.md, "Fit-quality report")."""

from __future__ import annotations

import datetime as dt
import math
from dataclasses import dataclass

import numpy as np

from edge_agent.clock.calendar import CampusCalendar
from edge_agent.core.arrays import FloatArray
from leader_console.commission.bump import Bump, bump_tests, find_bumps
from leader_console.commission.fit import LEAD_MINUTES, Fit, local_hours, window_setpoints
from leader_console.commission.model import thermostat_response
from leader_console.commission.trends import STEP_S, Trends

HOUR_MINUTES = 60
KICK_MINUTES = 3  # a thermostat's kick: the minutes after a step before the zones settle
SETTLED_MINUTES = 10  # ... and from when a bump's response has settled


@dataclass(frozen=True)
class Errors:
    rms: float
    max: float


@dataclass(frozen=True)
class BumpResponse:
    """Energy not drawn [kWh] because of the bump: over the bump, and over the hour from its
    start (the rebound after it included)."""

    bump: Bump
    predicted_bump_kwh: float
    observed_bump_kwh: float
    predicted_hour_kwh: float
    observed_hour_kwh: float
    reference: str  # what the observed response is measured against
    # kW not drawn per °C of bump over its first KICK_MINUTES, observed: what the local loop's
    # tuning needs (edge_agent/bms/tuning.py)
    observed_kick_kw_per_c: float = float("nan")
    # ... and once settled, from SETTLED_MINUTES to the bump's end: the offset's feedforward
    observed_settled_kw_per_c: float = float("nan")

    @property
    def hour_error(self) -> float:
        return (self.predicted_hour_kwh - self.observed_hour_kwh) / abs(self.observed_hour_kwh)

    @property
    def bump_error(self) -> float:
        return (self.predicted_bump_kwh - self.observed_bump_kwh) / abs(self.observed_bump_kwh)


@dataclass(frozen=True)
class HoldoutReport:
    day: dt.date
    minutes: int
    temperature: Errors
    power: Errors
    bumps: list[BumpResponse]
    occupied_minutes: int  # minutes at the fitted (occupied) setpoint, and their errors
    occupied_temperature: Errors
    occupied_power: Errors


def last_whole_day(trends: Trends, calendar: CampusCalendar) -> dt.date:
    """The last local day the log covers from midnight to midnight."""
    day = calendar.day_of(float(trends.time[-1]) + STEP_S)
    end = float(trends.time[-1]) + STEP_S
    while calendar.midnight(day + dt.timedelta(days=1)) > end:
        day -= dt.timedelta(days=1)
    if calendar.midnight(day) < float(trends.time[0]):
        raise ValueError(f"{trends.source}: the log covers no whole local day to hold out")
    return day


def day_span(calendar: CampusCalendar, day: dt.date) -> tuple[float, float]:
    return calendar.midnight(day), calendar.midnight(day + dt.timedelta(days=1))


def predict_meter(fit: Fit, trends: Trends, calendar: CampusCalendar, setpoint: FloatArray,
                  start_temperature: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(θ, meter, HVAC power) the row predicts over ``trends`` for this setpoint trend: its
    thermostat holds the row's temperature at the usual setpoint, moved by f times the
    setpoint's departures from it (as the fit models a step)."""
    target = fit.held_c + fit.dynamics.participation * (setpoint - fit.usual_setpoint_c)
    response = thermostat_response(fit.dynamics, target, trends.outdoor, start_temperature)
    day_type, hour = local_hours(trends, calendar)
    base = fit.base.at(day_type, hour, trends.outdoor)
    return response.temperature, response.hvac_power + base, response.hvac_power


def holdout_report(fit: Fit, trends: Trends, calendar: CampusCalendar, day: dt.date,
                   reference: Trends | None = None) -> HoldoutReport:
    """``trends``: the whole log; ``reference``: optionally the same period without the bump
    (a simulation's twin run), against which the observed response is then measured."""
    start, end = day_span(calendar, day)
    held = trends.window(start, end)
    if held.rows == 0 or not np.any(held.valid):
        raise ValueError(f"{trends.source}: no valid minute on the held-out day {day}")
    before = np.flatnonzero((trends.time < start) & trends.valid)
    first = int(np.flatnonzero(held.valid)[0])
    theta0 = float(trends.temperature[before[-1]]) if len(before) and \
        trends.time[before[-1]] == start - STEP_S else float(held.temperature[first])
    if not np.all(np.isfinite(held.setpoint) & np.isfinite(held.outdoor)):
        # the model needs an input every minute: hold the last valid one over gaps
        held = _inputs_held(held)
    theta, meter, _ = predict_meter(fit, held, calendar, held.setpoint, theta0)
    ok = held.valid
    t_err = theta[ok] - held.temperature[ok]
    p_err = meter[ok] - held.power[ok]
    responses = [_bump_response(fit, held, b, reference)
                 for b in bump_tests(find_bumps(held.setpoint), fit.bump_size_c)]
    occupied = (np.abs(held.setpoint - fit.usual_setpoint_c) < 0.05)[ok]
    if not np.any(occupied):
        occupied = np.ones(len(t_err), dtype=bool)
    return HoldoutReport(day, int(np.sum(ok)), _errors(t_err), _errors(p_err),
                         [r for r in responses if r is not None], int(np.sum(occupied)),
                         _errors(t_err[occupied]), _errors(p_err[occupied]))


def _errors(error: FloatArray) -> Errors:
    return Errors(float(np.sqrt(np.mean(error ** 2))), float(np.max(np.abs(error))))


def _inputs_held(trends: Trends) -> Trends:
    def hold(values: FloatArray) -> FloatArray:
        out = values.copy()
        for k in range(1, len(out)):
            if not np.isfinite(out[k]):
                out[k] = out[k - 1]
        return out
    return Trends(trends.source, trends.time, trends.temperature, hold(trends.setpoint),
                  trends.power, hold(trends.outdoor), trends.rows, trends.notes)


def predicted_response(fit: Fit, trends: Trends, k0: int, k1: int) -> FloatArray:
    """The HVAC power the row does not draw over minutes k0 … k1 − 1 because of the setpoint
    change from k0 on, as the fit models a step (fit.window_setpoints), from the measured zone
    temperature at k0 (the base load cancels)."""
    moved, kept = window_setpoints(trends, k0, k1, fit.dynamics.participation)
    outdoor, theta0 = trends.outdoor[k0:k1], float(trends.temperature[k0 - 1])
    return (thermostat_response(fit.dynamics, kept, outdoor, theta0).hvac_power
            - thermostat_response(fit.dynamics, moved, outdoor, theta0).hvac_power)


def _bump_response(fit: Fit, held: Trends, bump: Bump, reference: Trends | None
                   ) -> BumpResponse | None:
    hour_end = min(bump.start + HOUR_MINUTES, len(held.time))
    hour_end = max(hour_end, bump.end)
    if bump.start < LEAD_MINUTES or not np.all(
            np.isfinite(held.temperature[bump.start - LEAD_MINUTES:bump.start])):
        return None
    predicted = np.full(len(held.time), np.nan)
    predicted[bump.start:hour_end] = predicted_response(fit, held, bump.start, hour_end)
    if reference is not None:
        ref = reference.window(float(held.time[0]), float(held.time[-1]) + STEP_S)
        if len(ref.time) != len(held.time) or not np.all(ref.time == held.time):
            raise ValueError(f"{reference.source}: does not cover the held-out day minute by "
                             "minute like the trend log")
        observed = ref.power - held.power
        label = f"the reference run {reference.source}"
    else:  # the meter's own trend over the LEAD_MINUTES before, as the fit measures it
        lead = np.arange(bump.start - LEAD_MINUTES, bump.start)
        if lead[0] < 0 or not np.all(np.isfinite(held.power[lead])):
            return None
        slope, level = np.polyfit(lead - bump.start, held.power[lead], 1)
        observed = level + slope * (np.arange(len(held.time)) - bump.start) - held.power
        label = f"the meter's trend over the {LEAD_MINUTES} min before, extrapolated"
    span_bump, span_hour = slice(bump.start, bump.end), slice(bump.start, hour_end)
    if not (np.all(np.isfinite(observed[span_hour]))):
        return None
    kwh = STEP_S / 3600.0
    kick = float(np.mean(observed[bump.start:bump.start + KICK_MINUTES])) / bump.size_c
    settled = observed[bump.start + SETTLED_MINUTES:bump.end]
    steady = float(np.mean(settled)) / bump.size_c if len(settled) else math.nan
    return BumpResponse(bump, float(np.sum(predicted[span_bump]) * kwh),
                        float(np.sum(observed[span_bump]) * kwh),
                        float(np.sum(predicted[span_hour]) * kwh),
                        float(np.sum(observed[span_hour]) * kwh), label, kick, steady)
