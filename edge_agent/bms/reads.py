"""What a BMS plant reads over BACnet every tick, in as few requests as the device allows.

Per tick: each BACnet input's present value (zone temperatures, a BACnet meter), the status
flags of those that have them, and the actuator's present value; its priority array (16
choices: the costliest property to encode and decode, for the agent and the BMS alike) only
every ``PRIORITY_ARRAY_EVERY`` ticks while the agent follows, and every tick while it does not
(to see an override released).  An operator's override is still seen the tick after it
matters: the effective value (present value) is the highest non-null slot, so while ours is
the highest it equals what we wrote, and an override that moves the actuator shows at the next
read as present value ≠ ours.  One that holds the actuator where we had it changes nothing and
is seen in the priority array within ``PRIORITY_ARRAY_EVERY`` ticks, or as soon as our next
different write is masked.  All of it goes in one ReadPropertyMultiple where the device
supports it (probed at start), else one ReadProperty each, concurrently.
"""

from __future__ import annotations

import asyncio
import struct
from typing import Any

from edge_agent.bms.bacnet_client import BacnetClient, as_float, priority_slots
from edge_agent.bms.device_io import DeviceError
from edge_agent.bms.points import Point, PointList

PRIORITY_ARRAY_EVERY = 4  # ticks (20 s at the campus file's 5 s period)
Pair = tuple[str, str]  # (object, property)


def float32(value: float) -> float:
    """``value`` as a BACnet Real carries it."""
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


def point_value(value: Any, point: Point) -> Any:
    """A BACnet present value → the point's value in its units, or the exception (a
    non-number is a bad value, as ``BacnetClient.read_float`` says)."""
    if isinstance(value, BaseException):
        return value
    try:
        return as_float(point.object or "", "present-value", value) * point.scale
    except DeviceError as exc:
        return exc


class TickReads:
    """The tick's BACnet reads of one building, and what they say about an override."""

    def __init__(self, points: PointList, inputs: list[str], flagged: list[str]) -> None:
        """``inputs``: the BACnet objects of zones and meter; ``flagged``: those with status
        flags."""
        self.actuator = points.actuator
        obj = self.actuator.object
        self.fast: list[Pair] = [*((o, "present-value") for o in inputs),
                                 *((o, "status-flags") for o in flagged), (obj, "present-value")]
        self.full: list[Pair] = [*self.fast, (obj, "priority-array")]
        self.multiple = False  # in one ReadPropertyMultiple
        self.count = 0

    def probe(self, bac: BacnetClient, call: Any) -> str | None:
        """Try one ReadPropertyMultiple (``call`` runs a coroutine); None if it works, else why
        not."""
        try:
            call(bac.read_multiple(self.full))
        except DeviceError as exc:
            return str(exc)
        self.multiple = True
        return None

    async def run(self, bac: BacnetClient, following: bool) -> dict[Pair, Any]:
        """This tick's reads, each a value or its exception."""
        self.count += 1
        pairs = self.full if not following or self.count % PRIORITY_ARRAY_EVERY == 0 \
            else self.fast
        if self.multiple:
            try:
                values = await bac.read_multiple(pairs)
            except DeviceError as exc:
                values = [exc] * len(pairs)
        else:
            values = list(await asyncio.gather(*(bac.read(o, p) for o, p in pairs),
                                               return_exceptions=True))
        return dict(zip(pairs, values, strict=True))

    def slots(self, values: dict[Pair, Any]) -> Any:
        """The priority array if read this tick (None if not), or its exception."""
        array = values.get((self.actuator.object, "priority-array"))
        if array is None or isinstance(array, BaseException):
            return array
        try:
            return priority_slots(self.actuator.object, array)
        except DeviceError as exc:
            return exc

    def present(self, values: dict[Pair, Any]) -> float | None:
        """The actuator's present value as read this tick (None: not a number)."""
        value = values.get((self.actuator.object, "present-value"))
        try:
            return None if value is None or isinstance(value, BaseException) else float(value)
        except (TypeError, ValueError):
            return None

    def tolerance(self) -> float:
        """How far a stored value may be from our write and still be it (the resolution)."""
        resolution = self.actuator.resolution_in_units()
        return (0.0 if resolution is None else resolution) + 1e-6

    def masked(self, values: dict[Pair, Any], written: float | None) -> bool:
        """Our last write is not what the actuator does: a higher priority holds it.  A BMS
        that stores values in steps (the actuator's ``resolution``) rounds our write: within
        the resolution it is still ours."""
        present = values.get((self.actuator.object, "present-value"))
        if written is None or present is None or isinstance(present, BaseException):
            return False
        try:
            difference = abs(float(present) - float32(written))
        except (TypeError, ValueError):
            return False
        resolution = self.actuator.resolution_in_units()
        return difference > (0.0 if resolution is None else resolution + 1e-6)


def clamp_or_override(slots: list[float | None], priority: int, written: float,
                      tolerance: float) -> str:
    """Our write is masked (the present value is not it): why.  ``clamp``: our slot holds our
    write and nothing above it is set, so the BMS accepted our command and runs it limited to
    its own range.  ``override``: a higher priority holds the actuator, or our slot no longer
    holds our write (released by the BMS's watchdog, or written by another: a BMS that stores
    a value of its own in our slot cannot be told from another writer, so it is an override,
    and one that rounds what it stores needs the actuator's ``resolution``)."""
    if any(v is not None for v in slots[:priority - 1]):
        return "override"
    ours = slots[priority - 1]
    if ours is None or abs(ours - float32(written)) > tolerance:
        return "override"
    return "clamp"
