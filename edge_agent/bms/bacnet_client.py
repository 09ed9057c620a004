"""BACnet/IP reads and writes of one device, with bacpypes3 (coroutines on a ``DeviceLoop``).

The agent is a BACnet/IP application of its own, bound to ``local_address`` (its own UDP
port), with no objects but its device object.  It reads ``presentValue``, ``units``,
``priorityArray`` and ``relinquishDefault`` (a tick's reads in one ReadPropertyMultiple where
the device supports it) and writes ``presentValue`` at one priority;
relinquishing is writing Null at that priority (ASHRAE 135 §19.2).  Every request is bounded by
the device's ``timeout``; a timeout, a refused request or a BACnet error becomes a
:class:`~edge_agent.bms.device_io.DeviceError`.
"""

from __future__ import annotations

import asyncio
import math
import socket
from collections.abc import Sequence
from typing import Any

from bacpypes3.apdu import ErrorRejectAbortNack
from bacpypes3.app import Application
from bacpypes3.basetypes import BinaryPV, ErrorType, HostNPort, IPMode, PropertyIdentifier
from bacpypes3.local.device import DeviceObject
from bacpypes3.local.networkport import NetworkPortObject
from bacpypes3.pdu import Address
from bacpypes3.primitivedata import Null, ObjectIdentifier, Real

from edge_agent.bms.device_io import DeviceError
from edge_agent.bms.points import BacnetDevice

PRIORITY_SLOTS = 16
VENDOR_ID = 999  # "unregistered": the agent claims no vendor's identity


def peer_address(text: str) -> str:
    """bacpypes3 wants the peer without the /prefix of a BACnet/IP binding."""
    host, _, rest = text.partition("/")
    port = rest.partition(":")[2]
    return f"{host}:{port}" if port else host


_MISSING = object()
REGISTERED = 0  # BIPForeign.bbmdRegistrationStatus: -2 unregistered, -1 pending, >0 a NAK


def check_bindable(local_address: str) -> None:
    """DeviceError ("unreachable") if the address cannot be bound: bacpypes3 binds in the
    background and retries forever, so a wrong ``local_address`` would only show as silence."""
    try:
        host, port = Address(local_address).addrTuple[:2]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            probe.bind((host, port))
    except (OSError, ValueError, AttributeError) as exc:
        raise DeviceError("unreachable", f"cannot bind {local_address}: {exc}") from None


def local_application(local_address: str, instance: int, bbmd: str | None = None,
                      ttl_s: float = 900.0) -> Application:
    """The agent's own BACnet/IP application (a device object and one network port) bound to
    ``local_address``; with ``bbmd`` a foreign device (ASHRAE 135 Annex J.5) that registers
    with that BBMD and renews its registration every ``ttl_s`` (bacpypes3 does the renewal;
    the BBMD keeps an entry ttl + 30 s), so broadcasts (Who-Is, I-Am) cross IP subnets."""
    check_bindable(local_address)
    device = DeviceObject(objectIdentifier=("device", instance),
                          objectName=f"edge-agent-{instance}", vendorIdentifier=VENDOR_ID)
    port = NetworkPortObject(local_address, objectIdentifier=("network-port", 1),
                             objectName="NetworkPort-1")
    if bbmd is not None:
        port.bacnetIPMode = IPMode.foreign
        port.fdBBMDAddress = HostNPort(bbmd)
        port.fdSubscriptionLifetime = round(ttl_s)
    try:
        return Application.from_object_list([device, port])
    except OSError as exc:
        raise DeviceError("unreachable", f"cannot bind {local_address}: {exc}") from None


async def registered(app: Application, bbmd: str, timeout_s: float) -> None:
    """Wait until the BBMD has accepted our foreign-device registration; DeviceError
    ("unreachable") naming the BBMD if it has not within ``timeout_s`` or refused it."""
    link = next(iter(app.link_layers.values()))
    try:
        await asyncio.wait_for(link._registration_event.wait(), timeout_s)
    except TimeoutError:
        status = getattr(link, "bbmdRegistrationStatus", None)
        why = "no answer" if status in (-2, -1) else f"result code {status}"
        raise DeviceError("unreachable", f"BBMD {bbmd}: foreign-device registration not "
                                         f"accepted within {timeout_s:g} s ({why})") from None


def as_float(obj: str, prop: str, value: Any) -> float:
    """A property's value as a float; a non-number is a bad value (NaN and ±inf are passed
    on: the caller judges)."""
    try:
        return float(value)
    except (TypeError, ValueError):
        raise DeviceError("bad-value", f"{obj} {prop}: {value!r} is not a number") from None


def priority_slots(obj: str, array: Any) -> list[float | None]:
    """A priority-array value → the 16 slots, priority 1 first; None for a Null slot."""
    slots: list[float | None] = []
    for entry in array:
        choice = getattr(entry, "_choice", None)
        if choice is None or choice == "null":
            slots.append(None)
        else:
            value = getattr(entry, choice)
            slots.append(float(value) if isinstance(value, int | float) else math.nan)
    if len(slots) != PRIORITY_SLOTS:
        raise DeviceError("bad-value", f"{obj}: priority array of {len(slots)} slots")
    return slots


class BacnetClient:
    """One remote device; create on the loop it will be used from (``open``)."""

    def __init__(self, device: BacnetDevice, local_instance: int | None = None) -> None:
        self.device = device
        self.peer = Address(peer_address(device.address))
        self.timeout_s = device.timeout
        # the agent's own device instance: unique beside the building's device
        self.local_instance = local_instance if local_instance is not None else \
            (device.device_instance + 1_000_000) % 4_194_303
        self._app: Application | None = None
        # parsed once: bacpypes3 parses strings on every request otherwise
        self._ids: dict[str, ObjectIdentifier] = {}
        self._props: dict[str, PropertyIdentifier] = {}
        self._batches: dict[tuple[tuple[str, str], ...], list[Any]] = {}

    def _id(self, obj: str) -> ObjectIdentifier:
        if obj not in self._ids:
            self._ids[obj] = ObjectIdentifier(obj)
        return self._ids[obj]

    def _prop(self, prop: str) -> PropertyIdentifier:
        if prop not in self._props:
            self._props[prop] = PropertyIdentifier(prop)
        return self._props[prop]

    async def open(self) -> None:
        """Bind the agent's port; with a BBMD, register as a foreign device first (a BBMD
        that does not accept us is the device being unreachable)."""
        app = local_application(self.device.local_address, self.local_instance,
                                self.device.bbmd, self.device.ttl)
        if self.device.bbmd is not None:
            try:
                await registered(app, self.device.bbmd, self.timeout_s)
            except DeviceError:
                app.close()
                raise
        self._app = app

    def close(self) -> None:
        if self._app is not None:
            self._app.close()
            self._app = None

    async def _request(self, what: str, call: Any) -> Any:
        if self._app is None:
            raise DeviceError("unreachable", "BACnet client not open")
        try:
            return await asyncio.wait_for(call, self.timeout_s)
        except TimeoutError:
            raise DeviceError("timeout", f"{what}: no answer within {self.timeout_s:g} s"
                              ) from None
        except ErrorRejectAbortNack as exc:
            raise DeviceError("device-error", f"{what}: {exc}") from None
        except OSError as exc:
            raise DeviceError("unreachable", f"{what}: {exc}") from None

    async def read(self, obj: str, prop: str = "present-value") -> Any:
        app = self._app
        if app is None:
            raise DeviceError("unreachable", "BACnet client not open")
        return await self._request(f"read {obj} {prop}", app.read_property(
            self.peer, self._id(obj), self._prop(prop)))

    async def read_multiple(self, reads: Sequence[tuple[str, str]]) -> list[Any]:
        """(object, property) pairs in one ReadPropertyMultiple; per pair its value, or a
        ``DeviceError`` ("device-error") for a property the device refused.  A failed request
        (timeout, no RPM service) raises."""
        app = self._app
        if app is None:
            raise DeviceError("unreachable", "BACnet client not open")
        key = tuple(reads)
        if key not in self._batches:  # [object, [properties], object, [properties], ...]
            grouped: dict[str, list[PropertyIdentifier]] = {}
            for obj, prop in reads:
                grouped.setdefault(obj, []).append(self._prop(prop))
            self._batches[key] = [x for obj, props in grouped.items()
                                  for x in (self._id(obj), props)]
        answer = await self._request(f"read {len(reads)} properties",
                                     app.read_property_multiple(self.peer,
                                                                list(self._batches[key])))
        if not isinstance(answer, list):
            raise DeviceError("device-error", f"read {len(reads)} properties: {answer!r}")
        found = {(str(o), str(p)): v for o, p, _, v in answer}
        return [self._value_of(found, obj, prop) for obj, prop in reads]

    def _value_of(self, found: dict[tuple[str, str], Any], obj: str, prop: str) -> Any:
        value = found.get((str(self._id(obj)), str(self._prop(prop))), _MISSING)
        if value is _MISSING:
            return DeviceError("device-error", f"read {obj} {prop}: not in the answer")
        if isinstance(value, ErrorType) or value is None:
            return DeviceError("device-error", f"read {obj} {prop}: {value!r}")
        return value

    async def read_float(self, obj: str, prop: str = "present-value") -> float:
        """A real property as a float (NaN and ±inf are passed on: the caller judges)."""
        return as_float(obj, prop, await self.read(obj, prop))

    async def read_units(self, obj: str) -> str:
        """The object's ``units`` as bacpypes3 names it, e.g. ``degrees-celsius``."""
        return str(await self.read(obj, "units"))

    async def read_priority_array(self, obj: str) -> list[float | None]:
        """The 16 slots, priority 1 first; None for a Null (relinquished) slot."""
        return priority_slots(obj, await self.read(obj, "priority-array"))

    async def write(self, obj: str, value: float, priority: int | None) -> None:
        """``value`` as the present value of ``obj`` (a binary object's: active if non-zero),
        at ``priority``; None: an object without a priority array."""
        if not math.isfinite(value):
            raise DeviceError("bad-value", f"refusing to write {value!r} to {obj}")
        app = self._app
        if app is None:
            raise DeviceError("unreachable", "BACnet client not open")
        encoded = BinaryPV("active" if value else "inactive") if obj.startswith("binary-") \
            else Real(value)
        await self._request(f"write {obj}" + ("" if priority is None else f" @{priority}"),
                            app.write_property(self.peer, self._id(obj),
                                               self._prop("present-value"), encoded,
                                               priority=priority))

    async def relinquish(self, obj: str, priority: int) -> None:
        """Write Null at ``priority``: the slot is released, the next one (or the relinquish
        default) takes over."""
        app = self._app
        if app is None:
            raise DeviceError("unreachable", "BACnet client not open")
        await self._request(f"relinquish {obj} @{priority}", app.write_property(
            self.peer, self._id(obj), self._prop("present-value"), Null(()),
            priority=priority))
