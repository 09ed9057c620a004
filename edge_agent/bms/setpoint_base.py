"""The base of a setpoint offset: what the BMS would run without our priority (beyond the paper).

A BACnet commandable object's present value is its highest non-null priority slot, else its
relinquish default (ASHRAE 135 §19.2).  Schedules and occupancy programs write at priorities
12–16, below the DR slot (10), and relinquish defaults are often arbitrary (even 0), so the
value "our" offset is relative to is the highest non-null slot *below* ours, else the
relinquish default.  It is re-read on a schedule (a schedule can change under our slot
mid-event), and every value is checked against a plausible range before it is written
(docs/integrator.md, "The base of a setpoint offset").
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

from edge_agent.bms.points import Actuator, from_si, to_si

# the zone setpoints a building runs (°C); a base or a write outside is refused, not written
PLAUSIBLE_SETPOINT_C = (10.0, 35.0)
BASE_REREAD_S = 60.0  # campus seconds between two reads of the base while following


@dataclass(frozen=True)
class SetpointBase:
    """The value in effect without our slot, in the point's units, and where it comes from."""

    value: float
    source: str  # "priority 14" or "relinquish default"


def base_without(slots: list[float | None], priority: int, relinquish_default: float
                 ) -> SetpointBase:
    """The highest non-null slot below ``priority`` (a larger number), else the default."""
    for p in range(priority + 1, 17):
        value = slots[p - 1]
        if value is not None:
            return SetpointBase(float(value), f"priority {p}")
    return SetpointBase(float(relinquish_default), "relinquish default")


def implausible_setpoint(value_c: float) -> str | None:
    """Why ``value_c`` (°C) is no setpoint to write, or None."""
    low, high = PLAUSIBLE_SETPOINT_C
    if not low <= value_c <= high:
        return f"{value_c:.1f} °C is outside {low:g}–{high:g} °C"
    return None


def slew(target: float, previous: float, max_step: float) -> float:
    """``target``, at most ``max_step`` from ``previous``: no write moves faster than the
    actuator's ``max_rate``, a change of the base included."""
    return min(max(target, previous - max_step), previous + max_step)


class OffsetSetpoint:
    """What a setpoint-offset actuator writes: base + offset, slewed from the last write and
    checked; the base as last read.  The plant does the reads and the writes."""

    def __init__(self, actuator: Actuator, log: logging.Logger) -> None:
        self.actuator = actuator
        self.log = log
        self.base: SetpointBase | None = None
        self.base_c: float | None = None
        self.written_c: float | None = None  # °C of the last write: the slew starts from it
        self.read_at: float | None = None  # campus time of the last read of the base
        self.refused: str | None = None  # the last refusal, logged once

    def refuse(self, why: str) -> None:
        if why != self.refused:
            self.log.error("%s (%s): %s", self.actuator.name, self.actuator.object, why)
        self.refused = why

    def engage(self, base: SetpointBase, campus_time_s: float) -> bool:
        """Offsets from ``base``, the first write at it; False (refused) if it is no
        setpoint (a relinquish default of 0 °C)."""
        self.read_at = campus_time_s
        base_c = to_si(base.value, self.actuator.units)
        problem = implausible_setpoint(base_c)
        if problem is not None:
            self.refuse(f"the setpoint in effect without our priority ({base.source}) is "
                        f"{base.value:g} {self.actuator.units}: {problem}; nothing written")
            return False
        self.base, self.base_c, self.written_c, self.refused = base, base_c, base_c, None
        return True

    def due(self, campus_time_s: float) -> bool:
        """Time to read the base again (every ``BASE_REREAD_S`` while following)."""
        return self.read_at is not None and campus_time_s - self.read_at >= BASE_REREAD_S

    def rebase(self, base: SetpointBase, campus_time_s: float) -> None:
        """A schedule that changed under our slot moves the base (a bad one is ignored)."""
        self.read_at = campus_time_s
        base_c = to_si(base.value, self.actuator.units)
        if base != self.base and implausible_setpoint(base_c) is None:
            self.log.warning("%s: the setpoint under our priority is now %g (%s), was %s: "
                             "offsets from it", self.actuator.name, base.value, base.source,
                             "?" if self.base is None else
                             f"{self.base.value:g} ({self.base.source})")
            self.base, self.base_c = base, base_c

    def value(self, offset_c: float, step_s: float) -> float | None:
        """Base + offset, at most ``max_rate``·step from the last write, in the point's
        units; None (refused, logged once) if it is no setpoint to write."""
        assert self.base_c is not None and self.written_c is not None
        assert self.actuator.max_rate is not None
        value_c = slew(self.base_c + offset_c, self.written_c, self.actuator.max_rate * step_s)
        problem = implausible_setpoint(value_c)
        if problem is not None:
            self.refuse(f"the setpoint {problem}: not written")
            return None
        self.written_c = value_c
        return from_si(value_c, self.actuator.units)

    def release(self) -> None:
        self.written_c = self.read_at = None
