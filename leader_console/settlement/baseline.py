"""Settlement baselines: what the utility says the campus would have drawn without the event.

The campus is paid for ``baseline − metered`` during the event, where the baseline comes from
its own meter history by a program's rule, not from our thermal model.  Two rules
(``docs/settlement.md`` gives the program documents and the details):

- ``caiso-10in10``: the mean of the 10 most recent similar non-event days, scaled by the
  day-of ratio over the adjustment window (metered / baseline), the ratio capped to 1 ± 20 %;
- ``pjm-high4of5``: of the 5 most recent similar non-event days, the 4 with the highest mean
  load over the event window, averaged, shifted by the symmetric additive adjustment
  (metered − baseline over the adjustment window, either sign, uncapped).

Similar days are weekdays before the event day within a 45-day look-back, excluding event
days, public holidays (the campus file's country and region) and days with missing data in the
event or adjustment window.  Days, times and minutes are the campus's local ones (its time
zone); a daylight-saving day keeps 1440 minutes of wall-clock time (the skipped hour is
missing, the repeated one holds its later reading).  The adjustment window is
the 3 hours ending 1 hour before the event start.  Everything is per 1-min interval (arrays of
shape (days, 1440)); the pure functions take arrays, :func:`baseline` reads the history.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from edge_agent.clock.calendar import UTC, CampusCalendar
from edge_agent.config.units import parse_clock
from edge_agent.core.arrays import FloatArray
from edge_agent.meter.history import INTERVAL_S, MeterHistory

MINUTES = 1440
LOOKBACK_DAYS = 45
ADJUST_START_S, ADJUST_END_S = 4 * 3600.0, 1 * 3600.0  # before the event start
CAISO_CAP = 0.20
PJM_LOW_USAGE = 0.25  # a day below 25 % of the candidates' mean event load is not typical


class BaselineError(Exception):
    """The baseline cannot be computed (one line for the manager)."""


@dataclass(frozen=True)
class Method:
    name: str
    summary: str
    days: int  # similar days the rule needs


METHODS = {m.name: m for m in (
    Method("caiso-10in10", "CAISO 10-in-10, day-of ratio adjustment capped ±20 %", 10),
    Method("pjm-high4of5", "PJM High 4 of 5, symmetric additive adjustment", 5),
)}
DEFAULT_METHOD = "caiso-10in10"


@dataclass(frozen=True)
class EventWindow:
    day: dt.date  # the campus's local day
    start_s: float  # seconds after its local midnight (a wall-clock reading)
    end_s: float
    calendar: CampusCalendar = UTC

    def __post_init__(self) -> None:
        if not 0 <= self.start_s < self.end_s <= 86400:
            raise BaselineError("the event window must be within one day and end after it "
                                "starts")
        if self.start_s < ADJUST_START_S:
            raise BaselineError("an event starting before 04:00 has no adjustment window on its "
                                "own day; not supported")

    @property
    def event_slice(self) -> slice:
        return slice(int(self.start_s // INTERVAL_S), int(np.ceil(self.end_s / INTERVAL_S)))

    @property
    def adjust_slice(self) -> slice:
        return slice(int((self.start_s - ADJUST_START_S) // INTERVAL_S),
                     int((self.start_s - ADJUST_END_S) // INTERVAL_S))

    def label(self) -> str:
        def hhmm(s: float) -> str:
            return f"{int(s // 3600):02d}:{int(s % 3600 // 60):02d}"
        return f"{self.day.isoformat()} {hhmm(self.start_s)}-{hhmm(self.end_s)}"

    def instant(self, seconds: float) -> float:
        """The campus instant of ``seconds`` after the event day's local midnight."""
        return self.calendar.local_instant(self.day, seconds, strict=False)


@dataclass(frozen=True)
class DayLoads:
    """1-min campus load of whole days: ``kw[d, m]`` for day ``days[d]``, minute m after
    midnight; NaN where the history has no complete interval."""

    days: tuple[dt.date, ...]
    kw: FloatArray

    def row(self, day: dt.date) -> FloatArray | None:
        return self.kw[self.days.index(day)] if day in self.days else None


@dataclass(frozen=True)
class Baseline:
    method: str
    window: EventWindow
    kw: FloatArray  # adjusted baseline of each 1-min interval of the event window
    unadjusted_kw: FloatArray
    adjustment: float  # CAISO: the (capped) ratio; PJM: kW added
    uncapped_adjustment: float
    selected: tuple[dt.date, ...]
    excluded: dict[dt.date, str] = field(default_factory=dict)

    @property
    def minutes_s(self) -> FloatArray:
        """Start of each interval, seconds after midnight."""
        s = self.window.event_slice
        return np.arange(s.start, s.stop, dtype=np.float64) * INTERVAL_S

    @property
    def capped(self) -> bool:
        return self.adjustment != self.uncapped_adjustment


# selection ------------------------------------------------------------------------------
def similar_days(loads: DayLoads, window: EventWindow, event_days: Iterable[dt.date],
                 lookback_days: int = LOOKBACK_DAYS,
                 holidays: dict[dt.date, str] | None = None
                 ) -> tuple[list[dt.date], dict[dt.date, str]]:
    """Eligible days, most recent first, and why each other day before the event was not
    (``holidays``: date → name)."""
    events = set(event_days)
    holidays = holidays or {}
    eligible, excluded = [], {}
    first = window.day - dt.timedelta(days=lookback_days)
    needed = np.r_[window.event_slice, window.adjust_slice]
    for d in sorted((d for d in loads.days if first <= d < window.day), reverse=True):
        if d.weekday() >= 5:
            excluded[d] = "weekend"
        elif d in holidays:
            excluded[d] = f"holiday ({holidays[d]})"
        elif d in events:
            excluded[d] = "event day"
        elif np.isnan(loads.kw[loads.days.index(d), needed]).any():
            excluded[d] = "missing data in the event or adjustment window"
        else:
            eligible.append(d)
    return eligible, excluded


def _too_few(method: Method, window: EventWindow, found: int) -> BaselineError:
    return BaselineError(f"{method.name} needs {method.days} similar days before "
                         f"{window.day.isoformat()} within {LOOKBACK_DAYS} days; the history "
                         f"has {found}")


def high_4_of_5(event_means: FloatArray) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """PJM's selection among 5 candidates (most recent first) by mean event-window load:
    (indices kept, the highest 4 in candidate order; indices of low-usage days dropped)."""
    low = np.flatnonzero(event_means < PJM_LOW_USAGE * event_means.mean())
    if len(low):
        return np.array([], dtype=np.intp), low
    order = np.argsort(-event_means, kind="stable")[:4]
    return np.sort(order), low


# the adjusted profiles (pure) -------------------------------------------------------------
def caiso_profile(days_kw: FloatArray, day_of_kw: FloatArray, window: EventWindow
                  ) -> tuple[FloatArray, FloatArray, float, float]:
    """(adjusted, unadjusted, ratio, uncapped ratio) over the event window from the selected
    days' (D, 1440) loads and the event day's own (1440,) load."""
    profile = days_kw.mean(axis=0)
    base_adj = float(profile[window.adjust_slice].mean())
    actual_adj = float(day_of_kw[window.adjust_slice].mean())
    uncapped = actual_adj / base_adj if base_adj > 0 else 1.0
    ratio = float(np.clip(uncapped, 1.0 - CAISO_CAP, 1.0 + CAISO_CAP))
    unadjusted = profile[window.event_slice]
    return unadjusted * ratio, unadjusted, ratio, uncapped


def pjm_profile(days_kw: FloatArray, day_of_kw: FloatArray, window: EventWindow
                ) -> tuple[FloatArray, FloatArray, float, float]:
    """(adjusted, unadjusted, kW added, same) for PJM's symmetric additive adjustment."""
    profile = days_kw.mean(axis=0)
    added = float(day_of_kw[window.adjust_slice].mean() - profile[window.adjust_slice].mean())
    unadjusted = profile[window.event_slice]
    return unadjusted + added, unadjusted, added, added


def compute_baseline(loads: DayLoads, day_of_kw: FloatArray, window: EventWindow, method: str,
                     event_days: Iterable[dt.date] = (),
                     holidays: dict[dt.date, str] | None = None) -> Baseline:
    """The baseline of ``window`` by ``method`` from whole-day loads and the event day's own
    load (metered, or predicted); raises :class:`BaselineError` if it cannot be computed."""
    rule = METHODS.get(method)
    if rule is None:
        raise BaselineError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    if np.isnan(day_of_kw[window.adjust_slice]).any():
        raise BaselineError(f"the history has no complete data for the adjustment window of "
                            f"{window.label()} (3 h ending 1 h before the start)")
    eligible, excluded = similar_days(loads, window, event_days, holidays=holidays)
    if method == "caiso-10in10":
        if len(eligible) < rule.days:
            raise _too_few(rule, window, len(eligible))
        selected = eligible[:rule.days]
        adjusted, raw, value, uncapped = caiso_profile(_rows(loads, selected), day_of_kw, window)
    else:
        selected = _pjm_select(loads, window, eligible, excluded, rule)
        adjusted, raw, value, uncapped = pjm_profile(_rows(loads, selected), day_of_kw, window)
    # the days skipped on the way to the oldest day used (not the whole look-back)
    shown = {d: why for d, why in sorted(excluded.items(), reverse=True) if d > min(selected)}
    return Baseline(method=method, window=window, kw=adjusted, unadjusted_kw=raw,
                    adjustment=value, uncapped_adjustment=uncapped, selected=tuple(selected),
                    excluded=shown)


def _rows(loads: DayLoads, days: list[dt.date]) -> FloatArray:
    return loads.kw[[loads.days.index(d) for d in days]]


def _pjm_select(loads: DayLoads, window: EventWindow, eligible: list[dt.date],
                excluded: dict[dt.date, str], rule: Method) -> list[dt.date]:
    """The 5 most recent eligible days, low-usage days replaced by earlier ones, then the
    highest 4 of them."""
    pool = list(eligible)
    while True:
        if len(pool) < rule.days:
            raise _too_few(rule, window, len(pool))
        candidates = pool[:rule.days]
        means = _rows(loads, candidates)[:, window.event_slice].mean(axis=1)
        keep, low = high_4_of_5(means)
        if not len(low):
            for i in sorted(set(range(rule.days)) - set(keep.tolist())):
                excluded[candidates[i]] = "not among the highest 4 of 5"
            return [candidates[i] for i in keep]
        for i in low:
            excluded[candidates[i]] = "low usage (< 25 % of the candidates' event-window mean)"
            pool.remove(candidates[i])


# reading the history ------------------------------------------------------------------------
def day_loads(history: MeterHistory, days: Iterable[dt.date],
              calendar: CampusCalendar = UTC) -> DayLoads:
    """Whole-day 1-min loads of ``days`` by local wall-clock minute (NaN where no complete
    interval is stored: an interval with a held or modelled reading is not measured load)."""
    ordered = tuple(sorted(set(days)))
    kw = np.full((len(ordered), MINUTES), np.nan)
    for i, d in enumerate(ordered):
        start, end = calendar.midnight(d), calendar.midnight(d + dt.timedelta(days=1))
        rows = history.read_arrays(start, end)
        minute = np.rint(calendar.seconds_of_day(rows.start_s) / INTERVAL_S).astype(np.intp)
        ok = rows.complete & (minute >= 0) & (minute < MINUTES)
        kw[i, minute[ok]] = rows.mean_kw[ok]
    return DayLoads(ordered, kw)


def lookback(window: EventWindow) -> list[dt.date]:
    """The look-back days before the event."""
    return [window.day - dt.timedelta(days=k) for k in range(LOOKBACK_DAYS, 0, -1)]


def dispatched_days(history: MeterHistory, window: EventWindow) -> set[dt.date]:
    """The days of the look-back on which the leader followed a commitment above zero (the
    history records it every minute, whoever made the plan), and the days the history marks
    as event days."""
    first = window.calendar.midnight(window.day - dt.timedelta(days=LOOKBACK_DAYS))
    dispatched = history.dispatched(first, window.calendar.midnight(window.day))
    return {window.calendar.day_of(s) for s, _, _ in dispatched} | set(history.event_days())


def window_baseline(history: MeterHistory, window: EventWindow, method: str = DEFAULT_METHOD,
                    event_days: Iterable[dt.date] = (),
                    holidays: dict[dt.date, str] | None = None) -> Baseline:
    """The settlement baseline of an event from the meter history (its metered event day);
    the days the campus was dispatched (the history's record of what the leader followed, its
    marked event days) and ``event_days`` (the utility's event dates) are never similar days,
    nor are ``holidays``."""
    _check_span(history, window)
    loads = day_loads(history, [*lookback(window), window.day], window.calendar)
    own = loads.row(window.day)
    assert own is not None
    events = set(event_days) | dispatched_days(history, window)
    return compute_baseline(loads, own, window, method, events, holidays)


def baseline(history: MeterHistory, event_date: dt.date | str, start_hhmm: str | float,
             end_hhmm: str | float, method: str = DEFAULT_METHOD,
             event_days: Iterable[dt.date] = (), calendar: CampusCalendar = UTC) -> Baseline:
    """The contract's form (docs/settlement.md): ``baseline(history, "2026-07-15", "16:00",
    "17:00", "caiso-10in10").kw`` is the baseline of each 1-min interval of the event; times
    are "HH:MM" or seconds after midnight."""
    day = event_date if isinstance(event_date, dt.date) else dt.date.fromisoformat(event_date)

    def seconds(x: str | float) -> float:
        return parse_clock(x) if isinstance(x, str) else float(x)
    window = EventWindow(day, seconds(start_hhmm), seconds(end_hhmm), calendar)
    return window_baseline(history, window, method, event_days)


def _check_span(history: MeterHistory, window: EventWindow) -> None:
    span = history.span()
    if span is None:
        raise BaselineError(f"the meter history {history.path} is empty")
    first, last = span
    needed = (window.instant(window.start_s - ADJUST_START_S),
              window.instant(window.end_s - INTERVAL_S))
    if not (first <= needed[0] and needed[1] <= last):
        day_of, at = window.calendar.day_of, window.calendar.format
        raise BaselineError(f"the event {window.label()} is outside the history "
                            f"({day_of(first).isoformat()} to {day_of(last).isoformat()}; "
                            f"{history.path} holds {at(first)} to {at(last)}, the event needs "
                            f"{at(needed[0])} to {at(needed[1])})")
