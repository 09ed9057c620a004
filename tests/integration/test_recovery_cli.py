"""Issue 13's checks through the command line a manager uses."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from edge_agent.config.campus import DEFAULT_CAMPUS

pytestmark = pytest.mark.integration
CLI = [sys.executable, "-m", "leader_console.cli"]


def test_simulate_json_reports_the_recovery_of_scenario_c() -> None:
    run = subprocess.run([*CLI, "simulate", "--scenario", "C", "--json"], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    recovery = json.loads(run.stdout)["recovery"]
    assert {"rebound_peak_kw", "time_to_comfort_s", "comfort_gap_end"} <= set(recovery)
    assert 0.95 * recovery["cap_kw"] <= recovery["rebound_peak_kw"] <= recovery["cap_kw"]
    predicted = recovery["predicted_time_to_comfort_s"]
    assert abs(recovery["time_to_comfort_s"] - predicted) <= 0.1 * predicted


def test_plan_refuses_an_impossible_pair_and_explains() -> None:
    run = subprocess.run([*CLI, "plan", "--scenario", "C", "--rebound-cap", "250kW",
                          "--recover-within", "2h"], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 3
    assert "needs more than the cap of 250 kW" in run.stdout


def test_an_infinite_capacitance_is_refused_naming_the_field(tmp_path: Path) -> None:
    text = DEFAULT_CAMPUS.read_text().replace('thermal_capacitance = "7.5 kWh/degC"',
                                              'thermal_capacitance = "1e999 kWh/degC"')
    assert "1e999" in text
    campus = tmp_path / "campus.toml"
    campus.write_text(text)
    run = subprocess.run([*CLI, "simulate", "--campus", str(campus), "--scenario", "A"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 2
    assert "buildings[3](B3).thermal_capacitance" in run.stderr
    assert "not a finite thermal capacitance" in run.stderr
    assert "Traceback" not in run.stderr
