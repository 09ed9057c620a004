"""Point lists rendered for the virtual BMS (deploy/virtual_bms/points.py) and the template
deploy/points/example.toml, validated by the agent's own loader (edge_agent.bms.points)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from numpy.testing import assert_allclose

from edge_agent.bms.points import load_points, parse_points
from edge_agent.config.campus import CampusConfig, load_campus
from edge_agent.core.thermal import BuildingParameters

DEPLOY = Path(__file__).resolve().parents[3] / "deploy"
from deploy.energyplus.campus_plant import ENERGYPLUS_CAMPUS  # noqa: E402
from deploy.virtual_bms.physics import thermostat_for  # noqa: E402
from deploy.virtual_bms.points import (  # noqa: E402
    ENERGYPLUS_DEAD_TIME_S,
    ENERGYPLUS_METER_PERIOD_S,
    BmsEndpoints,
    render_point_list,
)
from edge_agent.bms.tuning import eq1_kick_kw_per_c  # noqa: E402

COMMISSIONED = ENERGYPLUS_CAMPUS.with_name("campus-energyplus-commissioned.toml")

ENDPOINTS = BmsEndpoints(bacnet_port=47813, device_instance=3003, agent_bacnet_port=47913,
                         modbus_port=15023, word_order="little")


@pytest.mark.parametrize("power_via", ["modbus", "bacnet"])
def test_rendered_lists_are_valid_and_point_at_the_run(campus_config: CampusConfig,
                                                       power_via: str) -> None:
    for row in campus_config.buildings:
        points = parse_points(tomllib.loads(render_point_list(row, ENDPOINTS, 4.0,
                                                              power_via=power_via)))
        assert points.building == row.id
        assert points.bacnet is not None and points.bacnet.address == "127.0.0.1/32:47813"
        assert points.bacnet.device_instance == 3003
        assert points.bacnet.local_address == "127.0.0.1/32:47913"
        assert points.modbus is not None and points.modbus.port == 15023
        assert points.meters[0].protocol == power_via
        if power_via == "modbus":
            assert points.meters[0].word_order == "little"
        assert points.actuator.priority == 10 and points.actuator.object == "analog-value,1"
        assert_allclose(points.actuator.max_offset, row.comfort_tolerance)  # ±Δθ
        assert points.heartbeat.timeout == 4.0 and points.heartbeat.object == "analog-value,2"
        kp = thermostat_for(BuildingParameters.from_config([row])).gain_kw_per_c
        assert points.actuator.gain is not None
        assert_allclose(points.actuator.gain, 0.5 / kp, rtol=1e-5)  # the bump test's tuning
        assert points.actuator.controller_power == "meter"  # the paper's: the meter is P
        assert_allclose(points.actuator.max_rate, 1.0 / 60.0)  # 1 degC/min in degC/s
        assert points.actuator.max_rate * kp >= row.ramp_limit  # the fleet limits, not the rate


def test_an_energyplus_building_gets_the_kick_rule() -> None:
    """Its meter is a minute's mean read about 100 s behind: the rule of
    edge_agent/bms/tuning.py on the commissioned row's kick, not the eq. (1) BMS's 10 s."""
    campus = load_campus(COMMISSIONED)
    for row in campus.buildings:
        points = parse_points(tomllib.loads(render_point_list(
            row, ENDPOINTS, 4.0, outdoor_air=True, energyplus=True)))
        params = BuildingParameters.from_config([row])
        kick = eq1_kick_kw_per_c(float(params.kw_per_kelvin[0]),
                                 float(params.time_constant[0]), ENERGYPLUS_METER_PERIOD_S)
        assert points.actuator.gain is not None
        assert points.actuator.controller_power == "reference"  # in cascade
        assert_allclose(points.actuator.gain * kick, 0.25, rtol=1e-4)
        assert_allclose(points.actuator.gain / points.actuator.integral_time,
                        0.5 / (kick * ENERGYPLUS_DEAD_TIME_S), rtol=0.02)


def test_fahrenheit_lists_declare_fahrenheit(campus_config: CampusConfig) -> None:
    row = campus_config.buildings[2]
    points = parse_points(tomllib.loads(render_point_list(row, ENDPOINTS, 4.0, fahrenheit=True)))
    assert points.zone_temperatures[0].units == points.actuator.units == "degF"
    assert_allclose(points.actuator.max_offset, row.comfort_tolerance)  # 1.8 degF = 1 degC


def test_example_is_a_valid_template() -> None:
    points = load_points(DEPLOY / "points" / "example.toml")
    assert points.building == "B3" and points.actuator.priority == 10
    assert points.heartbeat.timeout == 30.0


def test_unknown_meter_transport_is_refused(campus_config: CampusConfig) -> None:
    with pytest.raises(ValueError, match="power_via"):
        render_point_list(campus_config.buildings[0], ENDPOINTS, 4.0, power_via="serial")
