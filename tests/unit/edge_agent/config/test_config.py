"""The campus file: Table 1 as printed, units converted once, strict validation with paths."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path
from typing import Any

import pytest
from numpy.testing import assert_allclose

from edge_agent.config.campus import (
    DEFAULT_CAMPUS,
    CampusConfig,
    ConfigError,
    load_campus,
    parse_campus,
)
from edge_agent.config.units import parse_clock, parse_quantity


def raw() -> dict[str, Any]:
    with DEFAULT_CAMPUS.open("rb") as handle:
        return tomllib.load(handle)


def test_table_1_as_printed_in_internal_units(campus_config: CampusConfig) -> None:
    ids = campus_config.ids
    assert ids == ["B0", "B1", "B2", "B3", "B4", "B5"]
    table = {  # Δθ °C, θset °C, R °C/kW, C kWh/°C, n  (η = 2.5, 5 kW per unit)
        "B0": (2, 25, 1.50, 10.0, 100), "B1": (3, 23, 1.25, 15.0, 80),
        "B2": (1, 24, 1.25, 12.5, 100), "B3": (2, 25, 1.00, 7.5, 70),
        "B4": (3, 24, 1.00, 10.0, 80), "B5": (1, 23, 1.40, 11.0, 100),
    }
    for b in campus_config.buildings:
        tol, setpoint, r, c, n = table[b.id]
        assert b.cop == 2.5 and b.rated_power_per_tcl == 5.0
        assert (b.comfort_tolerance, b.setpoint, b.thermal_resistance, b.tcl_count) == (
            tol, setpoint, r, n)
        assert_allclose(b.thermal_capacitance, c * 3600.0)  # kWh/°C → kJ/°C once
    assert campus_config.leader == "B0"


def test_quantities_convert_and_reject_wrong_dimensions() -> None:
    assert_allclose(parse_quantity("10 kWh/degC", "thermal capacitance"), 36000.0)
    assert_allclose(parse_quantity("1.5 K/W", "thermal resistance"), 1500.0)
    assert_allclose(parse_quantity("50 kW/min", "ramp rate"), 50 / 60)
    assert_allclose(parse_quantity("0.3 MW", "power"), 300.0)
    with pytest.raises(ValueError, match="not a unit of thermal capacitance"):
        parse_quantity("15 kW", "thermal capacitance")
    with pytest.raises(ValueError, match="with its unit"):
        parse_quantity(10.0, "thermal capacitance")
    assert parse_clock("16:02") == 16 * 3600 + 120
    with pytest.raises(ValueError):
        parse_clock("16h")


def expect_error(data: dict[str, Any], *fragments: str) -> None:
    with pytest.raises(ConfigError) as info:
        parse_campus(data, "test.toml")
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, message


def test_unknown_key_is_an_error_with_its_path() -> None:
    data = raw()
    data["buildings"][2]["thermal_mass"] = "1 kWh/degC"
    expect_error(data, "buildings[2](B2).thermal_mass", "Extra inputs are not permitted")


def test_negative_capacitance_names_the_field() -> None:
    data = raw()
    data["buildings"][3]["thermal_capacitance"] = "-7.5 kWh/degC"
    expect_error(data, "buildings[3](B3).thermal_capacitance", "greater than 0")


def test_wrong_unit_names_the_field() -> None:
    data = raw()
    data["buildings"][1]["thermal_resistance"] = "1.25 kW"
    expect_error(data, "buildings[1](B1).thermal_resistance", "not a unit of thermal resistance")


def test_setpoint_reach_defaults_to_the_papers_one_and_is_a_share() -> None:
    assert all(b.setpoint_reach == 1.0 for b in parse_campus(raw()).buildings)
    data = raw()
    data["buildings"][4]["setpoint_reach"] = 0.41
    assert parse_campus(data).buildings[4].setpoint_reach == 0.41
    data["buildings"][4]["setpoint_reach"] = 1.2
    expect_error(data, "buildings[4](B4).setpoint_reach", "less than or equal to 1")
    data["buildings"][4]["setpoint_reach"] = 0
    expect_error(data, "buildings[4](B4).setpoint_reach", "greater than 0")


def test_graph_without_spanning_tree_is_rejected() -> None:
    data = copy.deepcopy(raw())
    data["graph"]["edges"] = [e for e in data["graph"]["edges"] if e["to"] != "B5"]
    expect_error(data, "graph.edges", "no spanning tree rooted at B0", "B5")


def test_edge_into_leader_and_unknown_building_are_rejected() -> None:
    data = raw()
    data["graph"]["edges"].append({"from": "B1", "to": "B0"})
    expect_error(data, "graph.edges[6]", "leader")
    data = raw()
    data["graph"]["edges"].append({"from": "B9", "to": "B1"})
    expect_error(data, "graph.edges[6]", "unknown building 'B9'")


def test_missing_file_and_bad_toml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such campus file"):
        load_campus(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_campus(bad)


def test_graph_note_says_the_figure_is_missing(campus_config: CampusConfig) -> None:
    note = campus_config.graph.note
    assert "missing" in note and "our choice" in note
    pinned = {e.target for e in campus_config.graph.edges if e.source == "B0"}
    assert pinned == {"B1", "B2"}  # not every follower hears the leader
