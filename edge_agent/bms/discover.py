"""What a BACnet/IP device offers, read without writing anything (``edge-agent points discover``).

Beyond the paper: an integrator's first step (VOLTTRON's ``grab_bacnet_config``).  Who-Is (to
one address, a broadcast, or through a BBMD as a foreign device), then per device its
object-list and per object its name, units, present value, whether it has a priority array
(commandable), status flags and a relinquish default.  Only ReadProperty requests: a device
is never written.  :mod:`edge_agent.bms.draft` turns the inventory into a point-list draft.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from bacpypes3.apdu import ErrorRejectAbortNack
from bacpypes3.app import Application
from bacpypes3.pdu import Address
from bacpypes3.primitivedata import ObjectIdentifier

from edge_agent.bms.bacnet_client import peer_address, priority_slots
from edge_agent.bms.device_io import DeviceError

# the objects a point list can use; others (schedules, trend logs, files...) are listed only
POINT_TYPES = ("analog-input", "analog-output", "analog-value", "binary-input",
               "binary-output", "binary-value", "multi-state-value")
CONCURRENT_READS = 8  # a small controller answers a few requests at a time


@dataclass(frozen=True)
class DeviceFound:
    instance: int
    address: str  # as bacpypes3 prints the I-Am's source, e.g. 127.0.0.1:47813


@dataclass(frozen=True)
class ObjectInfo:
    """One object as the device describes it (None: the device has no such property)."""

    object: str  # "analog-value,1"
    name: str
    units: str | None  # bacpypes3's EngineeringUnits name, e.g. "degrees-celsius"
    present_value: float | None
    slots: list[float | None] | None  # the priority array: None if not commandable
    status_flags: bool
    relinquish_default: float | None

    @property
    def type(self) -> str:
        return self.object.split(",")[0]

    @property
    def commandable(self) -> bool:
        return self.slots is not None


@dataclass(frozen=True)
class DeviceInventory:
    instance: int
    address: str
    name: str
    objects: list[ObjectInfo]


async def _optional(call: Any, timeout_s: float) -> Any:
    """A property's value, or None if the device refuses it or does not answer."""
    try:
        return await asyncio.wait_for(call, timeout_s)
    except (TimeoutError, ErrorRejectAbortNack, OSError, ValueError, TypeError):
        return None


def _number(value: Any) -> float | None:
    if value is None:
        return None
    text = str(value)
    if text in ("active", "inactive"):
        return 1.0 if text == "active" else 0.0
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


async def who_is(app: Application, address: str | None, low: int | None, high: int | None,
                 timeout_s: float) -> list[DeviceFound]:
    """The devices that answer a Who-Is (``address`` None: a global broadcast, through the
    BBMD for a foreign device), sorted by instance."""
    peer = None if address is None else Address(peer_address(address))
    answers = await app.who_is(low, high, peer, timeout=timeout_s)
    found = {int(a.iAmDeviceIdentifier[1]): str(a.pduSource) for a in answers}
    return [DeviceFound(k, found[k]) for k in sorted(found)]


async def object_list(app: Application, peer: Address, instance: int, timeout_s: float
                      ) -> list[str]:
    """The device's object-list, whole or (a device that cannot send it in one APDU) one
    index at a time."""
    device = ObjectIdentifier(f"device,{instance}")
    whole = await _optional(app.read_property(peer, device, "object-list"), timeout_s)
    if whole is not None:
        return [f"{o[0]},{o[1]}" for o in whole]
    count = await _optional(app.read_property(peer, device, "object-list", 0), timeout_s)
    if count is None:
        raise DeviceError("device-error", f"device {instance}: no object-list")
    items = [await _optional(app.read_property(peer, device, "object-list", k), timeout_s)
             for k in range(1, int(count) + 1)]
    return [f"{o[0]},{o[1]}" for o in items if o is not None]


async def describe(app: Application, peer: Address, obj: str, timeout_s: float) -> ObjectInfo:
    oid = ObjectIdentifier(obj)
    props = ("object-name", "units", "present-value", "priority-array", "status-flags",
             "relinquish-default")
    name, units, value, array, flags, default = await asyncio.gather(
        *(_optional(app.read_property(peer, oid, p), timeout_s) for p in props))
    slots = None
    if array is not None:
        try:
            slots = priority_slots(obj, array)
        except DeviceError:
            slots = None
    return ObjectInfo(object=obj, name=str(name) if name is not None else "",
                      units=None if units is None else str(units),
                      present_value=_number(value), slots=slots,
                      status_flags=flags is not None, relinquish_default=_number(default))


async def inventory(app: Application, found: DeviceFound, timeout_s: float,
                    progress: Callable[[str], None] = lambda _: None) -> DeviceInventory:
    peer = Address(found.address)
    names = await object_list(app, peer, found.instance, timeout_s)
    points = [o for o in names if o.split(",")[0] in POINT_TYPES]
    progress(f"device {found.instance} at {found.address}: {len(names)} objects, "
             f"{len(points)} of them points; reading their properties")
    limit = asyncio.Semaphore(CONCURRENT_READS)

    async def one(obj: str) -> ObjectInfo:
        async with limit:
            return await describe(app, peer, obj, timeout_s)
    device_name = await _optional(app.read_property(
        peer, ObjectIdentifier(f"device,{found.instance}"), "object-name"), timeout_s)
    objects = list(await asyncio.gather(*(one(o) for o in points)))
    return DeviceInventory(found.instance, found.address,
                           "" if device_name is None else str(device_name), objects)
