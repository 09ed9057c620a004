"""A BMS that clamps our write to its own limits: told apart from an operator's override
(beyond the paper; docs/integrator.md, "A BMS that clamps our write").

Our write is masked when the actuator's present value is not it.  On the priority array (read
at once on a masked tick that did not read it) that is an override (a slot above ours, or our
slot no longer holding our write: :func:`~edge_agent.bms.reads.clamp_or_override`) or a
clamp: our slot holds our write, nothing above it, and the BMS runs a value of its own range.
A clamp is said once per clamped value; the clamped value becomes our command and the local
loop saturates there, until ``CLAMP_RETEST_S`` later its own limits come back.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

from edge_agent.bms.actuation import LocalLoop
from edge_agent.bms.bacnet_client import BacnetClient
from edge_agent.bms.device_io import DeviceError
from edge_agent.bms.own_writes import OwnWrites
from edge_agent.bms.points import Actuator, to_si
from edge_agent.bms.reads import TickReads, clamp_or_override
from edge_agent.bms.setpoint_base import OffsetSetpoint

CLAMP_RETEST_S = 60.0  # campus seconds a clamp bounds the local loop before it is re-tested


@dataclass(frozen=True)
class Clamped:
    """The BMS runs ``present`` where we wrote more (or less); ``ours``: our slot's value."""

    present: float
    ours: float | None


def overridden(slots: list[float | None], priority: int) -> bool:
    """A non-null slot at a higher priority (a lower number) than ``priority``."""
    return any(v is not None for v in slots[:priority - 1])


async def judge_override(bac: BacnetClient, reads: TickReads, values: dict[tuple[str, str], Any],
                         written: float | None) -> bool | BaseException | Clamped:
    """Whether an operator holds the actuator (True), a read failed (its exception), the BMS
    clamps our write (:class:`Clamped`), or none of these (False), from this tick's
    ``values``: a higher slot in the priority array (if read), or our write masked."""
    actuator = reads.actuator
    slots = reads.slots(values)
    if isinstance(slots, BaseException):
        return slots
    masked = reads.masked(values, written)
    if slots is None and masked:  # one request more, only on a masked tick
        try:
            slots = await bac.read_priority_array(actuator.object)
        except DeviceError as exc:
            return exc
    if slots is None:
        return False
    if overridden(slots, actuator.priority):
        return True
    present = reads.present(values)
    if not masked or present is None or written is None:
        return False
    if clamp_or_override(slots, actuator.priority, written, reads.tolerance()) == "override":
        return True
    return Clamped(present, slots[actuator.priority - 1])


class ClampWatch:
    """The clamp a BMS puts on our actuator, if any: said once, saturating the local loop."""

    def __init__(self, actuator: Actuator, tolerance: float, log: logging.Logger) -> None:
        self.actuator = actuator
        self.tolerance = tolerance
        self.log = log
        self.value: float | None = None  # the value the BMS clamps our write to
        self.seen_at: float | None = None  # campus time it was last seen

    def apply(self, clamp: Clamped, written: float, campus_time_s: float, local: LocalLoop,
              setpoint: OffsetSetpoint | None, own: OwnWrites) -> float:
        """Take the clamped value as our command (returned: what is now "written"): the next
        write is slewed from it, our slot's value is recorded as our own write, and the local
        loop saturates there on the side it was cut."""
        a = self.actuator
        if self.value is None or abs(self.value - clamp.present) > self.tolerance:
            self.log.warning("%s (%s): the BMS holds %g where we wrote %g, with no higher "
                             "priority set: its own limit (a clamp, not an override); %g is "
                             "our command, the local loop saturates there", a.name, a.object,
                             clamp.present, written, clamp.present)
        self.value, self.seen_at = clamp.present, campus_time_s
        if clamp.ours is not None:
            own.record(a.object, clamp.ours)
        output = clamp.present
        if setpoint is not None and setpoint.base_c is not None:
            setpoint.written_c = to_si(clamp.present, a.units)
            output = setpoint.written_c - setpoint.base_c
        local.saturate_at(output, above=written > clamp.present)
        return clamp.present

    def retest(self, campus_time_s: float, local: LocalLoop) -> None:
        """``CLAMP_RETEST_S`` after the clamp was last seen, the loop's own limits again: a
        BMS that still clamps is recognised again at the next read, silently."""
        if local.saturated and self.seen_at is not None and \
                campus_time_s - self.seen_at >= CLAMP_RETEST_S:
            local.unsaturate()

    def reset(self) -> None:
        self.value = self.seen_at = None
