"""The point-list draft of a device inventory (edge_agent/bms/draft.py) and the decoding of
Modbus registers in every order (edge_agent/bms/probe.py): roles guessed from names and units
load with points.py; roles without a candidate are commented out."""

from __future__ import annotations

import tomllib

import pytest

from edge_agent.bms.discover import DeviceInventory, ObjectInfo
from edge_agent.bms.draft import DraftOptions, ModbusMeter, render, tokens
from edge_agent.bms.modbus_client import encode_value
from edge_agent.bms.points import PointsError, parse_points
from edge_agent.bms.probe import modbus_orders, plausible_power_order

SLOTS: list[float | None] = [None] * 16


def obj(ref: str, name: str, units: str | None, value: float = 1.0,
        commandable: bool = False) -> ObjectInfo:
    return ObjectInfo(ref, name, units, value, list(SLOTS) if commandable else None, True,
                      value if commandable else None)


AHU = [obj("analog-input,3", "AHU1 Supply Air Temp", "degrees-fahrenheit", 55.0),
       obj("analog-input,4", "OAT", "degrees-fahrenheit", 91.0),
       obj("analog-input,5", "ZoneTemp", "degrees-fahrenheit", 75.0),
       obj("analog-input,6", "Rm 101 Temp", "degrees-fahrenheit", 74.0),
       obj("analog-value,7", "Htg SP", "degrees-fahrenheit", 68.0, commandable=True),
       obj("analog-value,8", "Clg Setpoint", "degrees-fahrenheit", 75.0, commandable=True),
       obj("binary-value,9", "DR Heartbeat", None, 0.0),
       obj("analog-input,10", "Main kW", "kilowatts", 310.0),
       obj("multi-state-value,11", "Occupancy", None, 1.0)]
OPTIONS = DraftOptions(building="B3", local_address="10.0.5.9/24:47808")


def test_tokens_split_camel_case_and_separators() -> None:
    assert tokens("ZoneTemp") == {"zone", "temp"}
    assert {"clg", "setpoint"} <= tokens("Clg Set-Point")
    assert "heartbeat" in tokens("DR_Heart_Beat")


def test_roles_guessed_from_names_and_units_load_as_they_are() -> None:
    draft = render(DeviceInventory(3003, "10.0.5.20:47808", "ahu-1", AHU), OPTIONS)
    points = parse_points(tomllib.loads(draft.text), "draft")
    assert draft.missing == []
    assert [z.object for z in points.zone_temperatures] == ["analog-input,5",
                                                            "analog-input,6"]
    assert all(z.units == "degF" for z in points.zone_temperatures)
    assert points.actuator.object == "analog-value,8"  # the cooling setpoint, not heating
    assert points.actuator.units == "degF" and points.actuator.priority == 10
    assert points.heartbeat.object == "binary-value,9"
    assert points.heartbeat.priority_array is False  # the device has none
    assert points.meters[0].object == "analog-input,10" and points.meters[0].units == "kW"
    assert points.outdoor_air is not None and points.outdoor_air.object == "analog-input,4"
    assert points.bacnet is not None and points.bacnet.address == "10.0.5.20:47808"
    assert draft.text.count("# GUESS") == 6  # two zones, meter, actuator, heartbeat, outdoor
    assert "multi-state-value,11" in draft.text  # listed in the inventory


def test_a_role_without_candidate_is_commented_out_and_the_draft_does_not_load() -> None:
    objects = [o for o in AHU if o.object != "binary-value,9"]
    draft = render(DeviceInventory(3003, "10.0.5.20:47808", "ahu-1", objects), OPTIONS)
    assert draft.missing == ["heartbeat"]
    assert "# [heartbeat]" in draft.text
    with pytest.raises(PointsError, match="heartbeat: Field required"):
        parse_points(tomllib.loads(draft.text), "draft")


def test_a_modbus_meter_and_a_bbmd_go_into_the_draft() -> None:
    meter = ModbusMeter("10.0.5.30", 502, 1, 0, "input", "float32", "little", "big", 140.0)
    options = DraftOptions(building="B3", local_address="10.0.5.9/24:47808",
                           bbmd="10.0.5.1:47808", ttl="600 s", modbus=meter)
    points = parse_points(tomllib.loads(render(
        DeviceInventory(3003, "10.0.5.20:47808", "ahu-1", AHU), options).text), "draft")
    assert points.bacnet is not None and points.bacnet.bbmd == "10.0.5.1:47808"
    assert points.bacnet.ttl == 600.0
    assert points.meters[0].protocol == "modbus" and points.meters[0].word_order == "little"


def test_registers_decoded_in_every_order() -> None:
    words = encode_value(140.0, "float32", "little", "big")  # a CDAB meter
    rows = dict(modbus_orders(words))
    assert rows["float32"]["CDAB"] == 140.0
    assert rows["float32"]["ABCD"] != 140.0
    assert rows["float64"]["ABCD"] is None  # two registers read: no 64-bit value
    assert plausible_power_order(words) == ("little", 140.0)
    assert plausible_power_order(encode_value(140.0, "float32")) == ("big", 140.0)
    int64 = encode_value(-123456789012.0, "int64", "little", "little")
    assert dict(modbus_orders(int64))["int64"]["DCBA"] == -123456789012.0
