"""A point-list draft from a device inventory (``edge-agent points discover``), for the
integrator to check and complete (beyond the paper).

Each role (zone temperatures, the power meter, the setpoint actuator, the heartbeat, the
outdoor air) is guessed from the objects' names and units.  A guessed role is written as a live
table of the format :mod:`edge_agent.bms.points` loads, preceded by a ``# GUESS`` comment naming
the object it came from; a role with no candidate is left commented out, with what to fill in.
The whole inventory follows as comments.  Nothing here talks to a device.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable
from dataclasses import dataclass, field

from edge_agent.bms.discover import DeviceInventory, ObjectInfo

TEMPERATURE_UNITS = {"degrees-celsius": "degC", "degrees-fahrenheit": "degF"}
POWER_UNITS = {"watts": "W", "kilowatts": "kW", "btus-per-hour": "BTU/h",
               "tons-refrigeration": "ton"}
_OUTDOOR = {"outdoor", "outside", "oat", "oa", "ambient", "oadb"}
_SETPOINT = {"setpoint", "sp", "stpt", "spt", "csp", "clgsp", "setpt", "set"}
_COOLING = {"cool", "cooling", "clg"}
_HEATING = {"heat", "heating", "htg", "hsp"}
_NOT_ZONE = {"supply", "return", "discharge", "mixed", "sat", "rat", "dat", "mat", "water",
             "chw", "hw", "cw", "condenser", "evaporator", "duct", "coil"}
_HEARTBEAT = {"heartbeat", "watchdog", "keepalive", "hb", "alive"}
_METER = {"power", "demand", "kw", "meter", "main", "building", "total"}
MAX_ZONES = 64  # points.py's limit


def tokens(name: str) -> set[str]:
    """An object name's words, lower case: ``B3-Zone_Temp SP`` → {b3, zone, temp, sp}; words
    run together are split where a known word ends (``ZoneTempSP``: camel case)."""
    spaced = re.sub(r"([a-z])([A-Z])", r"\1 \2", name)
    words = {w for w in re.split(r"[^a-z0-9]+", spaced.lower()) if w}
    if "heart" in words and "beat" in words:
        words.add("heartbeat")
    if "set" in words and ("point" in words or "pt" in words):
        words.add("setpoint")
    return words


def is_temperature(o: ObjectInfo) -> bool:
    return o.units in TEMPERATURE_UNITS


def outdoor_candidates(objects: Iterable[ObjectInfo]) -> list[ObjectInfo]:
    return [o for o in objects if is_temperature(o) and not o.commandable
            and o.type in ("analog-input", "analog-value") and tokens(o.name) & _OUTDOOR]


def setpoint_candidates(objects: Iterable[ObjectInfo]) -> list[ObjectInfo]:
    """Commandable analog temperatures, a cooling setpoint first; heating setpoints left out
    (the agent sheds cooling load)."""
    found = [o for o in objects if is_temperature(o) and o.commandable
             and o.type in ("analog-value", "analog-output")
             and not tokens(o.name) & _HEATING]

    def rank(o: ObjectInfo) -> int:
        words = tokens(o.name)
        return -(2 * bool(words & _COOLING) + bool(words & _SETPOINT))
    return sorted(found, key=rank)


def zone_candidates(objects: Iterable[ObjectInfo]) -> list[ObjectInfo]:
    return [o for o in objects if is_temperature(o) and not o.commandable
            and o.type in ("analog-input", "analog-value")
            and not tokens(o.name) & (_OUTDOOR | _SETPOINT | _NOT_ZONE)][:MAX_ZONES]


def heartbeat_candidates(objects: Iterable[ObjectInfo]) -> list[ObjectInfo]:
    return [o for o in objects if o.type in ("analog-value", "analog-output", "binary-value",
                                             "binary-output")
            and tokens(o.name) & _HEARTBEAT and not is_temperature(o)]


def meter_candidates(objects: Iterable[ObjectInfo]) -> list[ObjectInfo]:
    found = [o for o in objects if o.units in POWER_UNITS and not o.commandable
             and o.type in ("analog-input", "analog-value")]
    return sorted(found, key=lambda o: -len(tokens(o.name) & _METER))


@dataclass(frozen=True)
class ModbusMeter:
    """A Modbus register the integrator named as the meter, and the order it decodes in."""

    host: str
    port: int
    unit_id: int
    register: int
    register_kind: str
    data_type: str
    word_order: str | None  # None: no order gives a plausible power
    byte_order: str
    value: float | None


@dataclass(frozen=True)
class DraftOptions:
    building: str
    local_address: str
    priority: int = 10
    max_offset: str = "1 degC"
    max_rate: str = "0.5 degC/min"
    timeout: str = "1 s"
    bbmd: str | None = None
    ttl: str = "900 s"
    modbus: ModbusMeter | None = None


@dataclass
class Draft:
    text: str
    guessed: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)


def _q(text: str) -> str:
    return json.dumps(text, ensure_ascii=False)  # a TOML basic string


def _c(text: str) -> str:
    return " ".join(text.split())  # one comment line


def point_name(o: ObjectInfo, used: set[str]) -> str:
    name = re.sub(r"[^A-Za-z0-9_.-]+", "-", o.name).strip("-")[:56] or \
        o.object.replace(",", "-")
    unique, k = name, 2
    while unique in used:
        unique, k = f"{name}-{k}", k + 1
    used.add(unique)
    return unique


def describe(o: ObjectInfo) -> str:
    value = "?" if o.present_value is None else f"{o.present_value:g}"
    kind = "commandable" if o.commandable else "no priority array"
    return _c(f"{o.object} {_q(o.name)}, {o.units or 'no units'}, present value {value}, "
              f"{kind}")


def _guess(role: str, o: ObjectInfo, others: list[ObjectInfo]) -> str:
    line = f"# GUESS ({role}): {describe(o)}: check it"
    if others:
        line += "\n# other candidates: " + "; ".join(f"{x.object} {_q(x.name)}" for x in others)
    return line


def _header(inventory: DeviceInventory, options: DraftOptions) -> list[str]:
    out = [f"# Point list DRAFT of device {inventory.instance} {_q(inventory.name)} at "
           f"{inventory.address}, written by `edge-agent points discover`.",
           "# Every GUESS below is a guess from object names and units: check each against "
           "the BMS's documentation, complete what is commented out, then run",
           "# `edge-agent points probe` on this file (it reads every point once, writes "
           "nothing).  docs/integrator.md, \"Discovery and probe\".",
           "schema_version = 1", f"building = {_q(options.building)}", "",
           "[bacnet]", f"address = {_q(inventory.address)}",
           f"device_instance = {inventory.instance}",
           f"local_address = {_q(options.local_address)}  # the agent's own BACnet/IP port",
           f"timeout = {_q(options.timeout)}"]
    if options.bbmd is not None:
        out += [f"bbmd = {_q(options.bbmd)}  # foreign-device registration (another subnet)",
                f"ttl = {_q(options.ttl)}"]
    modbus = options.modbus
    if modbus is not None:
        out += ["", "[modbus]", f"host = {_q(modbus.host)}", f"port = {modbus.port}",
                f"unit_id = {modbus.unit_id}", f"timeout = {_q(options.timeout)}"]
    return [*out, ""]


def _bacnet_point(o: ObjectInfo, used: set[str]) -> list[str]:
    return [f"name = {_q(point_name(o, used))}", 'protocol = "bacnet"',
            f"object = {_q(o.object)}"]


def _zones(objects: list[ObjectInfo], used: set[str], draft: Draft) -> list[str]:
    zones = zone_candidates(objects)
    if not zones:
        draft.missing.append("zone_temperatures")
        return ["# NO CANDIDATE (zone temperature): no temperature input found; fill in",
                "# [[zone_temperatures]]", '# name = "zone-1"', '# protocol = "bacnet"',
                '# object = "analog-input,1"', '# units = "degC"', ""]
    draft.guessed.append("zone_temperatures")
    out: list[str] = []
    for o in zones:
        out += [_guess("zone temperature", o, []), "[[zone_temperatures]]",
                *_bacnet_point(o, used), f"units = {_q(TEMPERATURE_UNITS[o.units or ''])}",
                "weight = 1.0  # the zone's share of the building (floor area)", ""]
    return out


def _meter(objects: list[ObjectInfo], modbus: ModbusMeter | None, used: set[str],
           draft: Draft) -> list[str]:
    meters = meter_candidates(objects)
    if modbus is not None:
        draft.guessed.append("power_meter")
        order = modbus.word_order or "big"
        value = "no plausible power in any word order" if modbus.word_order is None else \
            f"reads {modbus.value:g} with word_order {order}"
        also = [] if not meters else ["# (BACnet power objects also found: " + "; ".join(
            f"{x.object} {_q(x.name)}" for x in meters) + ")", ""]
        return [_c(f"# GUESS (power meter): Modbus {modbus.register_kind} register "
                   f"{modbus.register} {modbus.data_type}, {value}; the units are not "
                   "discoverable over Modbus: check them (`points probe --modbus` shows every "
                   "order)"),
                "[power_meter]", 'name = "main-meter"', 'protocol = "modbus"',
                f"register = {modbus.register}", f"register_kind = {_q(modbus.register_kind)}",
                f"data_type = {_q(modbus.data_type)}", f"word_order = {_q(order)}",
                f"byte_order = {_q(modbus.byte_order)}", 'units = "kW"', "", *also]
    if not meters:
        draft.missing.append("power_meter")
        return ["# NO CANDIDATE (power meter): no BACnet power object; a Modbus meter: run "
                "discover with --modbus HOST:PORT --register R, or fill in",
                "# [power_meter]", '# name = "main-meter"', '# protocol = "modbus"',
                "# register = 0", '# data_type = "float32"', '# units = "kW"', ""]
    draft.guessed.append("power_meter")
    o = meters[0]
    return [_guess("power meter", o, meters[1:]), "[power_meter]", *_bacnet_point(o, used),
            f"units = {_q(POWER_UNITS[o.units or ''])}", ""]


def _actuator(objects: list[ObjectInfo], options: DraftOptions, used: set[str],
              draft: Draft) -> list[str]:
    setpoints = setpoint_candidates(objects)
    if not setpoints:
        draft.missing.append("actuator")
        return ["# NO CANDIDATE (cooling setpoint): no commandable temperature value; fill "
                "in (or a demand-limit actuator in percent)",
                "# [actuator]", '# name = "zone-setpoint"', '# kind = "setpoint-offset"',
                '# object = "analog-value,1"', f"# priority = {options.priority}",
                '# units = "degC"', f"# max_offset = {_q(options.max_offset)}",
                f"# max_rate = {_q(options.max_rate)}", ""]
    draft.guessed.append("actuator")
    o = setpoints[0]
    return [_guess("cooling setpoint", o, setpoints[1:]), "[actuator]",
            *_bacnet_point(o, used), 'kind = "setpoint-offset"',
            f"priority = {options.priority}  # the agent's own slot: no other writer here",
            f"units = {_q(TEMPERATURE_UNITS[o.units or ''])}",
            f"max_offset = {_q(options.max_offset)}  # at most the building's comfort "
            "tolerance (campus file)",
            f"max_rate = {_q(options.max_rate)}",
            '# resolution = "0.1 degF"  # if the BMS stores setpoints in steps', ""]


def _heartbeat(objects: list[ObjectInfo], used: set[str], draft: Draft) -> list[str]:
    beats = heartbeat_candidates(objects)
    if not beats:
        draft.missing.append("heartbeat")
        return ["# NO CANDIDATE (heartbeat): no value named heartbeat/watchdog; the BMS's DR "
                "watchdog point: fill in", "# [heartbeat]", '# name = "dr-heartbeat"',
                '# object = "analog-value,2"', '# timeout = "30 s"', ""]
    draft.guessed.append("heartbeat")
    o = beats[0]
    plain = [] if o.commandable else \
        ["priority_array = false  # a plain writable value (the device says)"]
    return [_guess("heartbeat", o, beats[1:]), "[heartbeat]", *_bacnet_point(o, used), *plain,
            'timeout = "30 s"  # the BMS watchdog\'s: check it', ""]


def _outdoor(objects: list[ObjectInfo], used: set[str], draft: Draft) -> list[str]:
    outdoor = outdoor_candidates(objects)
    if not outdoor:
        return ["# (optional) no outdoor-air candidate: the campus file's profile is used", ""]
    draft.guessed.append("outdoor_air")
    o = outdoor[0]
    return [_guess("outdoor air", o, outdoor[1:]), "[outdoor_air]", *_bacnet_point(o, used),
            f"units = {_q(TEMPERATURE_UNITS[o.units or ''])}", ""]


def render(inventory: DeviceInventory, options: DraftOptions) -> Draft:
    """The draft point list of one device (the inventory, as comments, at the end)."""
    objects, used, draft = inventory.objects, set[str](), Draft("")
    out = [*_header(inventory, options), *_zones(objects, used, draft),
           *_meter(objects, options.modbus, used, draft),
           *_actuator(objects, options, used, draft), *_heartbeat(objects, used, draft),
           *_outdoor(objects, used, draft),
           f"# Inventory of device {inventory.instance}: {len(objects)} point objects",
           *(f"#   {describe(o)}" + (", status flags" if o.status_flags else "")
             for o in objects)]
    draft.text = "\n".join(out) + "\n"
    return draft
