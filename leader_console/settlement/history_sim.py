"""A simulated multi-day meter history with a known counterfactual, for baselines and tests.

Each day gets its own weather: the campus file's ambient profile with the afternoon raised or
lowered so that the day's peak is drawn around the profile's (normal, ``peak_std_c``, seeded);
the night stays as in the profile.  The campus load of a day without an event is the thermal
model's baseline power, eq. (1) at θ = θset, ``n(θamb − θset)/(ηR)`` per building, clipped to
0 … n·rated, summed over the buildings (each 1-min interval at its mid-minute ambient), times
a multiplicative noise that stands for what the model does not know (occupancy, equipment):
a day-level factor, a slow AR(1) term and white noise; a weekend day (when included) draws
``weekend_factor`` of that (fewer occupants: lower internal gains, which the thermal model of
the paper does not have).

On each event day (one or several schedules, each on its own day) the event itself is run
by the in-process simulator (the same observer and controller code the buildings run) at that
day's ambient; the metered load during the simulated span is the noisy no-event load minus
the reduction the simulator delivered (its rebound included).  The history records, as the
campus meter does, the commitment the leader followed each minute of an event day (plan
v1, v2, … in the order of the schedules), so the dispatched days are known from the history
itself.  The true counterfactual of the last event day — its noisy no-event load — is stored
in the history's ``simulated_counterfactual`` table, so each baseline's error is measurable.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass

import numpy as np

from edge_agent.core.arrays import FloatArray
from edge_agent.core.modes import DEFAULT_MODE
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.thermal import AmbientProfile
from edge_agent.meter.history import INTERVAL_S, Interval, MeterHistory
from leader_console.settlement.holidays import campus_holidays
from leader_console.simulation.simulate import Campus, SimulationOptions, simulate

MINUTES = 1440


@dataclass(frozen=True)
class HistoryOptions:
    days: int = 11  # ending with the event day
    event_day: dt.date = dt.date(2026, 7, 15)  # the last day (an event's, or of no event)
    weekends: bool = False  # False: business days only (N weekdays); True: N calendar days
    weekend_factor: float = 0.85  # weekend load / weekday load (fewer people, lower gains)
    peak_std_c: float = 1.0  # day-to-day spread of the daily peak ambient
    event_peak_offset_c: float | None = 0.0  # the event day's peak − profile's; None: drawn
    day_noise: float = 0.01  # std of the day-level load factor
    slow_noise: float = 0.01  # std of the AR(1) term
    slow_time_constant_s: float = 1800.0
    white_noise: float = 0.005
    seed: int = 0
    mode: str | None = None  # estimation mode of the event day (None: the default)


@dataclass(frozen=True)
class SimulatedHistory:
    days: tuple[dt.date, ...]
    peak_c: dict[dt.date, float]
    event_day: dt.date
    metered_kw: FloatArray  # (days, 1440)
    counterfactuals: dict[dt.date, FloatArray]  # (1440,) each event day without its event
    ambient_c: FloatArray  # (days, 1440)
    events: dict[dt.date, CommitmentSchedule]  # what the leader followed, by day

    @property
    def counterfactual_kw(self) -> FloatArray:
        """The last day's no-event load (its own load if it had no event)."""
        last = self.counterfactuals.get(self.event_day)
        return self.metered_kw[-1] if last is None else last


def history_days(options: HistoryOptions, holidays: Collection[dt.date] = ()
                 ) -> tuple[dt.date, ...]:
    """The days of the history, ending with the event day: business days (weekdays that are
    not ``holidays``), or every calendar day with ``weekends``."""
    days: list[dt.date] = []
    d = options.event_day
    while len(days) < options.days:
        if options.weekends or (d.weekday() < 5 and d not in holidays):
            days.append(d)
        d -= dt.timedelta(days=1)
    return tuple(reversed(days))


def day_ambient(profile: AmbientProfile, peak_c: float) -> AmbientProfile:
    """The profile with its warm part scaled so that its maximum is ``peak_c``: each point
    moves by (peak − max)·w, w = (θ − min)/(max − min), so the coldest point stays."""
    low, high = float(profile.temperatures.min()), float(profile.temperatures.max())
    weight = (profile.temperatures - low) / (high - low) if high > low else \
        np.ones_like(profile.temperatures)
    return dataclasses.replace(profile, temperatures=profile.temperatures
                               + (peak_c - high) * weight)


def minute_instants(campus: Campus, day: dt.date) -> FloatArray:
    """The campus instant of each local minute of ``day`` (a daylight-saving day keeps 1440
    minutes from its midnight)."""
    midnight = campus.calendar.midnight(day)
    return midnight + INTERVAL_S * np.arange(MINUTES, dtype=np.float64)


def no_event_load(campus: Campus, ambient: AmbientProfile, day: dt.date
                  ) -> tuple[FloatArray, FloatArray]:
    """(campus kW, ambient °C) of each minute of a day without an event (mid-minute)."""
    theta = ambient(minute_instants(campus, day) + 0.5 * INTERVAL_S)
    params = campus.params
    power = np.clip(params.counterfactual_power(theta[:, None]), 0.0, params.max_power)
    return power.sum(axis=1), theta


def load_noise(options: HistoryOptions, rng: np.random.Generator) -> FloatArray:
    """(1440,) multiplicative factor of one day."""
    phi = np.exp(-INTERVAL_S / options.slow_time_constant_s)
    shocks = rng.standard_normal(MINUTES) * options.slow_noise * np.sqrt(1 - phi * phi)
    slow = np.empty(MINUTES)
    slow[0] = rng.standard_normal() * options.slow_noise
    for k in range(1, MINUTES):
        slow[k] = phi * slow[k - 1] + shocks[k]
    day = rng.standard_normal() * options.day_noise
    return np.asarray((1 + day) * (1 + slow) * (1 + options.white_noise
                                                * rng.standard_normal(MINUTES)))


def event_reduction(campus: Campus, schedule: CommitmentSchedule, mode: str | None
                    ) -> FloatArray:
    """(1440,) campus reduction below the model's no-event load that the simulator delivers
    (zero outside the simulated span), 1-min means."""
    options = SimulationOptions(mode=mode or DEFAULT_MODE, sensor_noise=0.0, quantization=0.0,
                                lead_s=900.0, tail_s=3600.0)
    result = simulate(campus, schedule, options)
    h = float(result.time[1] - result.time[0])
    base = np.clip(campus.params.counterfactual_power(campus.ambient(result.time)[:, None]), 0.0,
                   campus.params.max_power).sum(axis=1)
    reduction = base - result.power.sum(axis=1)
    minute = np.floor(campus.calendar.seconds_of_day(result.time) / INTERVAL_S).astype(np.intp)
    inside = (minute >= 0) & (minute < MINUTES)
    total = np.bincount(minute[inside], weights=reduction[inside] * h, minlength=MINUTES)
    covered = np.bincount(minute[inside], weights=np.full(inside.sum(), h), minlength=MINUTES)
    # only whole simulated minutes: a partial first or last minute counts as no reduction
    return np.where(covered >= INTERVAL_S - 1e-6, total / np.maximum(covered, 1e-9), 0.0)


def simulate_history(campus: Campus,
                     schedules: CommitmentSchedule | Sequence[CommitmentSchedule],
                     options: HistoryOptions,
                     progress: Callable[[float], None] | None = None) -> SimulatedHistory:
    """The history's days, each event of ``schedules`` run on its own day (which must be one
    of them: a business day unless ``weekends``)."""
    rng = np.random.default_rng(options.seed)
    span = [options.event_day - dt.timedelta(days=k) for k in range(3 * options.days + 7)]
    days = history_days(options, campus_holidays(campus.holidays, span))
    listed = [schedules] if isinstance(schedules, CommitmentSchedule) else list(schedules)
    events = {campus.calendar.day_of(s.start_s): s for s in listed}
    if len(events) < len(listed) or not set(events) <= set(days):
        raise ValueError(f"each event on its own day of the history ({days[0]} to "
                         f"{days[-1]}); got {sorted(events)} for {len(listed)} events")
    profile_peak = float(campus.ambient.temperatures.max())
    metered, ambient, peaks, counterfactuals = [], [], {}, {}
    for k, d in enumerate(days):
        peak = profile_peak + options.peak_std_c * rng.standard_normal()
        if d == options.event_day and options.event_peak_offset_c is not None:
            peak = profile_peak + options.event_peak_offset_c
        peaks[d] = peak
        weather = day_ambient(campus.ambient, peak)
        load, theta = no_event_load(campus, weather, d)
        load = load * load_noise(options, rng) * (options.weekend_factor
                                                  if d.weekday() >= 5 else 1.0)
        if d in events:
            counterfactuals[d] = load.copy()
            load = load - event_reduction(campus.under(weather), events[d], options.mode)
        metered.append(load)
        ambient.append(theta)
        if progress is not None:
            progress((k + 1) / len(days))
    return SimulatedHistory(days=days, peak_c=peaks, event_day=options.event_day,
                            metered_kw=np.array(metered), counterfactuals=counterfactuals,
                            ambient_c=np.array(ambient), events=events)


def followed_levels(campus: Campus, day: dt.date, schedule: CommitmentSchedule) -> FloatArray:
    """(1440,) the leader's R*(t), mean over each minute of ``day``, as the meter records it."""
    starts = minute_instants(campus, day)
    offsets = (np.arange(12) + 0.5) * INTERVAL_S / 12
    return np.asarray(schedule.level(starts[:, None] + offsets).mean(axis=1), dtype=np.float64)


def write_history(history: MeterHistory, sim: SimulatedHistory, step_s: float,
                  campus: Campus, progress: Callable[[float], None] | None = None) -> int:
    """Store a simulated history (one transaction per day); returns the intervals written."""
    samples = round(INTERVAL_S / step_s)
    versions = {d: k + 1 for k, d in enumerate(sorted(sim.events))}
    written = 0
    for k, (d, kw, theta) in enumerate(zip(sim.days, sim.metered_kw, sim.ambient_c,
                                           strict=True)):
        if progress is not None:
            progress(k / len(sim.days))
        starts = minute_instants(campus, d)
        version = versions.get(d)
        levels = None if version is None else followed_levels(campus, d, sim.events[d])
        written += history.extend(
            Interval(start_s=float(starts[m]), mean_kw=float(kw[m]),
                     energy_kwh=float(kw[m]) * INTERVAL_S / 3600.0, samples=samples,
                     complete=True, ambient_c=float(theta[m]),
                     commitment_kw=None if levels is None else float(levels[m]),
                     plan_version=version) for m in range(MINUTES))
    history.store_counterfactual(minute_instants(campus, sim.event_day), sim.counterfactual_kw)
    if progress is not None:
        progress(1.0)
    return written
