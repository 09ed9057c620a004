"""Issue 20.2: commissioning a building from the trend log of a real EnergyPlus run.

The medium office prototype in Denver for three July days (deploy/energyplus/trends.py), twice
at once: with a commissioning bump test on day 2 (+1 °C for 30 min) and a 1 °C setpoint step
for the hour from 14:00 on day 3, and without either (the twin that says what EnergyPlus would
have drawn).  Fitted on the first two days, the row's predicted power response to the day-3 step
is within 20 % of what EnergyPlus delivers over the hour; the campus file it writes loads and
certifies as the campus it came from does.
"""

from __future__ import annotations

import datetime as dt
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest
from support import ROOT

from deploy.energyplus.sizing import design_cooling_kw
from edge_agent.config.campus import DEFAULT_CAMPUS, load_campus
from leader_console.commission.fit import fit_building
from leader_console.commission.holdout import day_span, holdout_report
from leader_console.commission.trends import read_trends

# EnergyPlus runs flat out on a core (its warm-up and catch-up): beside a campus at 200x it
# made a fifth of the agents' inputs late, and the campus beside it slowed its pacing
pytestmark = [pytest.mark.integration, pytest.mark.exclusive]

DAY3 = dt.date(2026, 7, 15)
BUMPS = ["2026-07-14T14:00/30min/+1", "2026-07-15T14:00/1h/+1"]


def generate(out: Path, bumps: list[str]) -> subprocess.Popen[str]:
    command = [sys.executable, "-m", "deploy.energyplus.trends", "--model", "office_medium",
               "--weather", "denver", "--start", "2026-07-13", "--days", "3", "--out", str(out),
               "--run-dir", str(out.with_suffix(""))]
    for bump in bumps:
        command += ["--bump", bump]
    return subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def denver_campus(directory: Path) -> Path:
    """The paper's campus, on the Denver building's civil clock."""
    text = DEFAULT_CAMPUS.read_text().replace('time_zone = "America/Los_Angeles"',
                                              'time_zone = "America/Denver"')
    path = directory / "campus-denver.toml"
    path.write_text(text)
    return path


def certificate(campus: Path) -> dict[str, bool]:
    done = subprocess.run([sys.executable, "-m", "leader_console.cli", "certify", "--campus",
                           str(campus), "--json"], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode in (0, 1), done.stderr
    return {c["name"]: c["holds"] for c in json.loads(done.stdout)["checks"]}


def test_commissioned_row_predicts_the_step_and_certifies(tmp_path: Path) -> None:
    started = time.monotonic()
    runs = {name: generate(tmp_path / f"{name}.csv", bumps)
            for name, bumps in (("bumped", BUMPS), ("twin", []))}
    for name, run in runs.items():
        _, err = run.communicate(timeout=400)
        assert run.returncode == 0, f"{name}: {err}"
    simulated = time.monotonic() - started
    campus = denver_campus(tmp_path)
    calendar = load_campus(campus).calendar
    trends = read_trends(tmp_path / "bumped.csv")
    twin = read_trends(tmp_path / "twin.csv")
    start, end = day_span(calendar, DAY3)
    fit = fit_building(trends.without(start, end), calendar)
    assert len(fit.bumps) == 1  # day 2's; day 3 is held out
    (step,) = holdout_report(fit, trends, calendar, DAY3, twin).bumps
    assert step.bump.duration_s() == 3600.0
    design = design_cooling_kw(tmp_path / "twin" / "eplusout.eio")
    print(f"EnergyPlus {simulated:.0f} s; step response over the hour: predicted "
          f"{step.predicted_bump_kwh:.2f} kWh, EnergyPlus {step.observed_bump_kwh:.2f} kWh; "
          f"tau {fit.dynamics.time_constant_s / 60:.3g} min, 1/g {1 / fit.dynamics.gain:.3g} "
          f"kW/degC, capacity {fit.dynamics.max_power_kw:.0f} kW (EnergyPlus design cooling "
          f"{design} kW thermal)")
    assert step.observed_bump_kwh > 5.0  # EnergyPlus did respond
    assert abs(step.bump_error) <= 0.20, step

    out = tmp_path / "campus-fitted.toml"
    done = subprocess.run(
        [sys.executable, "-m", "leader_console.cli", "commission", "B3", "--trends",
         str(tmp_path / "bumped.csv"), "--campus", str(campus), "--holdout-day", str(DAY3),
         "--reference-trends", str(tmp_path / "twin.csv"), "--out", str(tmp_path / "b3.toml"),
         "--campus-out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "held-out day 2026-07-15" in done.stdout and "over the bump" in done.stdout
    fitted = load_campus(out).building("B3")
    assert fitted.setpoint == 24.0  # the prototype's occupied cooling setpoint
    assert "FITTED" in (tmp_path / "b3.toml").read_text()
    before, after = certificate(campus), certificate(out)
    assert after == before, (before, after)
