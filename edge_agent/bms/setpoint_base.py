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

from dataclasses import dataclass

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
