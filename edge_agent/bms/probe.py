"""A pre-flight check of a point list (``edge-agent points probe``): every point read once,
nothing written (beyond the paper).

Per point: its value in the device's units and inside (°C, kW), and for what the agent writes
(the actuator, the heartbeat) whether it is commandable, the state of the agent's priority slot
and what the agent's first write would be.  The checks the agent makes at start (units, the
heartbeat's priority array, a free slot, a plausible setpoint base) are reported as problems
instead of refusing.  ``modbus_orders`` decodes raw registers in every word and byte order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from edge_agent.bms.bacnet_client import BacnetClient
from edge_agent.bms.device_io import DeviceError
from edge_agent.bms.modbus_client import REGISTER_COUNT, ModbusClient, decode_registers
from edge_agent.bms.points import BACNET_UNITS, Point, PointList, from_si, to_si
from edge_agent.bms.setpoint_base import base_without, implausible_setpoint

SI_UNITS = {"degC": "°C", "degF": "°C", "W": "kW", "kW": "kW", "BTU/h": "kW", "ton": "kW",
            "percent": "%"}


@dataclass
class ProbeRow:
    role: str
    name: str
    where: str
    value: str  # in the device's units
    si: str  # inside: °C, kW
    commandable: str
    slot: str
    writes: str


@dataclass
class ProbeReport:
    rows: list[ProbeRow] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)

    def table(self) -> str:
        head = ("role", "name", "where", "value", "inside", "commandable", "our slot",
                "the agent would write")
        cells = [head, *((r.role, r.name, r.where, r.value, r.si, r.commandable, r.slot,
                          r.writes) for r in self.rows)]
        widths = [max(len(c[k]) for c in cells) for k in range(len(head))]
        lines = ["  ".join(c[k].ljust(widths[k]) for k in range(len(head))).rstrip()
                 for c in cells]
        lines.insert(1, "  ".join("-" * w for w in widths))
        return "\n".join(lines)


def _fmt(value: float, units: str) -> str:
    return f"{value:.6g} {units}"


async def _read_input(bac: BacnetClient | None, modbus: ModbusClient | None, p: Point
                      ) -> float:
    if p.protocol == "modbus":
        assert modbus is not None
        return await modbus.read_point(p)
    assert bac is not None and p.object is not None
    return await bac.read_float(p.object) * p.scale


async def _units(bac: BacnetClient, report: ProbeReport, name: str, obj: str,
                 units: str) -> None:
    try:
        actual = await bac.read_units(obj)
    except DeviceError as exc:
        report.problems.append(f"{name} ({obj}): units not readable: {exc}")
        return
    if actual != BACNET_UNITS[units]:
        report.problems.append(f"{name} ({obj}): the point list says {units} but the device "
                               f"reports {actual}")


def _slot_text(slots: list[float | None], priority: int) -> str:
    held = slots[priority - 1]
    return f"{priority}: empty" if held is None else f"{priority}: holds {held:g}"


async def probe(points: PointList, bac: BacnetClient | None, modbus: ModbusClient | None
                ) -> ProbeReport:
    """Read every point of ``points`` once (clients open on the running loop); never write."""
    report = ProbeReport()
    inputs: list[tuple[str, Point, str]] = [
        *(("zone temperature", p, p.units) for p in points.zone_temperatures),
        *(("power meter" + (" (−)" if m.sign < 0 else ""), m, m.units) for m in points.meters),
        *(("outdoor air", p, p.units) for p in points.outdoor)]
    for role, p, units in inputs:
        where = p.object or f"{p.register_kind} register {p.first_register}"
        try:
            raw = await _read_input(bac, modbus, p)
            value, si = _fmt(raw, units), _fmt(to_si(raw, units), SI_UNITS[units])
            if not math.isfinite(raw):
                report.problems.append(f"{p.name} ({where}): {raw!r} is not a number")
        except DeviceError as exc:
            value, si = f"FAILED ({exc.reason})", "-"
            report.problems.append(f"{p.name} ({where}): {exc}")
        if p.protocol == "bacnet" and p.object is not None and bac is not None:
            await _units(bac, report, p.name, p.object, units)
        report.rows.append(ProbeRow(role, p.name, where, value, si, "-", "-", "nothing"))
    if bac is not None:
        await _probe_actuator(points, bac, report)
        await _probe_heartbeat(points, bac, report)
    return report


async def _probe_actuator(points: PointList, bac: BacnetClient, report: ProbeReport) -> None:
    a = points.actuator
    row = ProbeRow("actuator", a.name, a.object, "-", "-", "-", "-", "-")
    report.rows.append(row)
    await _units(bac, report, a.name, a.object, a.units)
    try:
        present = await bac.read_float(a.object)
        row.value, row.si = _fmt(present, a.units), _fmt(to_si(present, a.units),
                                                         SI_UNITS[a.units])
        slots = await bac.read_priority_array(a.object)
        default = await bac.read_float(a.object, "relinquish-default")
    except DeviceError as exc:
        report.problems.append(f"{a.name} ({a.object}): {exc}")
        row.commandable = "no?" if "priority-array" in str(exc) else "?"
        return
    row.commandable = "yes"
    row.slot = _slot_text(slots, a.priority)
    if slots[a.priority - 1] is not None:
        report.problems.append(f"{a.name} ({a.object}): priority {a.priority} holds "
                               f"{slots[a.priority - 1]:g}: the agent starts only if that is "
                               "its own earlier write")
    higher = [p for p in range(1, a.priority) if slots[p - 1] is not None]
    if higher:
        row.slot += f" (priority {higher[0]} overrides)"
    if a.kind == "demand-limit":
        row.writes = f"a limit in {a.min_limit:g}–{a.max_limit:g} % at priority {a.priority}, " \
                     f"from the fleet's draw, ±{(a.max_rate or 0.0) * 60:g} %/min"
        return
    base = base_without(slots, a.priority, default)
    problem = implausible_setpoint(to_si(base.value, a.units))
    if problem is not None:
        row.writes = f"nothing: the base ({base.source}) is {base.value:g} {a.units}"
        report.problems.append(f"{a.name} ({a.object}): the setpoint without our priority "
                               f"({base.source}) is {base.value:g} {a.units}: {problem}")
        return
    assert a.max_offset is not None and a.max_rate is not None
    offset = from_si(a.max_offset, a.units) - from_si(0.0, a.units)
    rate = (from_si(a.max_rate, a.units) - from_si(0.0, a.units)) * 60.0
    row.writes = (f"{base.value:g} {a.units} at priority {a.priority} (base: {base.source}), "
                  f"then within ±{offset:.3g}, ≤{rate:.3g} {a.units}/min")


async def _probe_heartbeat(points: PointList, bac: BacnetClient, report: ProbeReport) -> None:
    beat, priority = points.heartbeat, points.actuator.priority
    row = ProbeRow("heartbeat", beat.name, beat.object, "-", "-", "-", "-", "-")
    report.rows.append(row)
    try:
        row.value = str(await bac.read(beat.object))
    except DeviceError as exc:
        report.problems.append(f"{beat.name} ({beat.object}): {exc}")
        return
    try:
        slots: list[float | None] | None = await bac.read_priority_array(beat.object)
    except DeviceError as exc:
        if exc.reason != "device-error":
            report.problems.append(f"{beat.name} ({beat.object}): {exc}")
            return
        slots = None
    row.commandable = "yes" if slots is not None else "no"
    if (slots is not None) != beat.priority_array:
        report.problems.append(
            f"{beat.name} ({beat.object}): the device says it has "
            f"{'a' if slots is not None else 'no'} priority array: "
            + ("set priority_array = false in [heartbeat]" if beat.priority_array
               else "remove priority_array = false from [heartbeat]"))
    if slots is not None:
        row.slot = _slot_text(slots, priority)
        if slots[priority - 1] is not None:
            report.problems.append(f"{beat.name} ({beat.object}): priority {priority} holds "
                                   f"{slots[priority - 1]:g}: the agent starts only if that "
                                   "is its own earlier write")
    what = "active/inactive, toggled" if beat.toggles else "a counter 1, 2, 3…"
    where = f"at priority {priority}" if beat.priority_array else "without a priority"
    row.writes = f"{what} every tick, {where}"


ORDERS: dict[str, tuple[Literal["big", "little"], Literal["big", "little"]]] = {
    "ABCD": ("big", "big"), "CDAB": ("little", "big"), "BADC": ("big", "little"),
    "DCBA": ("little", "little")}  # (word_order, byte_order) in the point list's terms


def modbus_orders(registers: list[int]) -> list[tuple[str, dict[str, float | None]]]:
    """Per data type, the value of ``registers`` (from the first) in each order: ABCD (the
    point list's word_order big, byte_order big), CDAB (word little), BADC (byte little),
    DCBA (both little); None where too few registers were read."""
    rows: list[tuple[str, dict[str, float | None]]] = []
    for data_type, count in REGISTER_COUNT.items():
        values: dict[str, float | None] = {}
        for label, (word, byte) in ORDERS.items():
            if count == 1 and word == "little":
                continue  # one register: only the byte order matters
            values[label] = None if len(registers) < count else \
                decode_registers(registers[:count], data_type, word, byte)
        rows.append((data_type, values))
    return rows


def plausible_power_order(registers: list[int], data_type: str = "float32"
                          ) -> tuple[str | None, float | None]:
    """The word order (big/little, bytes big) in which ``registers`` read as a plausible
    power (finite, 0.01 … 10⁶ in magnitude), if exactly one does; else (None, None)."""
    count = REGISTER_COUNT[data_type]
    if len(registers) < count:
        return None, None
    found: list[tuple[str, float]] = []
    words: tuple[Literal["big", "little"], ...] = ("big", "little")
    for word in words:
        value = decode_registers(registers[:count], data_type, word, "big")
        if math.isfinite(value) and 1e-2 <= abs(value) <= 1e6:
            found.append((word, value))
    if len(found) != 1:
        return None, None
    return found[0]


def orders_table(registers: list[int]) -> str:
    labels = list(ORDERS)
    lines = ["registers: " + " ".join(f"0x{r:04x}" for r in registers),
             "type     " + "".join(f"{x:>16}" for x in labels)]
    for data_type, values in modbus_orders(registers):
        cells = [("-" if values.get(x) is None and x in values else
                  "" if x not in values else f"{values[x]:.7g}") for x in labels]
        lines.append(f"{data_type:<9}" + "".join(f"{c:>16}" for c in cells))
    return "\n".join(lines)
