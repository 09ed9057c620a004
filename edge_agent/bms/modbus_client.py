"""Modbus TCP reads of one device with pymodbus (its async client, on a ``DeviceLoop``).

A point is one register (int16, uint16), two (int32, uint32, float32) or four (int64, uint64,
float64), and optionally a scale-factor register (int16 exponent: SunSpec's ``_SF``).
``word_order`` says which 16-bit register comes first (big: the high word, as Modbus itself
is big-endian), ``byte_order`` the byte order inside each register (little: byte-swapped
devices).  The value is ``raw * scale`` in the point's units;
:func:`edge_agent.bms.points.to_si` converts it.  A lost connection is re-opened on the next
read, within the same bounded time.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Literal

from pymodbus.client import AsyncModbusTcpClient
from pymodbus.exceptions import ModbusException

from edge_agent.bms.device_io import DeviceError
from edge_agent.bms.points import ModbusDevice, Point

DataType = AsyncModbusTcpClient.DATATYPE
DATA_TYPES: dict[str, AsyncModbusTcpClient.DATATYPE] = {
    "int16": DataType.INT16, "uint16": DataType.UINT16, "int32": DataType.INT32,
    "uint32": DataType.UINT32, "float32": DataType.FLOAT32, "int64": DataType.INT64,
    "uint64": DataType.UINT64, "float64": DataType.FLOAT64}
REGISTER_COUNT = {"int16": 1, "uint16": 1, "int32": 2, "uint32": 2, "float32": 2, "int64": 4,
                  "uint64": 4, "float64": 4}
SCALE_FACTOR_RANGE = range(-10, 11)  # SunSpec's sunssf: a power of ten, -10 … 10

logging.getLogger("pymodbus").setLevel(logging.WARNING)  # its debug log traces every frame


def swap_bytes(register: int) -> int:
    return ((register & 0xFF) << 8) | (register >> 8)


def decode_registers(registers: list[int], data_type: str,
                     word_order: Literal["big", "little"] = "big",
                     byte_order: Literal["big", "little"] = "big") -> float:
    """Registers as read → the number they encode (before ``scale``)."""
    if len(registers) != REGISTER_COUNT[data_type]:
        raise DeviceError("bad-value", f"{data_type} needs {REGISTER_COUNT[data_type]} "
                                       f"registers, got {len(registers)}")
    words = [swap_bytes(r) for r in registers] if byte_order == "little" else list(registers)
    value = AsyncModbusTcpClient.convert_from_registers(words, DATA_TYPES[data_type],
                                                        word_order=word_order)
    assert isinstance(value, int | float)
    return float(value)


def encode_value(value: float, data_type: str, word_order: Literal["big", "little"] = "big",
                 byte_order: Literal["big", "little"] = "big") -> list[int]:
    """Inverse of :func:`decode_registers` (for devices and tests)."""
    number: int | float = value if data_type.startswith("float") else round(value)
    words = AsyncModbusTcpClient.convert_to_registers(number, DATA_TYPES[data_type],
                                                      word_order=word_order)
    return [swap_bytes(w) for w in words] if byte_order == "little" else words


class ModbusClient:
    """One Modbus TCP device; create and use on the same event loop."""

    def __init__(self, device: ModbusDevice) -> None:
        self.device = device
        self.timeout_s = device.timeout
        # no automatic reconnection in the background: each read reconnects, bounded
        self._client = AsyncModbusTcpClient(device.host, port=device.port,
                                            timeout=device.timeout, retries=0,
                                            reconnect_delay=0)

    async def open(self) -> None:
        await self._connect()

    async def _connect(self) -> None:
        if self._client.connected:
            return
        try:
            connected = await asyncio.wait_for(self._client.connect(), self.timeout_s)
        except TimeoutError:
            connected = False
        if not connected:
            raise DeviceError("unreachable", f"no Modbus TCP connection to "
                                             f"{self.device.host}:{self.device.port}")

    def close(self) -> None:
        self._client.close()

    async def read_point(self, point: Point) -> float:
        """``raw * scale`` (``· 10^sf`` with a scale-factor register) of the point, in its
        units."""
        assert point.first_register is not None
        await self._connect()
        raw = decode_registers(await self._registers(point, point.first_register,
                                                     REGISTER_COUNT[point.data_type]),
                               point.data_type, point.word_order, point.byte_order)
        if point.scale_factor_register is None:
            return raw * point.scale
        exponent = decode_registers(await self._registers(point, point.scale_factor_register,
                                                          1), "int16", "big",
                                    point.byte_order)
        if int(exponent) not in SCALE_FACTOR_RANGE:
            raise DeviceError("bad-value", f"{point.name}: scale factor {exponent:g} is not "
                                           "a power of ten in -10…10")
        return float(raw * point.scale * 10.0 ** exponent)

    async def _registers(self, point: Point, address: int, count: int) -> list[int]:
        read = self._client.read_input_registers if point.register_kind == "input" \
            else self._client.read_holding_registers
        try:
            response = await asyncio.wait_for(read(address, count=count,
                                                   device_id=self.device.unit_id),
                                              self.timeout_s)
        except TimeoutError:
            raise DeviceError("timeout", f"{point.name}: no answer within "
                                         f"{self.timeout_s:g} s") from None
        except ModbusException as exc:
            reason = "timeout" if "No response" in str(exc) else "unreachable"
            raise DeviceError(reason, f"{point.name}: {exc}") from None
        if response.isError():
            raise DeviceError("device-error", f"{point.name}: Modbus exception {response}")
        return list(response.registers)
