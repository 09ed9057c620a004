"""Clock sanity across hosts: each sender's wall-clock offset, from the messages it sends.

Campus time is each host's wall clock (docs/keys.md, *Ticks*), so a host whose clock is off by
δ samples, publishes and waits δ early or late.  Every envelope carries the sender's
``wall_time_s`` at publication; a receiver that notes its own wall time at arrival sees
``sent − received = δ − latency``.  The latency is positive and, on a LAN, milliseconds, so the
largest value over the last ``window`` messages estimates δ (the message that waited least),
biased low by the smallest latency.  An estimate beyond ``WARN_S`` in magnitude is flagged:
``leader-console status`` names the building, the campus dashboard logs it.

A process also judges its own clock (:class:`ClockAlarm`): the median over its peers of their
offsets, negated, is its own offset when the others keep time; beyond ``OWN_FRACTION`` of the
control period it ticks that much early or late against them, and it logs an ERROR saying so
(again every ``repeat_s`` while it lasts, and once when it is back).

``CAMPUS_DR_TEST_CLOCK_OFFSET_S`` (tests only, docs/deploy.md): a process started with it
behaves as a host whose clock is off by that many seconds — :func:`apply_injected_offset`
shifts its ``time.time`` (campus clock, envelopes, everything) by that amount.
"""

from __future__ import annotations

import logging
import math
import os
import statistics
import threading
import time
from collections import deque

WARN_S = 0.2  # NTP/chrony on a LAN keeps hosts within milliseconds: 0.2 s means it is not running
OWN_FRACTION = 0.1  # of the control period: a tick that early or late is a clock to fix
OFFSET_ENV = "CAMPUS_DR_TEST_CLOCK_OFFSET_S"


class OffsetEstimator:
    """Per sender: the largest ``sent − received`` of its last ``window`` messages."""

    def __init__(self, window: int = 32, warn_s: float = WARN_S) -> None:
        self.window = window
        self.warn_s = warn_s
        self._samples: dict[str, deque[float]] = {}
        self._lock = threading.Lock()

    def observe(self, sender: str, sent_wall_s: float, received_wall_s: float | None = None
                ) -> None:
        received = time.time() if received_wall_s is None else received_wall_s
        difference = sent_wall_s - received
        if not math.isfinite(difference):
            return
        with self._lock:
            self._samples.setdefault(sender, deque(maxlen=self.window)).append(difference)

    def offset(self, sender: str) -> float | None:
        with self._lock:
            samples = self._samples.get(sender)
            return max(samples) if samples else None

    def offsets(self) -> dict[str, float]:
        with self._lock:
            return {s: max(v) for s, v in self._samples.items() if v}

    def flagged(self) -> dict[str, float]:
        """Senders whose clock is off by more than ``warn_s`` (either way)."""
        return {s: v for s, v in self.offsets().items() if abs(v) > self.warn_s}


class ClockAlarm:
    """This process's own clock against its peers': ERROR lines while it is off."""

    def __init__(self, estimator: OffsetEstimator, period_wall_s: float,
                 repeat_s: float = 600.0, fraction: float = OWN_FRACTION) -> None:
        self.estimator = estimator
        self.limit_s = max(fraction * period_wall_s, estimator.warn_s)
        self.repeat_s = repeat_s
        self._said_at: float | None = None  # wall time of the last ERROR, None while fine

    def own_offset(self) -> tuple[float, int] | None:
        """(this clock's offset estimate [s], peers it rests on), None before any message."""
        offsets = list(self.estimator.offsets().values())
        return (-statistics.median(offsets), len(offsets)) if offsets else None

    def check(self, now_wall_s: float | None = None) -> tuple[int, str] | None:
        """(log level, line) to log now: ERROR for the clock off, WARNING for back; else
        None."""
        now = time.time() if now_wall_s is None else now_wall_s
        estimate = self.own_offset()
        if estimate is None:
            return None
        offset, peers = estimate
        if abs(offset) <= self.limit_s:
            if self._said_at is None:
                return None
            self._said_at = None
            return logging.WARNING, (f"clock back within ±{self.limit_s:g} s of its {peers} "
                                     f"peers ({offset:+.3f} s)")
        if self._said_at is not None and now - self._said_at < self.repeat_s:
            return None
        self._said_at = now
        side = "late" if offset < 0 else "early"
        return logging.ERROR, (
            f"CLOCK OFF: this host's clock is {offset:+.2f} s against the median of its {peers} "
            f"peers (limit ±{self.limit_s:g} s): it ticks {abs(offset):.2f} s {side}; is "
            "NTP/chrony running here?")


def apply_injected_offset(environ: dict[str, str] | None = None) -> float:
    """Tests only: shift this process's ``time.time`` by ``$CAMPUS_DR_TEST_CLOCK_OFFSET_S``
    (a host whose clock is off); returns the offset applied (0 without the variable)."""
    text = (os.environ if environ is None else environ).get(OFFSET_ENV)
    if not text:
        return 0.0
    offset = float(text)
    if not math.isfinite(offset):
        raise ValueError(f"{OFFSET_ENV}={text!r} is not a finite number")
    real_time = time.time
    time.time = lambda: real_time() + offset
    return offset
