"""Real protocol servers for the BMS tests: a bacpypes3 BACnet/IP device with the objects of the
point list contract, and a pymodbus Modbus TCP meter, each on its own loopback port and its own
event loop thread.  No physics: a test sets the values it wants the agent to read.

    with bms_devices(tmp_path) as devices:
        devices.bacnet.set("analog-input,1", 24.5)
        devices.meter.set_value(0, 210.0)
        plant = BmsPlant(load_points(devices.points_file), ...)
"""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from bacpypes3.app import Application
from bacpypes3.basetypes import EngineeringUnits
from bacpypes3.local.analog import AnalogInputObject, AnalogValueObject
from bacpypes3.local.binary import BinaryValueObjectCmd
from bacpypes3.local.device import DeviceObject
from bacpypes3.local.networkport import NetworkPortObject
from bacpypes3.primitivedata import Null, Real
from pymodbus.server import ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from deploy.virtual_bms.device import limited_setpoint
from edge_agent.bms.device_io import DeviceLoop
from edge_agent.bms.modbus_client import encode_value
from edge_agent.net.session import free_port

UNITS = {"degC": EngineeringUnits.degreesCelsius, "degF": EngineeringUnits.degreesFahrenheit,
         "kW": EngineeringUnits.kilowatts, "W": EngineeringUnits.watts,
         "percent": EngineeringUnits.percent, "none": EngineeringUnits.noUnits}


def free_udp_port(host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class BacnetObjects:
    """The device's objects: zone temperatures, setpoint, heartbeat, meter, demand limit."""

    zone_units: str = "degC"
    zone_values: tuple[float, ...] = (24.0, 26.0)
    setpoint_units: str = "degC"
    setpoint_default: float = 25.0
    meter_units: str = "kW"
    meter_value: float = 200.0
    limit_default: float = 100.0
    # the DR heartbeat: a commandable analog value, a plain one (no priority array), or a
    # commandable binary value
    heartbeat: Literal["commandable", "plain", "binary"] = "commandable"
    outdoor_air: float | None = None  # an outdoor-air AI 20 (in zone_units), if given
    # the setpoint's own limits: the BMS clamps every write to them (in setpoint_units)
    setpoint_limits: tuple[float, float] | None = None


class BacnetDevice:
    """A bacpypes3 device on 127.0.0.1/32:<port>, run on its own loop thread."""

    def __init__(self, instance: int, objects: BacnetObjects, port: int | None = None) -> None:
        self.instance = instance
        self.port = port or free_udp_port()
        self.address = f"127.0.0.1/32:{self.port}"
        self.io = DeviceLoop(f"bacnet-device-{instance}")
        self.objects: dict[str, Any] = {}
        self.io.run(self._start(objects), 5.0)

    async def _start(self, spec: BacnetObjects) -> None:
        objs: list[Any] = []
        for k, value in enumerate(spec.zone_values, start=1):
            objs.append(AnalogInputObject(objectIdentifier=("analog-input", k),
                                          objectName=f"zone-{k}", presentValue=value,
                                          units=UNITS[spec.zone_units]))
        if spec.outdoor_air is not None:
            objs.append(AnalogInputObject(objectIdentifier=("analog-input", 20),
                                          objectName="outdoor-air", presentValue=spec.outdoor_air,
                                          units=UNITS[spec.zone_units]))
        objs.append(AnalogInputObject(objectIdentifier=("analog-input", 10), objectName="meter",
                                      presentValue=spec.meter_value,
                                      units=UNITS[spec.meter_units]))
        for k, name, default, units in (
                (1, "zone-setpoint", spec.setpoint_default, spec.setpoint_units),
                (2, "dr-heartbeat", 0.0, "none"),
                (3, "demand-limit", spec.limit_default, "percent")):
            if k == 2 and spec.heartbeat == "plain":
                objs.append(AnalogValueObject(objectIdentifier=("analog-value", 2),
                                              objectName=name, presentValue=0.0,
                                              units=UNITS[units]))
                continue
            if k == 2 and spec.heartbeat == "binary":
                objs.append(BinaryValueObjectCmd(objectIdentifier=("binary-value", 2),
                                                 objectName=name, presentValue="inactive",
                                                 relinquishDefault="inactive"))
                continue
            objs.append(limited_setpoint(spec.setpoint_limits if k == 1 else None,
                                         objectIdentifier=("analog-value", k),
                                         objectName=name, presentValue=default,
                                         relinquishDefault=default, units=UNITS[units]))
        for obj in objs:
            self.objects[f"{obj.objectIdentifier[0]},{obj.objectIdentifier[1]}"] = obj
        device = DeviceObject(objectIdentifier=("device", self.instance),
                              objectName=f"bms-{self.instance}", vendorIdentifier=999)
        port = NetworkPortObject(self.address, objectIdentifier=("network-port", 1),
                                 objectName="NetworkPort-1")
        self.app = Application.from_object_list([device, port, *objs])

    def _on_loop(self, function: Any) -> Any:
        async def call() -> Any:
            return function()
        return self.io.run(call(), 5.0)

    def set(self, obj: str, value: float) -> None:
        """An input's present value (what the sensor reads)."""
        self._on_loop(lambda: setattr(self.objects[obj], "presentValue", value))

    def set_property(self, obj: str, name: str, value: Any) -> None:
        """Any other property (``outOfService``, ``reliability``...), as the BMS sets it."""
        self._on_loop(lambda: setattr(self.objects[obj], name, value))

    def present_value(self, obj: str) -> float:
        """The present value (a binary object's: 1.0 active, 0.0 inactive)."""
        return float(self._on_loop(lambda: self.objects[obj].presentValue))

    def priority_array(self, obj: str) -> list[float | None]:
        def slots() -> list[float | None]:
            out: list[float | None] = []
            for entry in self.objects[obj].priorityArray:
                choice = entry._choice
                out.append(None if choice in (None, "null") else float(getattr(entry, choice)))
            return out
        return list(self._on_loop(slots))

    def command(self, obj: str, value: float | None, priority: int) -> None:
        """A write at ``priority`` (None: relinquish), as an operator's workstation does."""
        async def write() -> None:
            await self.objects[obj].write_property("presentValue",
                                                   Null(()) if value is None else Real(value),
                                                   priority=priority)
        self.io.run(write(), 5.0)

    def close(self) -> None:
        if self.io.loop.is_closed():
            return
        self._on_loop(self.app.close)
        self.io.close()


class ModbusMeter:
    """A pymodbus Modbus TCP server, unit id 1; registers served from ``registers``."""

    def __init__(self, port: int | None = None, unit_id: int = 1) -> None:
        self.port = port or free_port()
        self.unit_id = unit_id
        self.registers: dict[int, int] = {}
        self.io = DeviceLoop("modbus-meter")
        self.io.run(self._start(), 5.0)

    async def _action(self, _function_code: int, start_address: int, _address: int,
                      _count: int, current: list[int], _set_values: Any) -> None:
        for k in range(len(current)):
            if start_address + k in self.registers:
                current[k] = self.registers[start_address + k]

    async def _start(self) -> None:
        device = SimDevice(id=self.unit_id, simdata=[SimData(
            address=0, count=64, values=0, datatype=DataType.REGISTERS)], action=self._action)
        self.server = ModbusTcpServer(device, address=("127.0.0.1", self.port))
        self.task = asyncio.get_running_loop().create_task(self.server.serve_forever())
        await asyncio.sleep(0.05)

    def set_value(self, address: int, value: float, data_type: str = "float32",
                  word_order: Literal["big", "little"] = "big",
                  byte_order: Literal["big", "little"] = "big") -> None:
        words = encode_value(value, data_type, word_order, byte_order)
        for k, word in enumerate(words):
            self.registers[address + k] = word

    def close(self) -> None:
        if self.io.loop.is_closed():
            return

        async def stop() -> None:
            await self.server.shutdown()
        self.io.run(stop(), 5.0)
        self.io.close()


@dataclass
class Devices:
    bacnet: BacnetDevice
    meter: ModbusMeter
    points_file: Path
    local_port: int

    def write_points(self, **sections: dict[str, Any]) -> Path:
        """Rewrite the point list with some sections replaced (``power_meter={...}``)."""
        self.points_file.write_text(points_toml(self.bacnet, self.meter, self.local_port,
                                                **sections))
        return self.points_file


def _toml_value(value: Any) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


def _table(name: str, values: dict[str, Any], array: bool = False) -> str:
    head = f"[[{name}]]" if array else f"[{name}]"
    return "\n".join([head, *(f"{k} = {_toml_value(v)}" for k, v in values.items())]) + "\n"


def default_sections(bacnet: BacnetDevice, meter: ModbusMeter, local_port: int,
                     timeout: str = "0.5 s") -> dict[str, Any]:
    return {
        "bacnet": {"address": bacnet.address, "device_instance": bacnet.instance,
                   "local_address": f"127.0.0.1/32:{local_port}", "timeout": timeout},
        "modbus": {"host": "127.0.0.1", "port": meter.port, "unit_id": meter.unit_id,
                   "timeout": timeout},
        "zone_temperatures": [
            {"name": "zone-1", "protocol": "bacnet", "object": "analog-input,1",
             "units": "degC", "weight": 3.0},
            {"name": "zone-2", "protocol": "bacnet", "object": "analog-input,2",
             "units": "degC", "weight": 1.0}],
        "power_meter": {"name": "main-meter", "protocol": "modbus", "register": 0,
                        "register_kind": "input", "data_type": "float32", "word_order": "big",
                        "byte_order": "big", "scale": 1.0, "units": "kW"},
        "actuator": {"name": "zone-setpoint", "kind": "setpoint-offset", "protocol": "bacnet",
                     "object": "analog-value,1", "priority": 10, "units": "degC",
                     "max_offset": "2 degC", "max_rate": "0.5 degC/min"},
        "heartbeat": {"name": "dr-heartbeat", "protocol": "bacnet",
                      "object": "analog-value,2", "timeout": "30 s"},
    }


def points_toml(bacnet: BacnetDevice, meter: ModbusMeter, local_port: int,
                building: str = "B3", **sections: Any) -> str:
    merged = {**default_sections(bacnet, meter, local_port), **sections}
    text = f'schema_version = 1\nbuilding = "{building}"\n'
    for name, values in merged.items():
        if values is None:
            continue
        if isinstance(values, list):
            text += "".join(_table(name, v, array=True) for v in values)
        else:
            text += _table(name, values)
    return text


@contextmanager
def bms_devices(directory: Path, objects: BacnetObjects | None = None,
                instance: int = 3003) -> Iterator[Devices]:
    bacnet = BacnetDevice(instance, objects or BacnetObjects())
    meter = ModbusMeter()
    try:
        meter.set_value(0, (objects or BacnetObjects()).meter_value)
        local_port = free_udp_port()
        path = directory / "points.toml"
        path.write_text(points_toml(bacnet, meter, local_port))
        yield Devices(bacnet=bacnet, meter=meter, points_file=path, local_port=local_port)
    finally:
        meter.close()
        bacnet.close()
