"""A real EnergyPlus run of an ASHRAE 90.1 prototype through deploy/energyplus/ (offline).

The small office in Denver on Wednesday 2026-07-15: the trend CLI's CSV (its exact columns,
one row per minute, UTC times), the building holding its own occupied setpoint, and a +2 K
bump 14:00-15:00 local (the building's own setpoint raised in every zone) cutting the power
against the same hour of an unbumped run of the same day.
"""

from __future__ import annotations

import csv
import datetime as dt
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from deploy.energyplus.model_file import RunDays
from deploy.energyplus.runner import RunConfig, Sample
from deploy.energyplus.trends import COLUMNS, Bump, simulate

# EnergyPlus runs flat out on a core (its warm-up and catch-up): beside a campus at 200x it
# made a fifth of the agents' inputs late, and the campus beside it slowed its pacing
pytestmark = [pytest.mark.integration, pytest.mark.exclusive]

DAY = dt.date(2026, 7, 15)
BUMP_START = dt.datetime(2026, 7, 15, 20, 0, tzinfo=dt.UTC).timestamp()  # 14:00 MDT


def _read(path: Path) -> tuple[list[str], list[list[str]]]:
    with path.open() as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def test_trend_cli_and_a_setpoint_bump(tmp_path: Path) -> None:
    out = tmp_path / "trends.csv"
    result = subprocess.run(
        [sys.executable, "-m", "deploy.energyplus.trends", "--model", "office_small",
         "--weather", "denver", "--start", "2026-07-15", "--days", "1",
         "--bump", "2026-07-15T14:00/60min/+2", "--out", str(out),
         "--run-dir", str(tmp_path / "bumped")],
        capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    assert "1440 rows" in result.stderr and "simulated" in result.stderr, result.stderr
    header, rows = _read(out)
    assert tuple(header) == COLUMNS
    assert len(rows) == 1440
    times = [dt.datetime.fromisoformat(r[0].replace("Z", "+00:00")).timestamp() for r in rows]
    assert rows[0][0] == "2026-07-15T07:00:00Z"  # local standard midnight, UTC-7
    assert np.all(np.diff(times) == 60.0)
    bumped = {t: [float(v) for v in r[1:]] for t, r in zip(times, rows, strict=True)}

    own, wall = simulate(RunConfig("office_small", "denver", RunDays(DAY)), [], tmp_path / "own")
    at: dict[float, Sample] = {s.time_s: s for s in own}
    hour = [BUMP_START + 60.0 * k for k in range(60)]
    # unbumped: the occupied setpoints (75 degF; 76 degF in the zones of the prototype's
    # occupancy-sensor setback in this hour) are held
    assert all(23.85 < at[t].cooling_setpoint_c < 24.1 for t in hour)
    assert np.mean([abs(at[t].zone_temperature_c - at[t].cooling_setpoint_c)
                    for t in hour]) < 0.1
    # bumped: the CSV's effective setpoint is +2 K over the hour, the zones follow it
    assert all(bumped[t][1] == pytest.approx(at[t].cooling_setpoint_c + 2.0, abs=0.01)
               for t in hour)
    assert np.mean([bumped[t][0] for t in hour[10:]]) > 25.0
    own_kw = np.mean([at[t + 60.0].facility_power_kw for t in hour])
    bumped_kw = np.mean([bumped[t + 60.0][2] for t in hour])
    assert bumped_kw < own_kw - 1.0, (own_kw, bumped_kw)  # ~12 -> ~10 kW
    # outside the bump the two runs are the same building on the same weather
    before = [BUMP_START - 3600.0 + 60.0 * k for k in range(55)]
    assert np.allclose([bumped[t][2] for t in before],
                       [at[t].facility_power_kw for t in before], atol=0.05)
    assert [bumped[t][3] for t in before] == pytest.approx(
        [at[t].outdoor_air_c for t in before], abs=0.01)
    assert Bump.parse("2026-07-15T14:00/60min/+2", "America/Denver").start_s == BUMP_START
    assert wall < 60.0
