"""A BMS plant's devices: one event loop thread, its BACnet/IP and Modbus TCP clients, and
calls from the control loop bounded by the devices' timeouts (plus a small safety margin)."""

from __future__ import annotations

import asyncio
from collections.abc import Coroutine
from typing import Any

from edge_agent.bms.bacnet_client import BacnetClient
from edge_agent.bms.device_io import DeviceError, DeviceLoop
from edge_agent.bms.modbus_client import ModbusClient
from edge_agent.bms.points import Point, PointList

SAFETY_MARGIN_S = 0.25  # over the requests' own timeouts: the loop thread's scheduling


class BmsConnection:
    """``call`` runs a coroutine on the loop and waits at most ``bound_s``."""

    def __init__(self, points: PointList) -> None:
        self.points = points
        self.timeout_s = max(d.timeout for d in (points.bacnet, points.modbus) if d is not None)
        self.bound_s = self.timeout_s + SAFETY_MARGIN_S
        self.loop = DeviceLoop(f"bms-{points.building}")
        self.bacnet: BacnetClient | None = None
        self.modbus: ModbusClient | None = None

    def call(self, coroutine: Coroutine[Any, Any, Any]) -> Any:
        return self.loop.run(coroutine, self.bound_s)

    async def open(self) -> None:
        """Bind the agent's BACnet port and connect to the meter (a client is kept only once
        it is open; a failed attempt is retried by the next call)."""
        if self.points.bacnet is not None and self.bacnet is None:
            bacnet = BacnetClient(self.points.bacnet)
            await bacnet.open()
            self.bacnet = bacnet
        if self.points.modbus is not None and self.modbus is None:
            self.modbus = ModbusClient(self.points.modbus)
            await self.modbus.open()

    @property
    def bac(self) -> BacnetClient:
        if self.bacnet is None:
            raise DeviceError("unreachable", "BACnet client not open")
        return self.bacnet

    async def read_point(self, point: Point) -> float:
        """A point's value in its units (``raw * scale``)."""
        if point.protocol == "modbus":
            assert self.modbus is not None
            return await self.modbus.read_point(point)
        assert point.object is not None
        return await self.bac.read_float(point.object) * point.scale

    async def relinquish_all(self, objects: tuple[str, ...], priority: int) -> list[Any]:
        """Null at ``priority`` on each object, concurrently (a dead device costs one
        timeout); per object None or the exception."""
        return list(await asyncio.gather(*(self.bac.relinquish(o, priority) for o in objects),
                                         return_exceptions=True))

    async def _close_clients(self) -> None:
        for client in (self.bacnet, self.modbus):
            if client is not None:
                client.close()

    def close(self) -> None:
        try:
            self.call(self._close_clients())
        finally:
            self.loop.close()
