"""Which BACnet properties a tick reads (edge_agent/bms/reads.py): the priority array every 4th
tick while following and every tick while not, and an override seen between two of its reads
as the actuator's present value differing from our write."""

from __future__ import annotations

import asyncio
from typing import Any

from test_points import VALID

from edge_agent.bms.device_io import DeviceError
from edge_agent.bms.points import parse_points
from edge_agent.bms.reads import PRIORITY_ARRAY_EVERY, TickReads, float32

SETPOINT = "analog-value,1"


class Recorder:
    """Stands in for the BACnet client's two read calls; records what was asked."""

    def __init__(self) -> None:
        self.asked: list[list[tuple[str, str]]] = []

    async def read_multiple(self, pairs: list[tuple[str, str]]) -> list[Any]:
        self.asked.append(list(pairs))
        return [25.0] * len(pairs)


def reads(**actuator: Any) -> TickReads:
    points = parse_points({**VALID, "actuator": {**VALID["actuator"], **actuator}})
    return TickReads(points, ["analog-input,1"], ["analog-input,1"])


def test_priority_array_every_fourth_tick_while_following_every_tick_while_not() -> None:
    tick = reads()
    tick.multiple = True
    client = Recorder()
    for following in [True] * (2 * PRIORITY_ARRAY_EVERY) + [False] * 3:
        asyncio.run(tick.run(client, following))  # type: ignore[arg-type]
    with_array = [(SETPOINT, "priority-array") in pairs for pairs in client.asked]
    assert with_array == [False, False, False, True] * 2 + [True] * 3
    assert all((SETPOINT, "present-value") in pairs for pairs in client.asked)
    assert client.asked[0][:2] == [("analog-input,1", "present-value"),
                                   ("analog-input,1", "status-flags")]


def test_our_write_masked_is_an_override() -> None:
    tick = reads()
    ours = 25.1  # not exact in float32: the device answers the Real it stored
    assert not tick.masked({(SETPOINT, "present-value"): float32(ours)}, ours)
    assert tick.masked({(SETPOINT, "present-value"): 26.0}, ours)  # an operator's value
    assert not tick.masked({(SETPOINT, "present-value"): 26.0}, None)  # we do not write
    assert not tick.masked({(SETPOINT, "present-value"): DeviceError("timeout", "x")}, ours)
    assert not tick.masked({}, ours)


def test_priority_array_slots_or_its_error() -> None:
    tick = reads()
    assert tick.slots({}) is None  # not read this tick
    error = tick.slots({(SETPOINT, "priority-array"): [object()] * 3})
    assert isinstance(error, DeviceError) and error.reason == "bad-value"  # 3 slots, not 16


def test_a_write_rounded_within_the_resolution_is_ours() -> None:
    ours = 24.3  # °C; the BMS stores 0.5 °F steps: 75.74 °F → 75.5 °F = 24.1667 °C
    stored = (round((ours * 9 / 5 + 32) * 2) / 2 - 32) * 5 / 9
    assert reads().masked({(SETPOINT, "present-value"): stored}, ours)  # exact: "override"
    tick = reads(resolution="0.5 degF")
    assert not tick.masked({(SETPOINT, "present-value"): stored}, ours)
    assert tick.masked({(SETPOINT, "present-value"): ours + 0.3}, ours)  # more than 0.28 °C
    in_fahrenheit = reads(units="degF", resolution="0.5 degF", max_offset="3 degF",
                          max_rate="1 degF/min")
    assert in_fahrenheit.actuator.resolution_in_units() == 0.5
    assert not in_fahrenheit.masked({(SETPOINT, "present-value"): 75.5}, 75.74)
    assert in_fahrenheit.masked({(SETPOINT, "present-value"): 75.0}, 75.74)


def test_a_masked_write_is_a_clamp_only_while_our_slot_holds_it_and_nothing_is_above() -> None:
    from edge_agent.bms.reads import clamp_or_override
    empty: list[float | None] = [None] * 16

    def at(**values: float) -> list[float | None]:
        slots = list(empty)
        for key, value in values.items():
            slots[int(key[1:]) - 1] = value
        return slots
    # the BMS keeps our 26.0 in our slot and runs 25.5: a clamp (below ours: no matter)
    assert clamp_or_override(at(p10=26.0), 10, 26.0, 1e-6) == "clamp"
    assert clamp_or_override(at(p10=26.0, p14=23.0), 10, 26.0, 1e-6) == "clamp"
    assert clamp_or_override(at(p10=25.9), 10, 26.0, 0.2) == "clamp"  # within the resolution
    # an operator above us, our slot emptied (a watchdog), another value in our slot (a
    # writer, or a BMS that stores its own: the same to us)
    assert clamp_or_override(at(p8=21.0, p10=26.0), 10, 26.0, 1e-6) == "override"
    assert clamp_or_override(at(p14=23.0), 10, 26.0, 1e-6) == "override"
    assert clamp_or_override(at(p10=25.5), 10, 26.0, 1e-6) == "override"
