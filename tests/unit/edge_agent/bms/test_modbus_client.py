"""Modbus register decoding: data types, word and byte orders, against known register images."""

from __future__ import annotations

import struct

import pytest

from edge_agent.bms.device_io import DeviceError
from edge_agent.bms.modbus_client import decode_registers, encode_value, swap_bytes


def words(data: bytes) -> list[int]:
    return [int.from_bytes(data[i:i + 2], "big") for i in range(0, len(data), 2)]


@pytest.mark.parametrize(("data_type", "value", "image"), [
    ("float32", 187.25, struct.pack(">f", 187.25)),  # 0x433B 0x4000
    ("float32", -0.5, struct.pack(">f", -0.5)),
    ("int16", -1, b"\xff\xff"), ("int16", -12345, struct.pack(">h", -12345)),
    ("uint16", 65535, b"\xff\xff"), ("int32", -2, b"\xff\xff\xff\xfe"),
    ("int32", 150_000, struct.pack(">i", 150_000)),
    ("uint32", 4_000_000_000, struct.pack(">I", 4_000_000_000)),
    ("int64", -140_000_123, struct.pack(">q", -140_000_123)),
    ("uint64", 2**53 + 2, struct.pack(">Q", 2**53 + 2)),
    ("float64", 140.123456789, struct.pack(">d", 140.123456789)),
])
def test_known_register_images(data_type: str, value: float, image: bytes) -> None:
    big = words(image)  # Modbus order: high word first, high byte first ("ABCD")
    assert decode_registers(big, data_type) == value
    swapped = [swap_bytes(w) for w in big]  # "BADC" (or "BA" for one register)
    assert decode_registers(swapped, data_type, byte_order="little") == value
    if len(big) == 2:
        # "CDAB": the low word first; read as big it is another number
        assert decode_registers(big[::-1], data_type, word_order="little") == value
        assert decode_registers(big[::-1], data_type) != value or big[0] == big[1]
        # "DCBA": both
        assert decode_registers(swapped[::-1], data_type, "little", "little") == value


@pytest.mark.parametrize("data_type", ["int16", "uint16", "int32", "uint32", "float32",
                                       "int64", "uint64", "float64"])
@pytest.mark.parametrize("word_order", ["big", "little"])
@pytest.mark.parametrize("byte_order", ["big", "little"])
def test_encode_decode_round_trip(data_type: str, word_order: str, byte_order: str) -> None:
    value = 1234.5 if data_type.startswith("float") else 1234
    registers = encode_value(value, data_type, word_order, byte_order)  # type: ignore[arg-type]
    assert decode_registers(registers, data_type, word_order,  # type: ignore[arg-type]
                            byte_order) == value  # type: ignore[arg-type]


def test_wrong_register_count_is_a_bad_value() -> None:
    with pytest.raises(DeviceError, match="float32 needs 2 registers, got 1") as raised:
        decode_registers([0x4348], "float32")
    assert raised.value.reason == "bad-value"
