"""The heartbeat watchdog a BMS runs for a demand-response (DR) override.

The DR agent writes the zone setpoint at its priority and a heartbeat counter that changes
every control period.  If the counter stops changing for ``timeout_s`` (wall seconds, as a real
BMS program counts) while the DR slot is occupied, the BMS relinquishes the slot itself: a dead
agent never leaves a building on its override.  Pure and clock-free: the caller passes the time.
"""

from __future__ import annotations

import math


class HeartbeatWatchdog:
    """``observe`` once per scan; True means: relinquish the DR slot now."""

    def __init__(self, timeout_s: float) -> None:
        if not (timeout_s > 0 and math.isfinite(timeout_s)):
            raise ValueError(f"heartbeat timeout must be positive; got {timeout_s}")
        self.timeout_s = timeout_s
        self._beat: float | None = None
        self._changed_at: float | None = None  # None: not armed (the DR slot is empty)

    def observe(self, beat: float, dr_slot_occupied: bool, now_s: float) -> bool:
        if self._changed_at is None or beat != self._beat or not dr_slot_occupied:
            # alive, or not armed: silence counts from the last change while armed
            self._beat = beat
            self._changed_at = now_s if dr_slot_occupied else None
            return False
        if now_s - self._changed_at >= self.timeout_s:
            self._changed_at = now_s  # one trip per silence of timeout_s
            return True
        return False

    def silent_for(self, now_s: float) -> float:
        return 0.0 if self._changed_at is None else now_s - self._changed_at
