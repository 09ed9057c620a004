"""Which buildings sit out which days: the manager's exclusions ("skip B3 today").

An exclusion names a building and a range of local calendar days of the campus (its time zone,
``edge_agent/clock/calendar.py``).  On those days the building is a declared non-follower: it
draws its baseline (so its baseline stays in the campus baseline), sheds nothing, writes nothing
to its BMS, and publishes ``following = 0`` so that its out-neighbours drop it; the planner, the
ceiling and the leader's trajectory sum S_a, S_b over the others, which carry its share, and a
building that hears the leader only through excluded ones is cut off and counted out too
(``edge_agent/core/saturation.py``).  Beyond the paper, which assumes every building takes part
in every event (docs/design.md, "Beyond the paper").

The exclusions travel with the plan (``edge_agent/net/wire.py``: ``LeaderPlan`` v2), so one
list is the truth for the console's decision log, the leader and every agent.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterable, Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from edge_agent.clock.calendar import UTC, CampusCalendar
from edge_agent.core.arrays import BoolArray

MAX_EXCLUSIONS = 256  # a bound on the work of every receiver (the wire checks it)
MAX_DAYS = 366  # one exclusion spans at most a year


class Exclusion(BaseModel):
    """``building`` takes no part in any event on the local days ``first_day``…``last_day``."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    building: str = Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")
    first_day: dt.date
    last_day: dt.date
    reason: str = Field(default="", max_length=200)

    @model_validator(mode="after")
    def _ordered(self) -> Exclusion:
        if self.last_day < self.first_day:
            raise ValueError(f"last_day {self.last_day} is before first_day {self.first_day}")
        if (self.last_day - self.first_day).days >= MAX_DAYS:
            raise ValueError(f"an exclusion spans at most {MAX_DAYS} days")
        return self

    def covers(self, day: dt.date) -> bool:
        return self.first_day <= day <= self.last_day

    def describe(self) -> str:
        days = self.first_day.isoformat() if self.first_day == self.last_day else \
            f"{self.first_day.isoformat()}…{self.last_day.isoformat()}"
        return f"{self.building} {days}" + (f" ({self.reason})" if self.reason else "")


Exclusions = tuple[Exclusion, ...]


def excluded_on(exclusions: Iterable[Exclusion], day: dt.date) -> frozenset[str]:
    """The buildings excluded on the local ``day``."""
    return frozenset(e.building for e in exclusions if e.covers(day))


def excluded_at(exclusions: Iterable[Exclusion], t: float,
                calendar: CampusCalendar = UTC) -> frozenset[str]:
    """The buildings excluded at instant ``t`` (its local day)."""
    return excluded_on(exclusions, calendar.day_of(t))


def days_between(start_s: float, end_s: float, calendar: CampusCalendar = UTC
                 ) -> list[dt.date]:
    """The local days an interval [start_s, end_s] touches (an event over midnight: two)."""
    first, last = calendar.day_of(start_s), calendar.day_of(max(start_s, end_s))
    return [first + dt.timedelta(days=k) for k in range((last - first).days + 1)]


def excluded_during(exclusions: Iterable[Exclusion], ids: Sequence[str], start_s: float,
                    end_s: float, calendar: CampusCalendar = UTC) -> BoolArray:
    """Per building of ``ids``: excluded on any local day the event touches (an event does not
    count on a building for part of it)."""
    days = days_between(start_s, end_s, calendar)
    out = {e.building for e in exclusions if any(e.covers(d) for d in days)}
    return np.array([b in out for b in ids], dtype=bool)


def with_exclusion(exclusions: Exclusions, new: Exclusion) -> Exclusions:
    """``exclusions`` plus ``new`` (its days taken out of the building's others first, so that
    the newest reason is the one shown)."""
    return (*without_days(exclusions, new.building, new.first_day, new.last_day), new)


def without_days(exclusions: Exclusions, building: str, first: dt.date, last: dt.date
                 ) -> Exclusions:
    """``exclusions`` with ``building`` included again on ``first``…``last`` (an exclusion
    overlapping them is cut, or split in two)."""
    one = dt.timedelta(days=1)
    kept: list[Exclusion] = []
    for e in exclusions:
        if e.building != building or e.last_day < first or e.first_day > last:
            kept.append(e)
            continue
        if e.first_day < first:
            kept.append(e.model_copy(update={"last_day": first - one}))
        if e.last_day > last:
            kept.append(e.model_copy(update={"first_day": last + one}))
    return tuple(kept)


def current(exclusions: Exclusions, today: dt.date) -> Exclusions:
    """The exclusions not yet over on ``today`` (what a new plan needs to carry)."""
    return tuple(e for e in exclusions if e.last_day >= today)
