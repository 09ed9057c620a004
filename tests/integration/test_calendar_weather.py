"""Issue 19, weather: ``plan``'s ceiling follows the hotter air, from a forecast or a point.

The day is 4 °C hotter than the campus file's profile.  The reference is the ceiling that
``plan`` prints for a campus file whose profile is 4 °C hotter.  ``plan`` on the usual campus
file gives that same ceiling:

- with ``--weather`` a forecast file reading 4 °C hotter (CSV, and EPW as building simulation
  tools write it: hourly, standard time, the hour ending);
- with ``--live`` and a building whose outdoor-air point reads 4 °C hotter: an agent process
  on a trend log (``--replay``, its outdoor air a measurement) publishes it in its state;
  and the leader (also on one) says its feasibility now takes its own outdoor-air point.

Without either it gives the profile's ceiling, which is not that one.
"""

from __future__ import annotations

import datetime as dt
import json
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from campus_time import CALENDAR, REFERENCE_DAY, at, iso
from support import PY, ROOT, processes, start_router

from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import DEFAULT_CAMPUS, load_campus
from edge_agent.core.thermal import AmbientProfile
from edge_agent.net.session import free_port

pytestmark = pytest.mark.integration

HOTTER_C = 4.0
REQUEST = ["--reduce", "300kW", "--for", "1h"]
PROFILE = AmbientProfile.of_campus(load_campus())


def plan(*args: str) -> dict[str, Any]:
    done = subprocess.run([PY, "-m", "leader_console.cli", "plan", *REQUEST, "--json", *args],
                          capture_output=True, text=True, timeout=120, cwd=ROOT,
                          stdin=subprocess.DEVNULL)
    assert done.returncode in (0, 3), done.stderr  # 3: not feasible, still a preview
    return dict(json.loads(done.stdout))


def hotter_campus_file(tmp_path: Path) -> Path:
    text = DEFAULT_CAMPUS.read_text()
    for t, c in zip(PROFILE.times, PROFILE.temperatures, strict=True):
        old = f'temperature = "{c:.1f} degC" }}'
        hhmm = f"{int(t // 3600):02d}:{int(t % 3600 // 60):02d}"
        line = f'{{ time = "{hhmm}", {old}'
        assert line in text, line
        text = text.replace(line, f'{{ time = "{hhmm}", temperature = "{c + HOTTER_C:.1f} '
                                  f'degC" }}')
    path = tmp_path / "hotter.toml"
    path.write_text(text)
    return path


def forecast_csv(tmp_path: Path) -> Path:
    path = tmp_path / "forecast.csv"
    hours = [CALENDAR.midnight(REFERENCE_DAY) + 3600.0 * h for h in range(24)]
    path.write_text("time,temperature_c\n" + "".join(
        f"{CALENDAR.iso(t)},{float(PROFILE(t)) + HOTTER_C:.3f}\n" for t in hours))
    return path


def forecast_epw(tmp_path: Path) -> Path:
    """An EPW file of a typical year (rows of mixed years), the reference day's hours."""
    lines = ["LOCATION,Riverside,CA,USA,TMY3,722869,33.95,-117.45,-8.0,250.0",
             "DESIGN CONDITIONS,0", "TYPICAL/EXTREME PERIODS,0", "GROUND TEMPERATURES,0",
             "HOLIDAYS/DAYLIGHT SAVINGS,No,0,0,0", "COMMENTS 1,test", "COMMENTS 2,test",
             "DATA PERIODS,1,1,Data,Sunday, 1/ 1,12/31"]
    standard = dt.timezone(dt.timedelta(hours=-8))
    for hour in range(1, 25):  # the hour ending at hour:00 PST
        end = dt.datetime(2026, 7, 15, tzinfo=standard) + dt.timedelta(hours=hour)
        lines.append(f"{1990 + hour % 7},7,15,{hour},60,?9?9?9,"
                     f"{float(PROFILE(end.timestamp())) + HOTTER_C:.3f},10.0,50,98000")
    path = tmp_path / "riverside.epw"
    path.write_text("\n".join(lines) + "\n")
    return path


def trend_log(tmp_path: Path) -> Path:
    """A building's trend log whose outdoor air is 4 °C above the profile all day."""
    path = tmp_path / "trend.csv"
    rows = "".join(f"{int(t // 3600):02d}:{int(t % 3600 // 60):02d},25.0,150.0,"
                   f"{c + HOTTER_C:.2f}\n" for t, c in zip(PROFILE.times, PROFILE.temperatures,
                                                         strict=True))
    path.write_text("time,temperature_c,power_kw,ambient_c\n" + rows)
    return path


def test_the_ceiling_follows_a_forecast_or_an_outdoor_air_point(tmp_path: Path) -> None:
    start = ["--start", "2026-07-15T16:00"]
    hotter = plan(*start, "--campus", str(hotter_campus_file(tmp_path)))
    usual = plan(*start)
    assert abs(hotter["ceiling_kw"] - usual["ceiling_kw"]) > 5.0, (hotter, usual)
    assert usual["weather"] == "daily profile"
    for forecast in (forecast_csv(tmp_path), forecast_epw(tmp_path)):
        got = plan(*start, "--weather", str(forecast))
        assert got["weather"] == f"forecast {forecast.name}"
        assert got["ceiling_kw"] == pytest.approx(hotter["ceiling_kw"], rel=1e-6), forecast

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        # the epoch once the router runs: on a loaded machine its start took seconds of the 4
        clock = CampusClock(epoch=time.time() + 4.0, origin_s=at("14:00"), time_scale=30.0)
        common = ["--time-scale", "30", "--epoch", repr(clock.epoch), "--start",
                  iso(at("14:00")), "--duration", "3600", "--replay", str(trend_log(tmp_path)),
                  "--zenoh-mode", "client", "--connect", endpoint]
        for building in ("B0", "B3"):
            procs.start(building, [PY, "-m", "edge_agent.cli.agent", "--building", building,
                                   *common])
        clock.sleep_until(at("14:10"))
        live = plan("--start", "16:00", "--live", "--wait", "20", "--zenoh-mode", "client",
                    "--connect", endpoint)
        for building in ("B0", "B3"):
            procs.children[building].send_signal(signal.SIGTERM)
        procs.wait_ok(["B0", "B3"], 20)
        leader_log = procs.log("B0")
    assert live["weather"].startswith("outdoor-air point of B"), live["weather"]
    assert "+4.0 °C on the profile" in live["weather"]
    assert live["ceiling_kw"] == pytest.approx(hotter["ceiling_kw"], rel=1e-6)
    assert "2026-07-15 16:00" in live["schedule"]  # the next 16:00 of the campus's clock
    assert "feasibility weather: outdoor-air point of B0" in leader_log
