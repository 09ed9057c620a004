"""The live dashboard of a whole campus: six edge-agent processes (and the campus meter, and a
router) over real zenoh sessions, each writing its own Rerun file; merged, read back with
Rerun's own reader (``rerun.chunk.RrdReader``), and compared with what each agent recorded in its
``--record`` jsonl as the values it used for control. Nothing is mocked.

The second test is the launcher's dashboard path (``deploy/launch.py --serve-web --rrd-dir``):
the web viewer served on loopback while the campus runs, the console's campus series, the merged
``campus.rrd`` at the end, and the viewer stopped with everything else.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import time
import urllib.request
import uuid
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from campus_time import CALENDAR, scenario_schedule
from numpy.testing import assert_allclose
from rerun.chunk import RrdReader
from support import ROOT, WARMUP_S, processes, run_campus, start_router

from edge_agent.config.campus import CampusConfig
from edge_agent.core.modes import DEFAULT_MODE
from edge_agent.core.thermal import AmbientProfile, BuildingParameters
from edge_agent.dashboard import schema as d
from edge_agent.dashboard.stream import DashboardStream
from edge_agent.net.session import free_port
from edge_agent.net.wire import BuildingState, CampusMeter
from leader_console.campus.recorder import CampusRecorder
from leader_console.simulation.recording import merge_recordings, read_scalar_series

pytestmark = pytest.mark.integration

TIME_SCALE = 200.0  # Scenario A: 1320 ticks of 5 s in about 33 s
TIMES_ATOL = 1e-6  # campus s: the recording's timeline is integer nanoseconds


@pytest.fixture(autouse=True)
def rerun_on(monkeypatch: pytest.MonkeyPatch) -> None:
    """conftest switches Rerun off (RERUN=off) for the other tests, and children inherit it."""
    monkeypatch.delenv("RERUN", raising=False)
    monkeypatch.setenv("RERUN_ANALYTICS", "0")


def _rows(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _recording_ids(path: Path) -> set[str]:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*no footer.*")
        return {store.recording_id for store in RrdReader(str(path)).recordings()}


def _series(series: dict[str, tuple[np.ndarray, np.ndarray]], path: str
            ) -> tuple[np.ndarray, np.ndarray]:
    assert path in series, f"{path} missing; have {sorted(series)[:20]}…"
    return series[path]


def test_campus_recording_holds_what_the_agents_used(tmp_path: Path,
                                                     campus_config: CampusConfig) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    rrd_dir = tmp_path / "rrd"
    recording_id = f"test-campus-{uuid.uuid4().hex[:8]}"

    def file_sink(building: str) -> list[str]:
        return ["--rrd", str(rrd_dir / f"{building}.rrd"), "--recording-id", recording_id]

    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        run = run_campus(procs, campus_config, tmp_path, DEFAULT_MODE, TIME_SCALE,
                         connect_for=lambda _: endpoint, agent_args=file_sink)
    ids = campus_config.ids
    merged = merge_recordings([rrd_dir / f"{b}.rrd" for b in ids], tmp_path / "campus.rrd")
    assert _recording_ids(merged) == {recording_id}
    series = read_scalar_series(merged, recording_id=recording_id)
    params = BuildingParameters.from_config(campus_config.buildings)

    for i, building in enumerate(ids):
        rows = _rows(tmp_path / f"{building}.jsonl")
        assert len(rows) == run.summaries[building]["ticks"] == len(run.record.time)
        times = np.array([r["time_s"] for r in rows])

        def check(leaf: str, expected: list[float], building: str = building,
                  times: np.ndarray = times) -> None:
            t, values = _series(series, d.building_path(building, leaf))
            assert_allclose(t, times, rtol=0, atol=TIMES_ATOL, err_msg=f"{building} {leaf}")
            assert_allclose(values, np.array(expected, dtype=float), rtol=1e-12, atol=0,
                            equal_nan=True, err_msg=f"{building} {leaf}")

        # the values the controller used at every tick, at that tick's campus time
        check(d.POWER, [r["power_kw"] for r in rows])
        check(d.COMFORT_MEASURED, [r["comfort_index"] for r in rows])
        check(d.CONSENSUS_ESTIMATE[0], [r["consensus_estimate"][0] for r in rows])
        check(d.CONSENSUS_ESTIMATE[1], [r["consensus_estimate"][1] for r in rows])
        check(d.COMFORT_ESTIMATE, [r["own_state"][0] for r in rows])
        check(d.RAMP, [r["ramp_kw_per_s"] for r in rows])
        check(d.TEMPERATURE, [r["temperature_c"] for r in rows])
        check(d.BASELINE, [r["counterfactual_kw"] for r in rows])
        check(d.BAND_LOW, [params.setpoint[i] - params.tolerance[i]] * len(rows))
        check(d.BAND_HIGH, [params.setpoint[i] + params.tolerance[i]] * len(rows))
        for neighbour in rows[0]["alive"]:
            check(f"{d.NEIGHBOURS}/{neighbour}/alive",
                  [1.0 if r["alive"][neighbour] else 0.0 for r in rows])
        # unknown to a live agent: the true δ and so the observer error
        assert np.isnan(_series(series, d.building_path(building, d.OBSERVER_ERROR[0]))[1]).all()
        # the control went on: the campus did what it does without a dashboard
        assert run.summaries[building]["ticks"] == 1320, run.summaries[building]
    print(f"dashboard campus: wall {run.wall_s:.1f} s; "
          f"{sum(p.stat().st_size for p in rrd_dir.glob('*.rrd')) / 2**20:.1f} MiB of .rrd, "
          f"merged {merged.stat().st_size / 2**20:.1f} MiB")


def _proc_gone(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status")
    try:
        return "zombie" in status.read_text().lower()
    except OSError:
        return True


# exclusive: six agents, the meter, a router, the web viewer and the launcher's console at 200×;
# beside another campus test the console got a complete tick for 41 % of the ticks (2026-12-24;
# the campus series then has a NaN gap there, by design), against more than 90 % alone
@pytest.mark.exclusive
def test_launcher_serves_the_web_viewer_and_leaves_the_campus_recording(
        tmp_path: Path, campus_config: CampusConfig) -> None:
    rrd_dir, record_dir = tmp_path / "rrd", tmp_path / "records"
    env = {k: v for k, v in os.environ.items() if k != "RERUN"}
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)  # --open-viewer without a display: the web viewer
    launcher = subprocess.Popen(
        # 150x (a 33 ms tick): at 300x, beside another campus test, most ticks' campus points
        # were incomplete
        [sys.executable, "-m", "deploy.launch", "--time-scale", "150",
         "--warmup", repr(WARMUP_S), "--progress", "2", "--record-dir", str(record_dir),
         "--rrd-dir", str(rrd_dir), "--open-viewer"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT, env=env)
    lines: list[str] = []
    page_status: int | None = None
    viewer_pid: int | None = None
    watchdog = threading.Timer(120.0, launcher.kill)  # a hung launcher ends the read loop
    watchdog.start()
    try:
        assert launcher.stdout is not None
        for line in launcher.stdout:
            lines.append(line)
            if match := re.search(r"web viewer \(pid (\d+)\)", line):
                viewer_pid = int(match.group(1))
            if match := re.search(r"web viewer: open (http://127\.0\.0\.1:\d+/\S*)", line):
                with urllib.request.urlopen(match.group(1), timeout=5) as response:
                    page_status = response.status
        code = launcher.wait(90)
    finally:
        watchdog.cancel()
        if launcher.poll() is None:
            launcher.kill()
            launcher.wait()
    out = "".join(lines)
    assert code == 0, out
    assert page_status == 200, out  # the web viewer's page, served on loopback
    assert viewer_pid is not None and _proc_gone(viewer_pid), out
    merged = rrd_dir / "campus.rrd"
    assert f"recording: {merged}" in out, out
    assert len(_recording_ids(merged)) == 1
    series = read_scalar_series(merged)

    ids = campus_config.ids
    rows = {b: _rows(record_dir / f"{b}.jsonl") for b in ids}
    for building in ids:
        t, power = _series(series, d.building_path(building, d.POWER))
        assert_allclose(power, [r["power_kw"] for r in rows[building]])
        _series(series, d.building_path(building, d.COMFORT_MEASURED))
    # the console side: one campus point per tick, from the buildings' published states
    # (or the campus meter), at the records' campus times; NaN only where both were lost
    step = campus_config.control.step
    first = min(r["time_s"] for b in ids for r in rows[b][:1])
    last = max(r["time_s"] for b in ids for r in rows[b][-1:])
    grid = first + step * np.arange(round((last - first) / step) + 1)

    def on_grid(building: str, field: str) -> np.ndarray:
        values = np.full(len(grid), np.nan)
        for r in rows[building]:
            values[round((r["time_s"] - first) / step)] = r[field]
        return values

    t, campus_power = _series(series, d.CAMPUS_POWER)
    shown = t >= first - TIMES_ATOL  # tick −1 is the initial state, not in the records
    t, campus_power = t[shown], campus_power[shown]
    index = np.rint((t - first) / step).astype(int)
    assert_allclose(t, grid[index], rtol=0, atol=TIMES_ATOL)
    assert np.all(np.diff(index) == 1), "ticks skipped or repeated"
    # the launcher runs the scenario on the campus's date of today
    launched = scenario_schedule("A", CALENDAR.day_of(first))
    assert t[0] <= launched.start_s and index[-1] == len(grid) - 1, (t[0], index[-1])
    total = np.sum([on_grid(b, "power_kw") for b in ids], axis=0)[index]
    known = ~np.isnan(campus_power) & ~np.isnan(total)  # NaN total: an agent joined late
    assert known.mean() > 0.9, known.mean()
    assert_allclose(campus_power[known], total[known])
    _, commitment = _series(series, d.CAMPUS_COMMITMENT)
    followed = np.isclose(commitment[shown], on_grid(campus_config.leader,
                                                     "commitment_kw")[index])
    assert followed.mean() > 0.9, followed.mean()  # else: the leader's previous state
    params = BuildingParameters.from_config(campus_config.buildings)
    ambient = AmbientProfile.of_campus(campus_config)
    _, baseline = _series(series, d.CAMPUS_BASELINE)
    assert_allclose(baseline[shown],
                    [float(np.sum(params.counterfactual_power(float(ambient(x))))) for x in t])
    print(f"launcher dashboard: {known.mean():.1%} of the campus points known, "
          f"{len(t)} of {len(grid)} ticks shown")
    events = _campus_events(merged)
    assert any(f"at {CALENDAR.format(launched.start_s)}: 0 → 300 kW" in e for e in events), events
    assert any("end of event" in e for e in events), events


def _campus_events(path: Path) -> list[str]:
    texts: list[str] = []
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*no footer.*")
        reader = RrdReader(str(path))
    for chunk in reader.stream():
        if chunk.entity_path.lstrip("/") == d.CAMPUS_EVENTS and not chunk.is_static:
            for value in chunk.to_record_batch().column("TextLog:text").to_pylist():
                texts.extend(value if isinstance(value, list) else [value])
    return texts



def _state(building: str, tick: int, power: float, **extra: Any) -> BuildingState:
    return BuildingState(sender=building, seq=tick + 1, tick=tick,
                         campus_time_s=57000.0 + 5 * tick,
                         wall_time_s=time.time(), comfort_index=0.5, comfort_rate=0.0,
                         input_effect=0.0, temperature_c=24.0, power_kw=power,
                         ramp_kw_per_s=0.0, measured_comfort_index=0.5, **extra)


def test_campus_recorder_logs_exact_totals_or_gaps(tmp_path: Path,
                                                   campus_config: CampusConfig) -> None:
    """Campus power: the sum of a tick's states; with one lost, the campus meter's complete
    reading of that tick; with neither, NaN (a gap, never a guess), also for a tick none of whose
    states arrived."""
    ids, leader = campus_config.ids, campus_config.leader
    path = tmp_path / "console.rrd"
    recorder = CampusRecorder(campus_config, DashboardStream(recording_id="r", file_path=path),
                              scenario_schedule("A"), label="Scenario A: ")
    lost = {(3, ids[1]), (5, ids[2])}  # tick 3: the meter has it; tick 5: nobody has it
    lost |= {(7, building) for building in ids}  # tick 7: every state lost on the way
    recorder.on_meter(CampusMeter(sender="meter", seq=0, tick=3, campus_time_s=57015.0,
                                  wall_time_s=time.time(), power_kw=777.0, buildings=6,
                                  complete=True))
    for tick in range(20):
        for i, building in enumerate(ids):
            if (tick, building) in lost:
                continue
            extra = {"plan_version": 1 if tick >= 10 else -1,
                     "commitment_kw": 0.0} if building == leader else {}
            recorder.on_state(_state(building, tick, 100.0 + i + tick, **extra))
    recorder.close()
    times, power = read_scalar_series(path)[d.CAMPUS_POWER]
    expected = [sum(100.0 + i + tick for i in range(6)) for tick in range(20)]
    expected[3], expected[5], expected[7] = 777.0, np.nan, np.nan
    # ticks 12..19 are complete; the last ones are logged as they complete
    assert_allclose(times, 57000.0 + 5 * np.arange(20), atol=TIMES_ATOL)
    assert_allclose(power, expected, equal_nan=True)
    events = _campus_events(path)
    assert any("follows its local schedule" in e for e in events), events
    assert any("plan v1 followed by the leader" in e for e in events), events
    assert any("lost or late states" in e for e in events), events
