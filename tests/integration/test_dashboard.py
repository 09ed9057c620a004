"""The live dashboard never holds up a control loop, with no viewer, or with a viewer killed
and restarted mid-run; two processes make one recording.

Everything is read back with Rerun's own reader (``rerun.chunk.RrdReader``); no part of rerun
is mocked. The viewer of the restart test is the real ``rerun --serve-grpc`` server of the
rerun-sdk wheel, saving what it receives to a file.
"""

from __future__ import annotations

import os
import signal
import socket
import statistics
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from rerun.chunk import RrdReader

from edge_agent.dashboard import schema as d
from edge_agent.dashboard.schema import BuildingSnapshot
from edge_agent.dashboard.stream import DashboardStream
from edge_agent.net.session import port_open
from leader_console.simulation.recording import (
    merge_recordings,
    read_scalar_series,
    rerun_executable,
)

pytestmark = pytest.mark.integration


PERIOD_S = 0.02  # 50 Hz


@pytest.fixture(autouse=True)
def rerun_on(monkeypatch: pytest.MonkeyPatch) -> None:
    """conftest switches Rerun off (RERUN=off) for every other test; these need it on."""
    monkeypatch.delenv("RERUN", raising=False)
    monkeypatch.setenv("RERUN_ANALYTICS", "0")


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "RERUN"}
    env.update(RERUN_ANALYTICS="0", **extra)
    return env


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _snapshot(building: str, k: int, power: float) -> BuildingSnapshot:
    return BuildingSnapshot(
        building=building, campus_time=57600.0 + k, comfort_measured=0.5 + 1e-4 * k,
        comfort_estimate=0.5, temperature=22.0, band_low=21.0, band_high=23.0, power=power,
        baseline=150.0, ramp=0.0, consensus_error=(1e-3, 1e-6), consensus_estimate=(1e-3, 0.0),
        observer_error=(0.0, 1e-6), neighbours_alive={"B0": True})


def _paced_loop(stream: DashboardStream, count: int, building: str = "B1",
                done: Callable[[int], bool] | None = None, limit: int = 0
                ) -> tuple[float, list[float]]:
    """Ticks at 50 Hz, each logging one snapshot: ``count`` of them, or with ``done``, until
    ``done(tick)`` (at most ``limit``). Returns (elapsed s, log() durations s)."""
    durations = []
    start = time.perf_counter()
    deadline = start
    k = 0
    while (k < count) if done is None else (k < limit and not done(k)):
        t = time.perf_counter()
        stream.log(_snapshot(building, k, 100.0 + k))
        durations.append(time.perf_counter() - t)
        deadline += PERIOD_S
        time.sleep(max(0.0, deadline - time.perf_counter()))
        k += 1
    return time.perf_counter() - start, durations


def _assert_kept_rate(elapsed: float, durations: list[float], count: int) -> None:
    nominal = count * PERIOD_S
    assert abs(elapsed - nominal) <= 0.1 * nominal, f"loop took {elapsed:.2f} s, not {nominal} s"
    assert statistics.median(durations) < 1e-3, "log() should only queue"


# (b) -----------------------------------------------------------------------------------------
AGENT_SCRIPT = textwrap.dedent("""
    import sys
    from edge_agent.dashboard.schema import BuildingSnapshot
    from edge_agent.dashboard.stream import DashboardStream
    building, path, rid, base = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
    with DashboardStream("campus_dr", rid, file_path=path) as stream:
        for k in range(50):
            stream.log(BuildingSnapshot(building, 57600.0 + k, 0.5, 0.5, 22.0, 21.0, 23.0,
                                        base + k, base + 50.0, 0.0,
                                        neighbours_alive={"B0": True}))
""")


# (d) -----------------------------------------------------------------------------------------
class Viewer:
    """``rerun --serve-grpc`` on 127.0.0.1, saving what it receives; stopped by its PID."""

    def __init__(self, port: int, save: Path) -> None:
        self.save = save
        self.proc = subprocess.Popen(
            [rerun_executable(), "--serve-grpc", "--bind", "127.0.0.1", "--port", str(port),
             "--save", str(save)], env=_env(RERUN_APP_ONLY="true"), stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)
        deadline = time.monotonic() + 10.0
        while not port_open("127.0.0.1", port):
            assert self.proc.poll() is None and time.monotonic() < deadline, "viewer failed"
            time.sleep(0.05)

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait(5)

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.kill()


@pytest.fixture
def viewers() -> Iterator[list[Viewer]]:
    started: list[Viewer] = []
    yield started
    for viewer in started:
        viewer.stop()


def test_two_processes_one_recording_merged(tmp_path: Path) -> None:
    rid = "campus-run-test"
    files = {b: tmp_path / f"{b}.rrd" for b in ("B1", "B2")}
    procs = [subprocess.Popen([sys.executable, "-c", AGENT_SCRIPT, b, str(p), rid,
                               str(100.0 * (k + 1))], env=_env(), stderr=subprocess.PIPE)
             for k, (b, p) in enumerate(files.items())]
    for proc in procs:
        _, err = proc.communicate(timeout=30)
        assert proc.returncode == 0, err.decode()
    merged = merge_recordings(list(files.values()), tmp_path / "campus.rrd")
    recordings = RrdReader(merged).recordings()
    assert [(r.application_id, r.recording_id) for r in recordings] == [("campus_dr", rid)]
    series = read_scalar_series(merged, recording_id=rid)
    for k, building in enumerate(files):
        times, power = series[d.building_path(building, d.POWER)]
        assert_allclose(times, 57600.0 + np.arange(50))
        assert_allclose(power, 100.0 * (k + 1) + np.arange(50))
        assert d.neighbour_alive_path(building, "B0") in series


# (c) -----------------------------------------------------------------------------------------
@pytest.mark.exclusive  # asserts on wall-clock timing
def test_no_viewer_keeps_the_loop_rate_and_memory_bounded() -> None:
    port = _free_port()
    assert not port_open("127.0.0.1", port)
    stream = DashboardStream(recording_id="no-viewer",
                             grpc_url=f"rerun+http://127.0.0.1:{port}/proxy", capacity=64)
    rss_before = _rss_mb()
    elapsed, durations = _paced_loop(stream, 200)
    _assert_kept_rate(elapsed, durations, 200)
    print(f"loop {elapsed:.3f} s for 4.0 s nominal, log() median "
          f"{1e6 * statistics.median(durations):.0f} µs, max {1e3 * max(durations):.1f} ms")
    for k in range(20_000):  # a long outage, compressed: the queue stays bounded
        stream.log(_snapshot("B1", 200 + k, 1.0))
    stats = stream.stats
    assert stats.queued <= 64
    assert stats.dropped >= 20_200 - 64
    assert stats.connections == 0 and not stats.connected
    assert _rss_mb() - rss_before < 30.0
    started = time.perf_counter()
    stream.close()
    assert time.perf_counter() - started < 1.6


@pytest.mark.exclusive  # asserts on wall-clock timing
def test_viewer_killed_and_restarted_streaming_resumes(tmp_path: Path,
                                                        viewers: list[Viewer]) -> None:
    port = _free_port()
    viewers.append(Viewer(port, tmp_path / "first.rrd"))
    stream = DashboardStream(recording_id="restart",
                             grpc_url=f"rerun+http://127.0.0.1:{port}/proxy",
                             file_path=tmp_path / "agent.rrd")
    kill_at, down_s = 1.5, 1.0  # s after the start; the viewer stays away this long
    tick = [0]  # the loop's current tick, read by the harness
    killed_at_tick: list[int] = []

    def harness() -> None:  # not the control loop: the world around it
        time.sleep(kill_at)
        killed_at_tick.append(tick[0])
        viewers[0].kill()
        time.sleep(down_s)
        viewers.append(Viewer(port, tmp_path / "second.rrd"))

    reconnected_at: list[int] = []

    def done(k: int) -> bool:
        """Run until 1.5 s (75 ticks) after the stream has reconnected to the new viewer."""
        tick[0] = k
        if not reconnected_at and stream.stats.connections >= 2:
            reconnected_at.append(k)
        return bool(reconnected_at) and k >= reconnected_at[0] + 75

    chaos = threading.Thread(target=harness)
    chaos.start()
    elapsed, durations = _paced_loop(stream, 0, done=done, limit=1500)  # at most 30 s
    chaos.join()
    stats = stream.stats
    stream.close()
    count = len(durations)
    assert reconnected_at, f"never reconnected: {stats}"
    _assert_kept_rate(elapsed, durations, count)
    viewers[1].stop()

    entity = d.building_path("B1", d.POWER)
    first_ticks = read_scalar_series(tmp_path / "first.rrd")[entity][0] - 57600.0
    times, power = read_scalar_series(tmp_path / "second.rrd")[entity]
    ticks = times - 57600.0
    print(f"killed at tick {killed_at_tick[0]}, reconnected at tick {reconnected_at[0]}; first "
          f"viewer: ticks 0..{first_ticks.max():.0f}; second viewer: {ticks.min():.0f}.."
          f"{ticks.max():.0f} ({len(ticks)} ticks); {stats}; loop {elapsed:.3f} s for "
          f"{count * PERIOD_S:.2f} s nominal, log() median "
          f"{1e6 * statistics.median(durations):.0f} µs, max {1e3 * max(durations):.1f} ms")
    assert first_ticks.size > 0 and first_ticks.max() <= killed_at_tick[0] + 2
    assert_allclose(power, 100.0 + ticks)
    # nothing logged after the kill is lost: the restarted viewer gets what was queued while it
    # was away and what went to the dead connection since its last good check, then the rest
    assert np.isin(np.arange(killed_at_tick[0] + 2, count), ticks).all()
    # and the agent's own file has every tick, whatever the viewer did
    all_ticks = read_scalar_series(tmp_path / "agent.rrd")[entity][0] - 57600.0
    assert_allclose(all_ticks, np.arange(count))
