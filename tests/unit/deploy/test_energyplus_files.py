"""deploy/energyplus/ without running EnergyPlus: the IDF editor, the run's IDF preparation,
the catalogue, the trend log's format and bumps, the design capacity of an .eio."""

from __future__ import annotations

import datetime as dt
import io
from pathlib import Path

import pytest

from deploy.energyplus import catalogue, idf, model_file, runner, sizing, trends
from deploy.energyplus.model_file import RunDays
from deploy.energyplus.runner import NO_COMMAND, Command, standard_offset_s

SMALL = """! a comment; with, separators
  Version,25.2;
  Zone,
    Core_ZN,                 !- Name
    0;                       !- Direction
  ZoneList, Offices, East_ZN, West_ZN;
  RunPeriod,Old,1,1,,1,31,,Sunday;   ! trailing comment
  ThermostatSetpoint:DualSetpoint, Dual, HTG_SCH, CLG_SCH;
  ThermostatSetpoint:SingleHeating, Heat, HTG_SCH;
  ZoneControl:Thermostat, T1, Core_ZN, Ctl, ThermostatSetpoint:DualSetpoint, Dual;
  ZoneControl:Thermostat, T2, Offices, Ctl, ThermostatSetpoint:DualSetpoint, Dual;
  ZoneControl:Thermostat, T3, Stair, Ctl, ThermostatSetpoint:SingleHeating, Heat;
"""


def test_parse_fields_spans_and_comments() -> None:
    objects = idf.parse(SMALL)
    assert [o.kind for o in objects][:4] == ["Version", "Zone", "ZoneList", "RunPeriod"]
    zone = objects[1]
    assert zone.fields == ("Core_ZN", "0")
    assert SMALL[zone.start:zone.end].startswith("Zone,") and SMALL[zone.end - 1] == ";"
    with pytest.raises(idf.IdfError, match="no closing"):
        idf.parse("Zone, A,\n  0\n")


def test_edit_removes_only_the_named_classes() -> None:
    edited, removed = idf.edit(SMALL, ["runperiod"], [idf.render("Timestep", [("60", "N")])])
    assert removed == 1
    assert "Old" not in edited and "! trailing comment" in edited
    assert SMALL.split("  RunPeriod")[0] in edited  # everything before: byte-identical
    kinds = [o.kind for o in idf.parse(edited)]
    assert "RunPeriod" not in kinds and kinds[-1] == "Timestep"
    assert idf.parse(edited)[-1].fields == ("60",)


def test_thermostats_expand_zone_lists_and_skip_heating_only() -> None:
    found = catalogue.thermostats(SMALL)
    assert [(t.zone, t.cooling_schedule) for t in found] == [
        ("Core_ZN", "CLG_SCH"), ("East_ZN", "CLG_SCH"), ("West_ZN", "CLG_SCH")]
    assert {t.heating_schedule for t in found} == {"HTG_SCH"}  # the dual setpoint's
    with pytest.raises(catalogue.CatalogueError, match="no cooling thermostat"):
        catalogue.thermostats("Zone, A;")


def test_catalogue_resolves_installed_files_and_names_unknowns() -> None:
    assert catalogue.model_path("office_small").name == "ASHRAE901_OfficeSmall_STD2019_Denver.idf"
    assert catalogue.weather_path("denver").suffix == ".epw"
    assert catalogue.weather("las_vegas").time_zone == "America/Los_Angeles"
    with pytest.raises(catalogue.CatalogueError, match="unknown prototype 'office_huge'"):
        catalogue.prototype("office_huge")
    with pytest.raises(catalogue.CatalogueError, match="known: denver"):
        catalogue.weather("atlantis")


def test_prepared_prototype_runs_the_chosen_weekday_at_one_minute() -> None:
    text = catalogue.model_path("office_small").read_text()
    prepared = idf.parse(model_file.prepare_text(text, RunDays(dt.date(2026, 7, 15), 3),
                                                 "America/Denver"))
    original = idf.parse(text)
    runs = idf.of_kind(prepared, "RunPeriod")
    assert len(runs) == 1
    assert runs[0].fields[:8] == ("deploy-energyplus", "7", "15", "", "7", "17", "",
                                  "Wednesday")
    assert idf.of_kind(prepared, "Timestep")[0].fields == ("60",)
    control = idf.of_kind(prepared, "SimulationControl")[0].fields
    assert control[:5] == ("Yes", "Yes", "Yes", "No", "Yes")
    assert idf.of_kind(prepared, "RunPeriodControl:DaylightSavingTime")[0].fields == (
        "3/8", "11/1")
    for kind in ("Output:Variable", "Output:Table:SummaryReports", "Output:SQLite"):
        assert not idf.of_kind(prepared, kind)
    for kind in ("Zone", "ZoneControl:Thermostat", "Schedule:Compact",
                 "EnergyManagementSystem:Program"):
        assert len(idf.of_kind(prepared, kind)) == len(idf.of_kind(original, kind))
    phoenix = model_file.prepare_text(text, RunDays(dt.date(2026, 7, 15)), "America/Phoenix")
    assert not idf.of_kind(idf.parse(phoenix), "RunPeriodControl:DaylightSavingTime")


def test_run_days_and_time_zones() -> None:
    assert model_file.daylight_saving_days(2026, "America/Denver") == (
        dt.date(2026, 3, 8), dt.date(2026, 11, 1))
    assert model_file.daylight_saving_days(2026, "America/Phoenix") is None
    assert standard_offset_s("America/Denver", dt.date(2026, 7, 15)) == -7 * 3600.0
    assert standard_offset_s("America/Denver", dt.date(2026, 1, 15)) == -7 * 3600.0
    with pytest.raises(ValueError, match="New Year"):
        RunDays(dt.date(2026, 12, 31), 2)
    with pytest.raises(ValueError, match="days must be"):
        RunDays(dt.date(2026, 7, 1), 0)


def test_bumps_commands_and_the_csv_format() -> None:
    bump = trends.Bump.parse("2026-07-15T14:00/30min/+1", "America/Denver")
    assert bump.start_s == dt.datetime(2026, 7, 15, 20, tzinfo=dt.UTC).timestamp()
    assert bump.end_s - bump.start_s == 1800.0 and bump.offset_k == 1.0
    second = trends.Bump.parse("2026-07-15T14:15/1h/-0.5", "America/Denver")
    assert trends.command_at([bump, second], bump.start_s - 1) == NO_COMMAND
    assert trends.command_at([bump, second], bump.start_s + 1200) == Command.offset(0.5)
    for bad, why in [("2026-07-15T14:00/30min", "expected"), ("x/30min/+1", "no local"),
                     ("2026-07-15T14:00/30m/+1", "duration"), ("2026-07-15T14:00/1h/9", "-5")]:
        with pytest.raises(ValueError, match=why):
            trends.Bump.parse(bad, "America/Denver")
    with pytest.raises(ValueError, match="not both"):
        Command(absolute_c=25.0, offset_k=1.0)
    assert trends.iso_utc(bump.start_s) == "2026-07-15T20:00:00Z"
    out = io.StringIO()
    assert trends.write_csv([], out) == 0
    assert out.getvalue() == ("time_utc,zone_temperature_c,cooling_setpoint_c,"
                              "facility_power_kw,outdoor_air_c\n")


def test_trend_cli_bad_input_is_a_one_line_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert trends.main(["--bump", "tomorrow"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("trends: --bump 'tomorrow'") and err.count("\n") == 1


def test_design_cooling_of_an_eio(tmp_path: Path) -> None:
    eio = tmp_path / "eplusout.eio"
    eio.write_text(
        " Component Sizing Information, Coil:Cooling:DX:TwoSpeed, A, Design Size High Speed "
        "Gross Rated Total Cooling Capacity [W], 120000.0\n"
        " Component Sizing Information, Coil:Cooling:DX:TwoSpeed, A, Design Size Low Speed "
        "Gross Rated Total Cooling Capacity [W], 40000.0\n"
        " Component Sizing Information, Chiller:Electric:EIR, CH1, Design Size Reference "
        "Capacity [W], 500000.0\n"
        " Component Sizing Information, Coil:Cooling:Water, CW, Design Size Design Coil Load "
        "[W], 450000.0\n")
    assert sizing.design_cooling_kw(eio) == pytest.approx(620.0)
    eio.write_text("nothing\n")
    assert sizing.design_cooling_kw(eio) is None


def test_a_commanded_cooling_setpoint_keeps_the_deadband() -> None:
    """EnergyPlus stops on a cooling setpoint below the heating one: a BMS never writes it."""
    heating = 21.11
    floor = heating + runner.MIN_DEADBAND_C
    assert runner.deadband_kept(20.57, floor) == floor
    assert runner.deadband_kept(25.0, floor) == 25.0
    assert runner.deadband_kept(20.57, None) == 20.57  # a cooling-only zone: as commanded
    assert runner.deadband_kept(None, floor) is None  # no command: the building's own
