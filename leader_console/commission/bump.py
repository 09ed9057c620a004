"""Find a bump test in the setpoint trend: the setpoint raised and put back.

A bump is a rise of BUMP_MIN_C … BUMP_MAX_C that returns to within SETTLE_C of the value
before it after BUMP_MIN_S … BUMP_MAX_S.  A schedule's night setup (a rise that stays up for
the night) and its morning steps are not bumps.  An integrator's bump tests are alike (the same
rise each time): where the log holds rises of different sizes, the largest ones are the tests
and the smaller ones a schedule's own (a hotel's guest-room programme raises the weighted
setpoint by about 0.5 °C for an hour every evening), :func:`bump_tests`, unless the integrator
says what size their tests were (``leader-console commission --bump-size``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edge_agent.core.arrays import FloatArray

BUMP_MIN_C, BUMP_MAX_C = 0.3, 3.0
BUMP_MIN_S, BUMP_MAX_S = 600.0, 7200.0
SETTLE_C = 0.1
STEP_S = 60.0


@dataclass(frozen=True)
class Bump:
    start: int  # index of the first raised minute
    end: int  # index of the first minute back
    size_c: float

    def duration_s(self) -> float:
        return (self.end - self.start) * STEP_S


def find_bumps(setpoint: FloatArray) -> list[Bump]:
    steps = np.diff(setpoint)
    rises = np.flatnonzero((steps >= BUMP_MIN_C) & (steps <= BUMP_MAX_C))
    bumps: list[Bump] = []
    longest = int(BUMP_MAX_S / STEP_S)
    for k in rises:
        before, raised = setpoint[k], setpoint[k + 1]
        window = setpoint[k + 1:k + 2 + longest]
        if not np.all(np.isfinite(window)) or not np.isfinite(before):
            continue
        back = np.flatnonzero(np.abs(window - before) <= SETTLE_C)
        if len(back) == 0:
            continue
        end = k + 1 + int(back[0])
        held = setpoint[k + 1:end]
        if (end - k - 1) * STEP_S < BUMP_MIN_S or np.ptp(held) > SETTLE_C:
            continue
        bumps.append(Bump(int(k + 1), int(end), float(raised - before)))
    return bumps


def bump_tests(bumps: list[Bump], size_c: float | None = None) -> list[Bump]:
    """The deliberate tests among ``bumps``: those of ``size_c`` if the integrator says what
    they ran, else of the largest size (within SETTLE_C either way).  The largest is a guess: a
    building whose own programme makes larger rises than the tests (the large hotel's, 1.7 °C
    of weighted setpoint on a few days of a fortnight) needs ``size_c``."""
    if not bumps:
        return []
    size = max(b.size_c for b in bumps) if size_c is None else size_c
    return [b for b in bumps if abs(b.size_c - size) <= SETTLE_C]
