"""Plain BACnet/IP and Modbus TCP clients of a virtual BMS, as an operator's workstation or a
test rig would use them: read and write its objects from outside, never through the agent's
own clients (the virtual-BMS tests and ``tests/benchmarks/bench_bms.py``)."""

from __future__ import annotations

import asyncio
import struct
from typing import Any

from bacpypes3.app import Application
from bacpypes3.local.device import DeviceObject
from bacpypes3.local.networkport import NetworkPortObject
from bacpypes3.pdu import Address
from bacpypes3.primitivedata import Null, ObjectIdentifier, Real
from pymodbus.client import AsyncModbusTcpClient


class BacnetClient:
    """A BACnet/IP client on its own loopback UDP port (``async with``)."""

    def __init__(self, local_port: int, device_instance: int = 9999) -> None:
        self.local_port = local_port
        self.device_instance = device_instance
        self.app: Any = None

    async def __aenter__(self) -> BacnetClient:
        device = DeviceObject(objectIdentifier=("device", self.device_instance),
                              objectName="test-client", vendorIdentifier=999)
        port = NetworkPortObject(f"127.0.0.1/32:{self.local_port}",
                                 objectIdentifier=("network-port", 1), objectName="port")
        self.app = Application.from_object_list([device, port])
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.app.close()

    async def read(self, device_port: int, obj: str, prop: str = "present-value") -> Any:
        return await self.app.read_property(Address(f"127.0.0.1:{device_port}"),
                                            ObjectIdentifier(obj), prop)

    async def write(self, device_port: int, obj: str, value: float | None, priority: int
                    ) -> None:
        """``value`` None relinquishes (Null) the slot ``priority``."""
        await self.app.write_property(Address(f"127.0.0.1:{device_port}"), ObjectIdentifier(obj),
                                      "present-value", Null(()) if value is None else Real(value),
                                      priority=priority)

    async def priority_array(self, device_port: int, obj: str = "analog-value,1"
                             ) -> list[float | None]:
        """The 16 slots, None where Null."""
        slots = await self.read(device_port, obj, "priority-array")
        return [None if s.null is not None else float(getattr(s, s._choice)) for s in slots]

    async def beat(self, device_port: int, seconds: float, start: int = 1) -> int:
        """An agent's heartbeat: the counter written at priority 10 every 0.2 s for
        ``seconds`` (wall); returns the next value."""
        n = start
        deadline = asyncio.get_running_loop().time() + seconds
        while asyncio.get_running_loop().time() < deadline:
            await self.write(device_port, "analog-value,2", float(n), 10)
            n += 1
            await asyncio.sleep(0.2)
        return n


async def read_float32(client: AsyncModbusTcpClient, word_order: str = "big") -> float:
    response = await client.read_input_registers(0, count=2, device_id=1)
    if response.isError():
        raise RuntimeError(f"modbus error: {response}")
    words = list(response.registers)
    if word_order == "little":
        words.reverse()
    return float(struct.unpack(">f", struct.pack(">HH", *words))[0])


def run(coroutine: Any) -> Any:
    return asyncio.run(coroutine)
