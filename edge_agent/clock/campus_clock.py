"""The campus clock shared by every process of a run.

    campus_time = start + (wall − epoch) · time_scale

``epoch`` is a unix time (seconds) that all processes of a run are given, ``start`` the campus
time of day (seconds after midnight) at that epoch, ``time_scale`` K runs the campus K times
faster than the wall clock (1 = real time).  Control periods are ticks of the campus clock:
tick k is at campus time ``start + k·h``, so every agent of a run samples at the same instants.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass

from edge_agent.config.units import parse_clock


@dataclass(frozen=True)
class CampusClock:
    epoch: float  # unix s
    start_s: float  # campus s after midnight at the epoch
    time_scale: float = 1.0

    def __post_init__(self) -> None:
        if not (self.time_scale > 0 and math.isfinite(self.time_scale)):
            raise ValueError(f"time scale must be a positive number; got {self.time_scale}")

    @classmethod
    def from_args(cls, epoch: float | None, start: str | None, time_scale: float) -> CampusClock:
        """``epoch`` None: now; ``start`` "HH:MM[:SS]" or None: the wall clock's time of day at
        the epoch (local time)."""
        epoch = time.time() if epoch is None else float(epoch)
        if start is None:
            local = time.localtime(epoch)
            start_s = local.tm_hour * 3600 + local.tm_min * 60 + local.tm_sec + epoch % 1.0
        else:
            start_s = parse_clock(start)
        return cls(epoch=epoch, start_s=float(start_s), time_scale=float(time_scale))

    def campus_time(self, wall: float | None = None) -> float:
        wall = time.time() if wall is None else wall
        return self.start_s + (wall - self.epoch) * self.time_scale

    def wall_time(self, campus_time: float) -> float:
        return self.epoch + (campus_time - self.start_s) / self.time_scale

    def tick_time(self, tick: int, step: float) -> float:
        """Campus time of tick k."""
        return self.start_s + tick * step

    def tick_at(self, campus_time: float, step: float) -> int:
        """The first tick at or after ``campus_time``."""
        return math.ceil((campus_time - self.start_s) / step - 1e-9)

    def sleep_until(self, campus_time: float, stop: threading.Event | None = None) -> bool:
        """Sleep until the wall time of ``campus_time``; False if ``stop`` was set first."""
        remaining = self.wall_time(campus_time) - time.time()
        if stop is None:
            if remaining > 0:
                time.sleep(remaining)
            return True
        return not stop.wait(remaining) if remaining > 0 else not stop.is_set()
