"""`leader-console plan` on a 38 °C campus file: refuses 600 kW naming the saturated building,
accepts what the campus can deliver, with the default recovery fitted to what it can draw."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from campus_files import heat_wave_file
from campus_time import scenario_schedule

from edge_agent.config.campus import parse_campus
from leader_console.simulation.kpi import event_kpis
from leader_console.simulation.simulate import Campus, simulate

pytestmark = pytest.mark.integration


def test_plan_cli_at_38_degc(tmp_path: Path) -> None:
    path = heat_wave_file(tmp_path)
    cli = [sys.executable, "-m", "leader_console.cli", "plan", "--campus", str(path),
           "--reduce", "600kW", "--start", "16:00", "--for", "1h"]
    refused = subprocess.run(cli, capture_output=True, text=True, timeout=120)
    assert refused.returncode == 3, refused.stderr
    assert "NOT FEASIBLE" in refused.stdout and "B4" in refused.stdout
    assert "saturated at 38.0 °C" in refused.stdout
    cli[cli.index("600kW")] = "300kW"
    accepted = subprocess.run(cli, capture_output=True, text=True, timeout=120)
    assert accepted.returncode == 0, accepted.stdout + accepted.stderr
    assert "rebound cap" in accepted.stdout


def test_default_recovery_at_38_degc_stays_under_what_the_campus_can_draw(tmp_path: Path
                                                                          ) -> None:
    with heat_wave_file(tmp_path).open("rb") as handle:
        campus = Campus.from_config(parse_campus(tomllib.load(handle)))
    kpis = event_kpis(simulate(campus, scenario_schedule("A")), "A")
    rec = kpis["recovery"]
    assert 20.0 < rec["cap_kw"] < 40.0  # fitted: 95 % of what B0–B2 can draw at 38 °C
    assert rec["rebound_peak_kw"] <= rec["cap_kw"]
    assert abs(rec["time_to_comfort_s"] - rec["predicted_time_to_comfort_s"]) \
        <= 0.1 * rec["predicted_time_to_comfort_s"]
