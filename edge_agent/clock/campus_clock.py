"""One time law for every process of a campus, production and test alike.

    campus_time = origin + (wall − epoch) · time_scale        [s of (virtual) UTC]

In production the campus clock is the wall clock (origin = epoch = 0, time scale 1): campus
time is UTC, synchronised by NTP on every host.  Control periods are instants of that absolute
time, aligned to the control step: tick k is at campus time k·h.  So processes started at any
moments on any hosts agree on tick numbers and instants with no shared argument.  An
accelerated campus (tests, the launcher) is the same law on a virtual UTC clock: a chosen
calendar instant (``--start``) at a wall instant (``--epoch``) shared by its processes, plus K
× the wall time elapsed since (``docs/keys.md``, *Ticks*).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

from edge_agent.clock.calendar import UTC, CampusCalendar

CAMPUS_TIME_RANGE = (0.0, 4.1e9)  # campus instants, s of UTC: 1970 to 2099


@dataclass(frozen=True)
class CampusClock:
    epoch: float = 0.0  # wall unix s at which the campus clock reads ``origin_s``
    origin_s: float = 0.0  # campus instant [s of virtual UTC] at the epoch
    time_scale: float = 1.0

    def __post_init__(self) -> None:
        if not (self.time_scale > 0 and math.isfinite(self.time_scale)):
            raise ValueError(f"time scale must be a positive number; got {self.time_scale}")

    @classmethod
    def from_args(cls, epoch: float | None, start: str | None, time_scale: float,
                  calendar: CampusCalendar = UTC) -> CampusClock:
        """The wall clock without ``start`` and ``epoch``; else the virtual clock that reads
        ``start`` (a calendar instant, parsed by ``calendar``: ``HH:MM`` is the next such
        local time after the epoch) at wall time ``epoch``.  ValueError if only one of them
        is given, or if an accelerated clock has neither: its processes would each run a
        clock of their own."""
        if (epoch is None) != (start is None):
            raise ValueError("--start and --epoch go together: the campus instant and the "
                             "wall time at which the campus clock reads it, the same for "
                             "every process of the run")
        if epoch is None or start is None:
            if time_scale != 1.0:
                raise ValueError(f"--time-scale {time_scale:g} needs --start and --epoch, the "
                                 "same for every process of the run (real time needs neither)")
            return cls()
        return cls(epoch=float(epoch), origin_s=calendar.parse(start, float(epoch)),
                   time_scale=float(time_scale))

    @property
    def real_time(self) -> bool:
        """The wall clock itself (production)."""
        return self.time_scale == 1.0 and self.origin_s == self.epoch

    def run_end(self, duration_s: float | None) -> float | None:
        """The campus instant a run of ``duration_s`` ends: from ``--start`` (the origin) when
        there is one, else from now; None: until stopped."""
        if duration_s is None:
            return None
        return (self.campus_time() if self.real_time else self.origin_s) + duration_s

    def campus_time(self, wall: float | None = None) -> float:
        wall = time.time() if wall is None else wall
        return self.origin_s + (wall - self.epoch) * self.time_scale

    def wall_time(self, campus_time: float) -> float:
        return self.epoch + (campus_time - self.origin_s) / self.time_scale

    @staticmethod
    def tick_time(tick: int, step: float) -> float:
        """Campus instant of tick k: k·h."""
        return tick * step

    @staticmethod
    def tick_at(campus_time: float, step: float) -> int:
        """The first tick at or after ``campus_time``."""
        return math.ceil(campus_time / step - 1e-9)

    @staticmethod
    def tick_of(campus_time: float, step: float) -> int:
        """The tick in progress at ``campus_time`` (the last one at or before it)."""
        return math.floor(campus_time / step + 1e-9)

    def sleep_until(self, campus_time: float, stop: threading.Event | None = None) -> bool:
        """Sleep until the wall time of ``campus_time``; False if ``stop`` was set first."""
        remaining = self.wall_time(campus_time) - time.time()
        if stop is None:
            if remaining > 0:
                time.sleep(remaining)
            return True
        return not stop.wait(remaining) if remaining > 0 else not stop.is_set()
