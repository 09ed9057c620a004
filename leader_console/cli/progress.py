"""A progress bar on stderr for long runs: shown only on a terminal and after the first second."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressBar:
    def __init__(self, label: str, stream: TextIO | None = None, delay_s: float = 1.0,
                 width: int = 30, enabled: bool | None = None) -> None:
        self.stream = stream or sys.stderr
        self.enabled = self.stream.isatty() if enabled is None else enabled
        self.label = label
        self.delay_s = delay_s
        self.width = width
        self.started = time.monotonic()
        self.shown = False

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        elapsed = time.monotonic() - self.started
        if elapsed < self.delay_s and fraction < 1.0:
            return
        if fraction >= 1.0 and not self.shown:
            return  # finished within the delay: never draw
        filled = int(self.width * min(max(fraction, 0.0), 1.0))
        bar = "#" * filled + "-" * (self.width - filled)
        self.stream.write(f"\r{self.label} [{bar}] {100 * fraction:5.1f}%  {elapsed:5.1f} s")
        if fraction >= 1.0:
            self.stream.write("\n")
        self.stream.flush()
        self.shown = True
