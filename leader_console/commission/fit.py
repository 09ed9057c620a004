"""Fit a building's eq. (1) and its base load to a trend log (docs/commissioning.md).

Two stages, because the two halves of the meter are seen on different time scales:

1. The dynamics (τ = R·C, g = η·R/n and the participation f) by
   ``scipy.optimize.least_squares`` on the discretised eq. (1) under the BMS's thermostat
   (:mod:`leader_console.commission.model`), on the response windows: each setpoint step and
   the RESPONSE_S after it.  In each, the thermostat holds the zone temperature the building
   held over the LEAD_MINUTES before the step, moved by f times the setpoint's change (beyond a
   single-schedule building: where some zones float in setback, the weighted temperature sits
   below the weighted setpoint and follows only part of a step); the meter less
   its own trend over the LEAD_MINUTES before the step is compared with the model's power less
   its own trajectory with the step left out (ambient drift cancels on both sides), and the
   zone temperature with the model's, started from the measured one.  With a bump test in the
   data only its windows are fitted; without one, the schedule's own steps, a weak and biased
   second best: they coincide with steps of the lighting and fan schedules and with the HVAC's
   start and stop, which eq. (1) does not have.  This is the DR time scale, the one the
   controller acts on.
2. The base load by linear least squares on every other valid minute: what the meter draws
   beyond the model's HVAC power (a multi-schedule building's: the power eq. (1) needs to
   follow the measured zone temperature), an hourly weekday/weekend profile plus an outdoor-air
   term β_h·(θamb − θset) whose slope is the hour's own, as in LBNL's time-of-week-and-
   temperature baseline (Mathieu et al., "Quantifying changes in building electricity use,
   with application to demand response", IEEE Trans. Smart Grid, 2011).  β_h is usually
   negative in the occupied hours: eq. (1)'s single node sees the outdoor air directly, so the
   conductance that sets the response within the hour also sets its ambient sensitivity, which
   a real building's envelope, gains and economiser make much smaller; at night, with the HVAC
   off in eq. (1) (clipped at 0) and in the building, it is near 0.  One slope for all hours
   would be a compromise between the two, wrong in both (docs/commissioning.md, "The base load").
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from edge_agent.clock.calendar import CampusCalendar
from edge_agent.core.arrays import FloatArray
from leader_console.commission.bump import Bump, bump_tests, find_bumps
from leader_console.commission.model import Dynamics, measured_hvac_power, thermostat_response
from leader_console.commission.trends import STEP_S, Trends

RESPONSE_S = 1800.0  # the window after a step (and after a bump's end)
LEAD_MINUTES = 30  # the minutes before a step whose trend is the meter's reference
STEP_MIN_C = 0.3  # a setpoint change at least this large is a step
POWER_SCALE_KW = 5.0  # residual scales: 5 kW of meter, 0.1 °C of zone temperature
TEMPERATURE_SCALE_C = 0.3
DESIGN_MARGIN_C = 5.0
TAU_BOUNDS_S = (60.0, 48 * 3600.0)
GAIN_BOUNDS = (1e-4, 10.0)  # °C/kW
PARTICIPATION_BOUNDS = (0.05, 1.0)
# τ [s], g [°C/kW], f
STARTS = [(tau, g, f) for tau in (300.0, 7200.0) for g in (0.01, 0.1, 1.0) for f in (1.0, 0.3)]
HELD_HOURS = (10, 18)  # local hours whose zone temperature is the row's setpoint (DR's hours)
# a building whose weighted zone temperature sits further than this from its usual setpoint
# over HELD_HOURS holds zones in setback beside occupied ones: a multi-schedule building
HELD_OFFSET_C = 0.3
# an hour's outdoor-air slope is its own when the days' mean outdoor air at that hour spreads
# at least this much (else the level and the slope are one and the same to the fit)
SLOPE_SPREAD_C = 1.0


class FitError(ValueError):
    """Not enough data to fit: one line saying what is missing."""


@dataclass(frozen=True)
class Window:
    start: int  # first minute of the new setpoint
    end: int  # one past the last minute compared
    weight: float
    bump: Bump | None


@dataclass(frozen=True)
class BaseLoadFit:
    table: FloatArray  # (2, 24): weekday, weekend by local hour [kW] (filled where not seen)
    slopes: FloatArray  # (2, 24): β by local hour [kW/°C], the same way
    setpoint_c: float
    weekend_assumed: bool  # no weekend in the log: the weekday profile
    own_slopes: int = 0  # hours whose β is their own (the others share one, or have none)

    def at(self, day_type: FloatArray, hour: FloatArray, outdoor: FloatArray) -> FloatArray:
        cell = (day_type.astype(np.intp), hour.astype(np.intp))
        return np.asarray(self.table[cell] + self.slopes[cell] * (outdoor - self.setpoint_c))


@dataclass(frozen=True)
class Fit:
    dynamics: Dynamics
    base: BaseLoadFit
    windows: list[Window]
    bumps: list[Bump]
    rows_fitted: int
    cost: float
    held_c: float  # the weighted zone temperature the building holds (HELD_HOURS): ε = ½,
    # the row's setpoint (to its 0.1 °C), and the base load's θset
    multi_schedule: bool  # held_c is more than HELD_OFFSET_C from the usual setpoint
    usual_setpoint_c: float = math.nan  # the occupied setpoint of the BMS's trend
    bump_size_c: float | None = None  # the tests' size as the integrator gave it (None: largest)


def local_hours(trends: Trends, calendar: CampusCalendar) -> tuple[FloatArray, FloatArray]:
    """(day type 0/1, local hour) of every minute."""
    hour = calendar.seconds_of_day(trends.time) // 3600.0
    offsets = calendar.utc_offsets(trends.time)
    weekday = np.floor((trends.time + offsets) / 86400.0 + 3.0) % 7.0  # 1970-01-01 a Thursday
    return (weekday >= 5.0).astype(np.float64), hour


def response_windows(trends: Trends, bumps: list[Bump]) -> list[Window]:
    """Each setpoint step with the RESPONSE_S after it, inside one run of valid minutes."""
    valid = trends.valid
    span = int(RESPONSE_S / STEP_S)
    windows = [Window(b.start, b.end + span, 1.0, b) for b in bumps]
    if not windows:  # no bump test: the schedule's steps, a weaker and biased second best
        steps = np.flatnonzero(np.abs(np.diff(trends.setpoint)) >= STEP_MIN_C) + 1
        for k in steps:
            following = steps[steps > k]
            end = min(k + span, int(following[0]) if len(following) else k + span)
            windows.append(Window(int(k), int(end), 1.0, None))
    return sorted((w for w in windows if w.start >= LEAD_MINUTES and w.end <= len(valid)
                   and bool(np.all(valid[w.start - LEAD_MINUTES:w.end]))),
                  key=lambda w: w.start)


def window_setpoints(trends: Trends, k0: int, k1: int, participation: float
                     ) -> tuple[FloatArray, FloatArray]:
    """(stepped, held) over minutes k0 … k1 − 1: what eq. (1)'s thermostat holds, the zone
    temperature of the LEAD_MINUTES before k0 moved by f times the setpoint's change since."""
    held_c = float(np.median(trends.temperature[k0 - LEAD_MINUTES:k0]))
    change = trends.setpoint[k0:k1] - trends.setpoint[k0 - 1]
    return held_c + participation * change, np.full(k1 - k0, held_c)


def window_residuals(trends: Trends, window: Window, dynamics: Dynamics) -> FloatArray:
    k0, k1 = window.start, window.end
    outdoor = trends.outdoor[k0:k1]
    theta0 = float(trends.temperature[k0 - 1])
    moved, kept = window_setpoints(trends, k0, k1, dynamics.participation)
    stepped = thermostat_response(dynamics, moved, outdoor, theta0)
    held = thermostat_response(dynamics, kept, outdoor, theta0)
    # the meter's own drift (occupancy, sun) over the window: the line through the LEAD_S before
    lead = np.arange(k0 - LEAD_MINUTES, k0)
    slope, level = np.polyfit(lead - k0, trends.power[lead], 1)
    observed = trends.power[k0:k1] - (level + slope * np.arange(k1 - k0))
    modelled = stepped.hvac_power - held.hvac_power
    return np.concatenate([
        window.weight * (modelled - observed) / POWER_SCALE_KW,
        window.weight * (stepped.temperature - trends.temperature[k0:k1]) / TEMPERATURE_SCALE_C])


def fit_dynamics(trends: Trends, windows: list[Window], max_power_kw: float,
                 progress: Callable[[float], None] | None = None,
                 starts: list[tuple[float, float, float]] | None = None
                 ) -> tuple[Dynamics, float]:
    """(τ, g, f) from ``starts`` (default STARTS), the best of their least-squares fits."""
    if not windows:
        raise FitError(f"{trends.source}: no setpoint step or bump test in the fitted span: "
                       "the dynamics (R·C, η·R/n) cannot be identified; add a bump test "
                       "(setpoint +1 °C for 30 min)")
    # measured lazy import: scipy costs ~0.3 s, paid only by the command that fits
    from scipy.optimize import least_squares

    def residuals(x: FloatArray) -> FloatArray:
        dynamics = Dynamics(math.exp(x[0]), math.exp(x[1]), max_power_kw, float(x[2]))
        return np.concatenate([window_residuals(trends, w, dynamics) for w in windows])

    bounds = ([math.log(TAU_BOUNDS_S[0]), math.log(GAIN_BOUNDS[0]), PARTICIPATION_BOUNDS[0]],
              [math.log(TAU_BOUNDS_S[1]), math.log(GAIN_BOUNDS[1]), PARTICIPATION_BOUNDS[1]])
    best = None
    starts = STARTS if starts is None else starts
    for i, (tau, gain, share) in enumerate(starts):  # the cost has local minima: a few starts
        start = [math.log(tau), math.log(gain), min(share, PARTICIPATION_BOUNDS[1] - 1e-9)]
        result = least_squares(residuals, start, bounds=bounds, diff_step=1e-3,
                               loss="soft_l1")
        if best is None or result.cost < best.cost:
            best = result
        if progress is not None:
            progress((i + 1) / len(starts))
    assert best is not None
    return (Dynamics(math.exp(best.x[0]), math.exp(best.x[1]), max_power_kw, float(best.x[2])),
            float(best.cost))


def simulate_runs(trends: Trends, dynamics: Dynamics, follow_measured: bool = False
                  ) -> FloatArray:
    """The model's HVAC power over every run of valid minutes, each started from the measured
    zone temperature at its start (NaN outside the runs): under the thermostat on the setpoint
    trend, or (``follow_measured``: a multi-schedule building, whose weighted temperature sits
    below its weighted setpoint, where that thermostat would draw nothing) the power eq. (1)
    needs to follow the measured zone temperature."""
    power = np.full(len(trends.time), np.nan)
    for a, b in valid_runs(trends.valid):
        if a == 0:
            a = 1
        if b <= a:
            continue
        theta0 = float(trends.temperature[a - 1])
        if follow_measured:
            power[a:b] = measured_hvac_power(dynamics, trends.temperature[a:b],
                                             trends.outdoor[a:b], theta0)
        else:
            power[a:b] = thermostat_response(dynamics, trends.setpoint[a:b],
                                             trends.outdoor[a:b], theta0).hvac_power
    return power


def valid_runs(valid: np.ndarray) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate([[0], valid.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(),
                    strict=True))


def day_spread(delta: FloatArray, days: FloatArray) -> float:
    """The spread of the days' mean outdoor air (above the setpoint) [°C]: 0 with one day."""
    means = [float(np.mean(delta[days == d])) for d in np.unique(days)]
    return max(means) - min(means) if len(means) >= 2 else 0.0


def fit_base_load(trends: Trends, hvac_power: FloatArray, calendar: CampusCalendar,
                  setpoint_c: float, excluded: np.ndarray) -> BaseLoadFit:
    """Linear least squares: meter − model HVAC = B[day type, hour] + β·(θamb − θset), β
    the hour's own where the log tells it apart from the hour's level, else one shared by
    those hours (or 0)."""
    day_type, hour = local_hours(trends, calendar)
    use = np.isfinite(hvac_power) & trends.valid & ~excluded
    if int(np.sum(use)) < 120:
        raise FitError(f"{trends.source}: fewer than 2 h of valid minutes to fit the base load")
    column = (day_type * 24 + hour).astype(np.intp)[use]
    seen = np.unique(column)
    delta = trends.outdoor[use] - setpoint_c
    days = np.floor((trends.time[use] + calendar.utc_offsets(trends.time[use])) / 86400.0)
    # a slope is told apart from its hour's level only by the outdoor air differing between
    # days at that hour: an hour seen on days alike shares the others' slope
    own = [int(c) for c in seen if day_spread(delta[column == c], days[column == c])
           >= SLOPE_SPREAD_C]
    shared = ~np.isin(column, own)
    pooled = bool(np.any(shared)) and day_spread(delta[shared], days[shared]) >= SLOPE_SPREAD_C
    design = np.zeros((len(column), len(seen) + len(own) + int(pooled)))
    rows = np.arange(len(column))
    design[rows, np.searchsorted(seen, column)] = 1.0
    for j, c in enumerate(own):
        design[:, len(seen) + j] = np.where(column == c, delta, 0.0)
    if pooled:
        design[:, -1] = np.where(shared, delta, 0.0)
    target = trends.power[use] - hvac_power[use]
    coefficients = np.linalg.lstsq(design, target, rcond=None)[0]
    table = np.full(48, np.nan)
    table[seen] = coefficients[:len(seen)]
    slopes = np.full(48, np.nan)
    slopes[seen] = float(coefficients[-1]) if pooled else 0.0
    slopes[own] = coefficients[len(seen):len(seen) + len(own)]
    full, assumed = filled(table.reshape(2, 24))
    return BaseLoadFit(full, filled(slopes.reshape(2, 24))[0], setpoint_c, assumed, len(own))


def filled(table: FloatArray) -> tuple[FloatArray, bool]:
    """Hours never seen (or only inside a bump) take the nearest seen hour of the same day
    type; a day type never seen (a log without a weekend) takes the other's profile, ASSUMED."""
    out = table.copy()
    for row in out:
        seen = np.flatnonzero(np.isfinite(row))
        if len(seen) and len(seen) < len(row):
            hours = np.arange(len(row))
            row[:] = row[seen[np.argmin(np.abs(hours[:, None] - seen[None, :]), axis=1)]]
    assumed = False
    for a, b in ((1, 0), (0, 1)):
        if not np.any(np.isfinite(out[a])):
            out[a] = out[b]
            assumed = True
    return out, assumed


def rated_power(trends: Trends, hvac_power: FloatArray, dynamics: Dynamics,
                setpoint_c: float) -> float:
    """P̄ = n·rated: the larger of the peak HVAC power seen (meter less base load) and what
    eq. (1) draws to hold ``setpoint_c`` (the row's) at the hottest outdoor air in the log plus
    DESIGN_MARGIN_C (a convention: a hotter day than the log's must not saturate the model)."""
    seen = float(np.nanmax(np.where(trends.valid, hvac_power, np.nan)))
    hottest = float(np.nanmax(trends.outdoor[trends.valid])) + DESIGN_MARGIN_C
    return max(seen, (hottest - setpoint_c) / dynamics.gain, 1e-3)


def usual_setpoint(trends: Trends) -> float:
    """The occupied setpoint: the lowest setpoint the building holds for a whole hour a day,
    taken as the most frequent value (to 0.1 °C) among the minutes at or near it."""
    values = np.round(trends.setpoint[trends.valid], 1)
    levels, counts = np.unique(values, return_counts=True)
    held = levels[counts >= 60]
    occupied = float(held.min()) if len(held) else float(levels[np.argmax(counts)])
    near = values[np.abs(values - occupied) <= 0.5]
    levels, counts = np.unique(near, return_counts=True)
    return float(levels[np.argmax(counts)])


def held_temperature(trends: Trends, calendar: CampusCalendar, excluded: np.ndarray,
                     setpoint_c: float) -> float:
    """The weighted zone temperature the building holds over HELD_HOURS local (the hours of
    DR), outside the bump windows: the row's setpoint, so that ε = ½ where the building is.
    Within HELD_OFFSET_C of the usual setpoint it is the setpoint (the building holds it);
    beyond, a multi-schedule building's, below its weighted setpoint."""
    _, hour = local_hours(trends, calendar)
    use = trends.valid & ~excluded & (hour >= HELD_HOURS[0]) & (hour < HELD_HOURS[1])
    if not np.any(use):
        return setpoint_c
    held = float(np.median(trends.temperature[use]))
    return held if abs(held - setpoint_c) > HELD_OFFSET_C else setpoint_c


def fit_building(trends: Trends, calendar: CampusCalendar,
                 progress: Callable[[float], None] | None = None,
                 bump_size_c: float | None = None) -> Fit:
    """``bump_size_c``: the size of the integrator's bump tests (None: the largest rises)."""
    bumps = bump_tests(find_bumps(trends.setpoint), bump_size_c)
    windows = response_windows(trends, bumps)
    setpoint = usual_setpoint(trends)
    excluded = np.zeros(len(trends.time), dtype=bool)
    for b in bumps:
        excluded[b.start:b.end + int(RESPONSE_S / STEP_S)] = True
    # P̄ is what eq. (1)'s HVAC can draw: the meter's peak less the base load under it.  The
    # base load needs the dynamics, so first with no upper limit (10× the meter's peak), then
    # once more with P̄
    meter_peak = float(np.nanmax(trends.power[trends.valid]))
    # the row's setpoint as the campus file will have it: the base load's outdoor-air term is
    # fitted about it, as the agent's BaseLoad evaluates it
    held = round(held_temperature(trends, calendar, excluded, setpoint), 1)
    multi = held != setpoint
    dynamics, _ = fit_dynamics(trends, windows, 10.0 * meter_peak, progress)
    base = fit_base_load(trends, simulate_runs(trends, dynamics, multi), calendar, held,
                         excluded)
    day_type, hour = local_hours(trends, calendar)
    hvac = trends.power - base.at(day_type, hour, trends.outdoor)
    max_power = rated_power(trends, hvac, dynamics, held)
    # P̄ moves the optimum a little: once more from the first fit's
    dynamics, cost = fit_dynamics(
        trends, windows, max_power,
        starts=[(dynamics.time_constant_s, dynamics.gain, dynamics.participation)])
    base = fit_base_load(trends, simulate_runs(trends, dynamics, multi), calendar, held,
                         excluded)
    return Fit(dynamics, base, windows, bumps, int(np.sum(trends.valid)), cost, held, multi,
               setpoint, bump_size_c)
