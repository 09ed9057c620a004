"""The EnergyPlus campus of the launcher and the virtual BMS's --physics energyplus arguments,
without running EnergyPlus: the placeholder campus file, the prototype table, the one-line
errors for a bad model or a campus clock outside the simulated days."""

from __future__ import annotations

import pytest

from deploy.energyplus import catalogue
from deploy.energyplus.campus_plant import ENERGYPLUS_CAMPUS, PLANT, PlantError, prototypes_of
from deploy.virtual_bms import device
from edge_agent.config.campus import load_campus

BMS = ["--physics", "energyplus", "--building", "E0", "--bacnet-address", "127.0.0.1/32:1",
       "--device-instance", "1", "--modbus-port", "1"]


def test_the_placeholder_campus_has_a_prototype_for_every_building() -> None:
    campus = load_campus(ENERGYPLUS_CAMPUS)
    models = prototypes_of(campus)
    assert set(models) == set(campus.ids) and len(campus.ids) == 6
    assert all(m in catalogue.PROTOTYPES for m in models.values())
    assert campus.calendar.time_zone == catalogue.weather("denver").time_zone
    assert "estimated" in ENERGYPLUS_CAMPUS.read_text()
    with pytest.raises(PlantError, match="B0"):
        prototypes_of(load_campus())  # the paper's campus: no prototypes behind B0…B5
    assert set(PLANT) == set(campus.ids)


def test_bad_energyplus_arguments_are_one_line_errors(capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    assert device.main([*BMS, "--model", "office_huge"]) == 2
    assert "unknown prototype 'office_huge'" in capsys.readouterr().err
    # the campus clock (15:00 on 2026-07-20) is not on the simulated day
    assert device.main([*BMS, "--date", "2026-07-15", "--time-scale", "60", "--epoch", "0",
                        "--start", "2026-07-20T15:00:00-06:00"]) == 2
    err = capsys.readouterr().err
    assert "outside the simulated days" in err and err.count("\n") == 1
