"""SimulatedPlant: eq. (1) for one building, its checkpoint and its restart."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from campus_time import at

from edge_agent.config.campus import CampusConfig
from edge_agent.core.thermal import (
    AmbientProfile,
    BuildingParameters,
    TemperatureSensor,
    ThermalPlant,
)
from edge_agent.plant.base import Plant, PlantStateError
from edge_agent.plant.simulated import SimulatedPlant

T16 = at("16:00")


def make(campus_config: CampusConfig, t0: float, state: Path | None) -> SimulatedPlant:
    params = BuildingParameters.from_config(campus_config.buildings).subset([3])
    return SimulatedPlant(params, AmbientProfile.of_campus(campus_config),
                          TemperatureSensor(), t0, state_file=state)


def test_simulated_plant_is_the_thermal_plant(campus_config: CampusConfig) -> None:
    params = BuildingParameters.from_config(campus_config.buildings)
    ambient = AmbientProfile.of_campus(campus_config)
    t0, h = 15 * 3600.0, 5.0
    plant = SimulatedPlant(params.subset([2]), ambient, TemperatureSensor(), t0, seed=1)
    assert isinstance(plant, Plant)
    reference = ThermalPlant.at_setpoint(params, float(ambient(t0)))
    for k in range(50):
        t = t0 + k * h
        ramps = np.full(len(params), -0.5 if k < 30 else 0.4)
        reading = plant.read(t)
        assert reading.power_kw == reference.power[2]
        assert reading.temperature_c == reference.temperature[2]
        plant.command_ramp(float(ramps[2]), t, h)
        reference.step(ramps, ambient(t + 0.5 * h), h)


def test_restart_finds_the_building_as_it_left_it(tmp_path: Path,
                                                  campus_config: CampusConfig) -> None:
    state = tmp_path / "B3.json"
    plant = make(campus_config, T16, state)
    for k in range(20):  # curtail at the ramp limit for 100 s
        plant.read(T16 + 5 * k)
        plant.command_ramp(-1.0, T16 + 5 * k, 5.0)
    left = json.loads(state.read_text())
    assert left["campus_time_s"] == T16 + 100
    assert left["power_kw"] == pytest.approx(plant.plant.power[0])
    assert not (tmp_path / "B3.json.tmp").exists()
    # the agent comes back 60 s later: power held, the room warmed on with it
    reference = make(campus_config, T16, None)
    reference.plant.temperature = plant.plant.temperature.copy()
    reference.plant.power = plant.plant.power.copy()
    reference.time_s = T16 + 100
    restarted = make(campus_config, T16 + 160, state)
    assert restarted.restored_from == left
    reading = restarted.read(T16 + 160)
    expected = reference.read(T16 + 160)
    assert reading.power_kw == left["power_kw"]
    assert reading.temperature_c == pytest.approx(expected.temperature_c, abs=1e-12)
    assert reading.temperature_c > left["temperature_c"]  # less cooling than at baseline
    fresh = make(campus_config, T16 + 160, None)  # without a checkpoint: back at baseline
    assert fresh.read(T16 + 160).power_kw - reading.power_kw > 50.0


@pytest.mark.parametrize("content,field", [
    ("{", "cannot read"), ("[1]", "JSON object"),
    ('{"campus_time_s": 1, "temperature_c": "NaN", "power_kw": 1}', "'temperature_c'"),
    ('{"campus_time_s": 1, "temperature_c": 20, "power_kw": -5}', "'power_kw'"),
    ('{"temperature_c": 20, "power_kw": 5}', "'campus_time_s'"),
])
def test_bad_checkpoint_fails_naming_the_field(tmp_path: Path, campus_config: CampusConfig,
                                               content: str, field: str) -> None:
    state = tmp_path / "bad.json"
    state.write_text(content)
    with pytest.raises(PlantStateError, match=field):
        make(campus_config, T16, state)
    assert np.isfinite(make(campus_config, T16, None).read(T16).power_kw)
