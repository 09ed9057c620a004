"""The campus's calendar: its IANA time zone, local days and times, and the instants they name.

Campus time is absolute: seconds of (virtual) UTC since the Unix epoch, the same on every host
(``docs/keys.md``, *Ticks*).  People speak local time: the campus file names its time zone
(``time_zone = "America/Los_Angeles"``), and the calendar turns a local day and time into an
instant and back.  A local time that does not exist (the hour skipped when daylight saving
starts) or that exists twice (the hour repeated when it ends) is refused with a one-line reason
instead of being guessed.  The ambient profile is a function of the local time of day
(:meth:`CampusCalendar.seconds_of_day`, vectorized), so it repeats every day.
"""

from __future__ import annotations

import datetime as dt
import math
import re
from dataclasses import dataclass
from functools import cached_property
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

import numpy as np
from numpy.typing import NDArray

DAY_S = 86400.0
QUARTER_HOUR_S = 900.0
_CLOCK = re.compile(r"^(\d{1,2}):(\d{2})(?::(\d{2}))?$")


class CalendarError(ValueError):
    """A local time that names no instant, or two; the message says which and why."""


def zone(name: str) -> ZoneInfo:
    """The IANA time zone ``name``; ValueError naming it if the system does not know it."""
    try:
        return ZoneInfo(name)
    except (ZoneInfoNotFoundError, ValueError):
        raise ValueError(f"unknown time zone {name!r}: use an IANA name such as "
                         "'America/Los_Angeles' or 'UTC'") from None


@dataclass(frozen=True)
class CampusCalendar:
    """Local days and times of one campus (its IANA time zone)."""

    time_zone: str = "UTC"

    @cached_property
    def zone(self) -> ZoneInfo:
        return zone(self.time_zone)

    # instant → local -----------------------------------------------------------------------
    def local(self, t: float) -> dt.datetime:
        """The aware local datetime of instant ``t``."""
        return dt.datetime.fromtimestamp(t, self.zone)

    def day_of(self, t: float) -> dt.date:
        """The local calendar day of instant ``t``."""
        return self.local(t).date()

    def midnight(self, day: dt.date) -> float:
        """The instant the local ``day`` starts (00:00 exists in every IANA zone used for
        buildings; where it would not, the first instant of the day)."""
        return self.local_instant(day, 0.0, strict=False)

    def seconds_of_day(self, t: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Seconds since the local midnight of each instant, as a wall clock reads them
        (vectorized): (t + UTC offset at t) mod one day.  On a daylight-saving day the reading
        jumps or repeats an hour, as a wall clock does."""
        times = np.asarray(t, dtype=np.float64)
        return np.asarray(np.mod(times + self.utc_offsets(times), DAY_S), dtype=np.float64)

    def utc_offsets(self, times: NDArray[np.float64]) -> NDArray[np.float64]:
        """The UTC offset [s] in force at each instant: one lookup per distinct quarter hour
        (every zone changes its offset on a quarter hour of UTC)."""
        if self.time_zone == "UTC":
            return np.zeros(np.shape(times))
        bins = np.floor(times / QUARTER_HOUR_S)
        unique, inverse = np.unique(bins, return_inverse=True)
        table = np.array([self._utc_offset((float(b) + 0.5) * QUARTER_HOUR_S) for b in unique])
        return np.asarray(table[inverse].reshape(times.shape), dtype=np.float64)

    def _utc_offset(self, t: float) -> float:
        offset = self.local(t).utcoffset()
        return 0.0 if offset is None else offset.total_seconds()

    # local → instant -----------------------------------------------------------------------
    def local_instant(self, day: dt.date, seconds: float, strict: bool = True) -> float:
        """The instant of local ``day`` at ``seconds`` after its midnight (a wall-clock
        reading: 16:00 is 57600 s whatever the day's length); ``strict``: refuse a reading
        that does not exist or exists twice (a daylight-saving change) with
        :class:`CalendarError`."""
        whole = math.floor(seconds)
        naive = dt.datetime.combine(day, dt.time()) + dt.timedelta(seconds=whole)
        candidates = [naive.replace(tzinfo=self.zone, fold=fold) for fold in (0, 1)]
        instants = sorted({c.timestamp() for c in candidates})
        valid = [t for t in instants if self.local(t).replace(tzinfo=None) == naive]
        text = f"{naive:%Y-%m-%d %H:%M} in {self.time_zone}"
        if strict and len(valid) > 1:
            raise CalendarError(f"{text} happens twice (daylight saving time ends): give the "
                                "instant with its UTC offset, e.g. 2026-11-01T01:30-07:00")
        if strict and not valid:
            raise CalendarError(f"{text} does not exist (daylight saving time starts): choose "
                                "another time")
        base = valid[0] if valid else instants[0]
        return base + (seconds - whole)

    def parse(self, text: str, now: float) -> float:
        """An instant from what a person types: ``HH:MM`` (the next such local time after
        ``now``), ``YYYY-MM-DDTHH:MM`` (local; a space works too), or an ISO 8601 instant with
        its offset or ``Z``."""
        text = text.strip()
        clock = _CLOCK.match(text)
        if clock is not None:
            hours, minutes, secs = int(clock[1]), int(clock[2]), int(clock[3] or 0)
            if hours > 23 or minutes > 59 or secs > 59:
                raise CalendarError(f"time of day out of range: {text!r}")
            seconds = hours * 3600.0 + minutes * 60.0 + secs
            day = self.day_of(now)
            when = self.local_instant(day, seconds)
            return when if when >= now else self.local_instant(day + dt.timedelta(days=1),
                                                                seconds)
        try:
            parsed = dt.datetime.fromisoformat(text.replace(" ", "T", 1))
        except ValueError:
            raise CalendarError(f"expected HH:MM (the next such local time) or "
                                f"YYYY-MM-DDTHH:MM (local); got {text!r}") from None
        if parsed.tzinfo is not None:
            return parsed.timestamp()
        midnight = dt.datetime.combine(parsed.date(), dt.time())
        return self.local_instant(parsed.date(), (parsed - midnight).total_seconds())

    # showing -------------------------------------------------------------------------------
    def format(self, t: float, seconds: bool = False) -> str:
        """``2026-07-15 16:00 PDT`` (with seconds if asked)."""
        return self.local(t).strftime("%Y-%m-%d %H:%M:%S %Z" if seconds else
                                      "%Y-%m-%d %H:%M %Z")

    def iso(self, t: float) -> str:
        """``2026-07-15T15:45:00-07:00``: the instant as ``--start`` takes it, unambiguously."""
        return self.local(t).isoformat(timespec="seconds")

    def format_time(self, t: float) -> str:
        """``16:00:05``: the local time of day only, for lines that already show the day."""
        return self.local(t).strftime("%H:%M:%S")


UTC = CampusCalendar("UTC")
