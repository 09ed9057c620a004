"""Point lists: strict validation with the field's path, units converted at the boundary."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
from numpy.testing import assert_allclose

from edge_agent.bms.points import (
    BTU_PER_HOUR_KW,
    TON_KW,
    PointsError,
    from_si,
    load_points,
    parse_points,
    to_si,
)

VALID: dict[str, Any] = {
    "schema_version": 1, "building": "B3",
    "bacnet": {"address": "127.0.0.1/32:47813", "device_instance": 3003,
               "local_address": "127.0.0.1/32:47913", "timeout": "1 s"},
    "modbus": {"host": "127.0.0.1", "port": 15023, "unit_id": 1, "timeout": "0.5 s"},
    "zone_temperatures": [
        {"name": "zone-1", "protocol": "bacnet", "object": "analog-input,1", "units": "degC",
         "weight": 3.0},
        {"name": "zone-2", "protocol": "modbus", "register": 4, "data_type": "int16",
         "scale": 0.1, "units": "degF", "weight": 1.0}],
    "power_meter": {"name": "main-meter", "protocol": "modbus", "register": 0,
                    "register_kind": "input", "data_type": "float32", "word_order": "big",
                    "byte_order": "big", "scale": 1.0, "units": "kW"},
    "actuator": {"name": "zone-setpoint", "kind": "setpoint-offset", "protocol": "bacnet",
                 "object": "analog-value,1", "priority": 10, "units": "degC",
                 "max_offset": "2 degC", "max_rate": "0.5 degC/min"},
    "heartbeat": {"name": "dr-heartbeat", "protocol": "bacnet", "object": "analog-value,2",
                  "timeout": "30 s"},
}


def with_change(path: str, value: Any) -> dict[str, Any]:
    data = copy.deepcopy(VALID)
    node: Any = data
    parts = path.split(".")
    for part in parts[:-1]:
        node = node[int(part)] if part.isdigit() else node[part]
    if value is None:
        del node[parts[-1]]
    else:
        node[parts[-1]] = value
    return data


def test_valid_point_list_in_internal_units(tmp_path: Path) -> None:
    points = parse_points(VALID)
    assert points.bacnet is not None and points.modbus is not None
    assert points.modbus.timeout == 0.5 and points.bacnet.timeout == 1.0
    assert points.actuator.max_offset == 2.0
    assert_allclose(points.actuator.max_rate or 0.0, 0.5 / 60.0)
    assert points.zone_temperatures[1].first_register == 4
    assert_allclose(points.weights(), [0.75, 0.25])


@pytest.mark.parametrize(("path", "value", "message"), [
    ("power_meter.word_order", "middle", r"power_meter\.word_order: Input should be 'big'"),
    ("power_meter.data_type", "float16", r"power_meter\.data_type"),
    ("zone_temperatures.0.units", "K", r"zone_temperatures\[0\]\.units"),
    ("zone_temperatures.0.weight", 0.0, r"zone_temperatures\[0\]\.weight"),
    ("zone_temperatures.1.object", "analog-input,2", r"zone_temperatures\[1\]: `object` is "
                                                     r"for bacnet"),
    ("power_meter.register", None, r"power_meter: a modbus point needs `register`"),
    ("actuator.priority", 17, r"actuator\.priority"),
    ("actuator.max_rate", "3 kW", r"actuator: max_rate: unit 'kW' is not a unit of "
                                  r"temperature rate"),
    ("actuator.max_offset", "2", r"actuator\.max_offset"),
    ("actuator.units", "percent", r"actuator: units: a setpoint-offset actuator"),
    ("bacnet.timeout", "1", r"bacnet\.timeout"),
    ("bacnet.device_instance", 4194303, r"bacnet\.device_instance"),
    ("modbus.timeout", "60 s", r"modbus\.timeout"),
    ("heartbeat.colour", "red", r"heartbeat\.colour: Extra inputs are not permitted"),
    ("modbus", None, r"zone_temperatures\[1\]: protocol 'modbus' but no \[modbus\] device section"),
    ("heartbeat.object", "analog-value,1", r"heartbeat\.object: must not be the actuator"),
    ("actuator.resolution", "1 %", r"actuator: resolution: unit '%' is not a unit of "
                                   r"temperature difference"),
    ("actuator.resolution", "-0.5 degF", r"actuator\.resolution"),
    ("bacnet.bbmd", "10.0.0.1", r"bacnet\.bbmd: String should match pattern"),
    ("bacnet.ttl", "10 s", r"bacnet\.ttl: Input should be greater than or equal to 30"),
])
def test_errors_name_the_field(path: str, value: Any, message: str) -> None:
    with pytest.raises(PointsError, match=message) as raised:
        parse_points(with_change(path, value), "b3.toml")
    assert str(raised.value).startswith("b3.toml: ")


def test_demand_limit_actuator() -> None:
    actuator = {"name": "chiller-limit", "kind": "demand-limit", "object": "analog-value,3",
                "priority": 10, "units": "percent", "min_limit": 20.0, "max_limit": 100.0,
                "max_rate": "10 %/min"}
    points = parse_points({**VALID, "actuator": actuator})
    assert_allclose(points.actuator.max_rate or 0.0, 10.0 / 60.0)
    with pytest.raises(PointsError, match="actuator: units: a demand-limit actuator"):
        parse_points({**VALID, "actuator": {**actuator, "units": "degC"}})
    with pytest.raises(PointsError, match="min_limit must be below max_limit"):
        parse_points({**VALID, "actuator": {**actuator, "min_limit": 100.0}})
    stepped = parse_points({**VALID, "actuator": {**actuator, "resolution": "1 %"}})
    assert stepped.actuator.resolution_in_units() == 1.0


def test_units_at_the_boundary() -> None:
    assert_allclose(to_si(77.0, "degF"), 25.0)
    assert_allclose(from_si(25.0, "degF"), 77.0)
    assert_allclose(to_si(2500.0, "W"), 2.5)
    assert_allclose(to_si(12000.0, "BTU/h"), 12000 * 0.29307107e-3)
    assert_allclose(to_si(1.0, "ton"), 3.5168525)
    assert_allclose(TON_KW / BTU_PER_HOUR_KW, 12000.0, rtol=1e-7)  # 1 ton = 12 000 BTU/h
    for units in ("degC", "degF", "W", "kW", "BTU/h", "ton", "percent"):
        assert_allclose(from_si(to_si(123.4, units), units), 123.4)


def test_load_points_errors(tmp_path: Path) -> None:
    with pytest.raises(PointsError, match="no such point list"):
        load_points(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("schema_version = 1\nbuilding = [")
    with pytest.raises(PointsError, match="not valid TOML"):
        load_points(bad)


def test_the_integrators_example_is_a_valid_point_list() -> None:
    text = (Path(__file__).resolve().parents[4] / "docs" / "integrator.md").read_text()
    block = text.split("```toml\n", 1)[1].split("```", 1)[0]
    import tomllib
    points = parse_points(tomllib.loads(block), "docs/integrator.md")
    assert points.building == "B3" and len(points.zone_temperatures) == 2
    assert points.actuator.priority == 10 and points.heartbeat.timeout == 30.0


def test_several_meters_summed_with_their_signs() -> None:
    pv = {"name": "pv-export", "protocol": "modbus", "register": 40, "data_type": "int16",
          "scale_factor_register": 42, "units": "W", "sign": -1}
    points = parse_points({**VALID, "power_meter": [VALID["power_meter"], pv]})
    assert [(m.name, m.sign) for m in points.meters] == [("main-meter", 1), ("pv-export", -1)]
    assert points.meters[1].scale_factor_register == 42
    assert parse_points(VALID).meters[0].name == "main-meter"  # one table: a list of one
    with pytest.raises(PointsError, match=r"power_meter\[1\]\.sign"):
        parse_points({**VALID, "power_meter": [VALID["power_meter"], {**pv, "sign": 2}]})
    with pytest.raises(PointsError, match="duplicate point name main-meter"):
        parse_points({**VALID, "power_meter": [VALID["power_meter"]] * 2})
    with pytest.raises(PointsError, match=r"power_meter: .*at least 1"):
        parse_points({**VALID, "power_meter": []})
    bacnet_sf = {**pv, "protocol": "bacnet", "object": "analog-input,9"}
    del bacnet_sf["register"]
    with pytest.raises(PointsError, match="are for modbus points"):
        parse_points({**VALID, "power_meter": bacnet_sf})


def test_an_outdoor_air_point() -> None:
    outdoor = {"name": "outdoor-air", "protocol": "bacnet", "object": "analog-input,20",
               "units": "degF"}
    points = parse_points({**VALID, "outdoor_air": outdoor})
    assert points.outdoor_air is not None and points.outdoor[0].units == "degF"
    assert parse_points(VALID).outdoor == []
    with pytest.raises(PointsError, match=r"outdoor_air\.units"):
        parse_points({**VALID, "outdoor_air": {**outdoor, "units": "kW"}})
    with pytest.raises(PointsError, match="duplicate point name zone-1"):
        parse_points({**VALID, "outdoor_air": {**outdoor, "name": "zone-1"}})


def test_a_bbmd_for_foreign_device_registration() -> None:
    points = parse_points(with_change("bacnet.bbmd", "10.0.0.1:47808"), "b3.toml")
    assert points.bacnet is not None
    assert (points.bacnet.bbmd, points.bacnet.ttl) == ("10.0.0.1:47808", 900.0)
    points = parse_points({**VALID, "bacnet": {**VALID["bacnet"], "bbmd": "bbmd.site:47808",
                                               "ttl": "5 min"}}, "b3.toml")
    assert points.bacnet is not None and points.bacnet.ttl == 300.0


def test_the_controller_takes_the_meter_unless_told_the_reference() -> None:
    assert parse_points(VALID).actuator.controller_power == "meter"
    cascade = {**VALID["actuator"], "controller_power": "reference"}
    assert parse_points({**VALID, "actuator": cascade}).actuator.controller_power == "reference"
    with pytest.raises(PointsError, match=r"actuator\.controller_power"):
        parse_points({**VALID, "actuator": {**cascade, "controller_power": "setpoint"}})


def test_a_feedforward_needs_its_unit() -> None:
    with_ff = {**VALID["actuator"], "feedforward": "26 kW/degC"}
    assert parse_points({**VALID, "actuator": with_ff}).actuator.feedforward == 26.0
    with pytest.raises(PointsError, match=r"actuator\.feedforward"):
        parse_points({**VALID, "actuator": {**with_ff, "feedforward": "26 kW"}})
    limit = {"name": "chiller-limit", "kind": "demand-limit", "object": "analog-value,3",
             "priority": 10, "units": "percent", "max_rate": "10 %/min",
             "feedforward": "26 kW/degC"}
    with pytest.raises(PointsError, match="feedforward: only for setpoint-offset actuators"):
        parse_points({**VALID, "actuator": limit})


def test_an_actuator_short_of_the_band_is_told_what_it_will_not_shed() -> None:
    """The leader counts on a reach of f·Δθ through an offset of Δθ: an actuator limited to
    less is said at start, with the reach it has (edge_agent/bms/open_plant.py)."""
    from edge_agent.bms.open_plant import reach_shortfall
    from edge_agent.config.campus import DEFAULT_CAMPUS, load_campus

    campus = load_campus(DEFAULT_CAMPUS)
    tolerance = campus.building("B3").comfort_tolerance
    full = parse_points(with_change("actuator.max_offset", f"{tolerance:g} degC"))
    assert reach_shortfall(full, campus, "B3") == ""
    half = parse_points(with_change("actuator.max_offset", f"{tolerance / 2:g} degC"))
    note = reach_shortfall(half, campus, "B3")
    assert f"the zones reach {tolerance / 2:.2g} °C of the {tolerance:.2g} °C" in note
    reached = campus.model_copy(update={"buildings": [
        b.model_copy(update={"setpoint_reach": 0.5}) if b.id == "B3" else b
        for b in campus.buildings]})
    assert f"the zones reach {tolerance / 4:.2g} °C of the {tolerance / 2:.2g} °C" in \
        reach_shortfall(half, reached, "B3")
