"""The campus main meter as the OpenADR 3 VEN heard it: complete readings by wall time.

The meter publishes the campus sum every tick on ``dr/<campus>/meter/campus``; the console's
link hands each reading to :meth:`MeterSamples.add` (on Zenoh's threads).  A report interval
is then summarised from the readings inside it (:meth:`MeterSamples.window`): mean, peak, last
and how much of the interval they cover.  A reading that misses buildings is not the campus
load and is not kept.  Kept in memory only: a VEN that was not running during an interval
reports it as missing (docs/openadr.md).
"""

from __future__ import annotations

import bisect
import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

from edge_agent.net.wire import CampusMeter

KEPT = 200_000  # readings (55 h at one a second)


@dataclass(frozen=True)
class Window:
    mean_kw: float
    peak_kw: float
    last_kw: float
    coverage: float  # 0..1 of the interval the readings span


class MeterSamples:
    def __init__(self, kept: int = KEPT) -> None:
        self._times: deque[float] = deque(maxlen=kept)
        self._kw: deque[float] = deque(maxlen=kept)
        self._lock = threading.Lock()

    def add(self, meter: CampusMeter) -> None:
        if not meter.complete:
            return
        with self._lock:
            if self._times and meter.wall_time_s <= self._times[-1]:
                return  # a repeated or reordered sample
            self._times.append(float(meter.wall_time_s))
            self._kw.append(float(meter.power_kw))

    def window(self, start_s: float, end_s: float) -> Window | None:
        """The readings in [start, end) of wall time; None if there are none."""
        with self._lock:
            times = list(self._times)
            values = list(self._kw)
        a, b = bisect.bisect_left(times, start_s), bisect.bisect_left(times, end_s)
        if b <= a:
            return None
        t, kw = np.asarray(times[a:b]), np.asarray(values[a:b])
        spacing = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
        coverage = min(1.0, len(t) * spacing / (end_s - start_s)) if end_s > start_s else 0.0
        return Window(float(kw.mean()), float(kw.max()), float(kw[-1]), coverage)
