"""The campus file refuses non-finite and non-physical numbers, naming the field (issue 13)."""

from __future__ import annotations

import tomllib
from typing import Any

import pytest

from edge_agent.config.campus import DEFAULT_CAMPUS, ConfigError, parse_campus


def raw() -> dict[str, Any]:
    with DEFAULT_CAMPUS.open("rb") as handle:
        return tomllib.load(handle)


def message_for(data: dict[str, Any]) -> str:
    with pytest.raises(ConfigError) as info:
        parse_campus(data, "test.toml")
    return str(info.value)


@pytest.mark.parametrize(("path", "value"), [
    (("buildings", 3, "thermal_capacitance"), "1e999 kWh/degC"),
    (("buildings", 0, "thermal_resistance"), "-1e999 degC/kW"),
    (("buildings", 1, "ramp_limit"), "1e400 kW/min"),
    (("buildings", 2, "cop"), float("inf")),
    (("buildings", 2, "cop"), float("nan")),
    (("graph", "edges", 1, "weight"), float("inf")),
    (("control", "perturbation_share"), float("inf")),
    (("control", "observer_k1"), float("nan")),
    (("control", "campus_loop_authority"), float("nan")),
])
def test_non_finite_numbers_are_refused_with_the_fields_path(path: tuple[Any, ...], value: Any
                                                              ) -> None:
    data = raw()
    node: Any = data
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value
    message = message_for(data)
    location = "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path).lstrip(".")
    # the location printer adds the building's id after its index
    location = location.replace("buildings[3]", "buildings[3](B3)").replace(
        "buildings[0]", "buildings[0](B0)").replace("buildings[1]", "buildings[1](B1)").replace(
        "buildings[2]", "buildings[2](B2)")
    assert location in message, message
    assert "finite" in message, message


def test_a_quantity_is_accepted_up_to_the_edge_of_the_range() -> None:
    data = raw()
    data["buildings"][0]["setpoint"] = "40 degC"
    data["ambient"]["profile"][0]["temperature"] = "-40 degC"
    data["ambient"]["profile"][1]["temperature"] = "60 degC"
    config = parse_campus(data)
    assert config.buildings[0].setpoint == 40.0
    assert config.ambient.profile[1].temperature == 60.0


@pytest.mark.parametrize(("where", "value", "location", "bound"), [
    ("setpoint", "-300 degC", "buildings[1](B1).setpoint", "greater than or equal to 5"),
    ("setpoint", "41 degC", "buildings[1](B1).setpoint", "less than or equal to 40"),
    ("ambient", "1e6 degC", "ambient.profile[2].temperature", "less than or equal to 60"),
    ("ambient", "-41 degC", "ambient.profile[2].temperature", "greater than or equal to -40"),
])
def test_non_physical_temperatures_are_refused(where: str, value: str, location: str,
                                               bound: str) -> None:
    data = raw()
    if where == "setpoint":
        data["buildings"][1]["setpoint"] = value
    else:
        data["ambient"]["profile"][2]["temperature"] = value
    message = message_for(data)
    assert location in message and bound in message, message


def test_switching_gain_fraction_is_checked_against_eq_16_for_this_campus() -> None:
    """ρ_i = f·ū_i and ρ_max < min ū_i: f < min ū / max ū = 35/50 for Table 1's ramps."""
    data = raw()
    data["control"]["switching_gain_fraction"] = 0.69
    assert parse_campus(data).control.switching_gain_fraction == 0.69
    data["control"]["switching_gain_fraction"] = 0.8
    message = message_for(data)
    assert "control.switching_gain_fraction" in message
    assert "eq. (16)" in message and "0.700" in message and "B3" in message, message
    # the bound moves with the buildings: equal ramps allow anything below 1
    for building in data["buildings"]:
        building["ramp_limit"] = "40 kW/min"
    assert parse_campus(data).control.switching_gain_fraction == 0.8
