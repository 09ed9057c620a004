"""Issue 19, independent starts: agents and the meter started one by one, as systemd does.

Six agents and the campus meter start at real time (``--time-scale 1``) with no epoch and no
start argument, seconds apart and in random order, and run for a minute; one follower is
stopped mid-run and started again.  Under the one time law (tick k at UTC k·h) they agree on
tick numbers and instants without any shared argument: each record's tick k is at campus
instant k·h, the processes start each tick within 50 ms of one another, every neighbour's
input is of the previous tick and nothing is stale once all are up, the meter completes every
tick from then on (its Prometheus endpoint, scraped), and the restarted agent is on the same
ticks again from its first state.
"""

from __future__ import annotations

import json
import random
import signal
import socket
import subprocess
import time
import urllib.request
from pathlib import Path
from typing import Any

import pytest
from support import PY, processes, start_router

from edge_agent.config.campus import CampusConfig

pytestmark = [pytest.mark.integration, pytest.mark.exclusive]

STEP_S = 5.0
RUN_S = 60.0
RESTARTED = "B3"


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def records(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def scrape(port: int, name: str) -> float:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=5) as response:
        for line in response.read().decode().splitlines():
            if line.startswith(name + "{") or line.startswith(name + " "):
                return float(line.rsplit(" ", 1)[1])
    raise AssertionError(f"no {name} in the metrics")


def test_agents_started_one_by_one_agree_on_ticks(tmp_path: Path,
                                                  campus_config: CampusConfig) -> None:
    router = f"tcp/127.0.0.1:{free_port()}"
    meter_port = free_port()
    common = ["--insecure", "--zenoh-mode", "client", "--connect", router]
    order = ["meter", *campus_config.ids]
    random.Random(19).shuffle(order)  # a fixed random order: a failure reproduces
    with processes(tmp_path) as procs:
        start_router(procs, [router])
        for name in order:
            if name == "meter":
                procs.start("meter", [PY, "-m", "edge_agent.cli.meter", *common, "--metrics",
                                      str(meter_port)])
            else:
                procs.start(name, [PY, "-m", "edge_agent.cli.agent", "--building", name,
                                   *common, "--duration", repr(RUN_S),
                                   "--record", str(tmp_path / f"{name}.jsonl")])
            time.sleep(random.Random(name).uniform(0.8, 2.5))
        all_up = time.time()  # the last one is starting
        time.sleep(2 * STEP_S)  # ... and has published its first states
        meter_a = meter_counts(meter_port)
        time.sleep(2 * STEP_S)
        meter_b = meter_counts(meter_port)
        healthy = check_status(common)
        procs.children[RESTARTED].send_signal(signal.SIGTERM)
        assert procs.children[RESTARTED].wait(10) == 0
        stopped_at = time.time()
        one_down = check_status(common)
        procs.start(f"{RESTARTED}-again", [
            PY, "-m", "edge_agent.cli.agent", "--building", RESTARTED, *common, "--duration",
            "25", "--record", str(tmp_path / f"{RESTARTED}-again.jsonl")])
        time.sleep(2 * STEP_S)
        rejoined_at = time.time()
        meter_c = meter_counts(meter_port)
        time.sleep(STEP_S)
        meter_d = meter_counts(meter_port)
        procs.wait_ok([b for b in campus_config.ids if b != RESTARTED] + [f"{RESTARTED}-again"],
                      RUN_S + 60)
        procs.children["meter"].send_signal(signal.SIGTERM)  # as systemctl stop does
        procs.wait_ok(["meter"], 10)

    # status --check: all well while all are up (exit 0); B3 stopped: one line, exit 7
    assert healthy.returncode == 0, healthy.stdout + healthy.stderr
    assert healthy.stdout.startswith(f"{campus_config.name}: ok, 6 buildings alive")
    assert one_down.returncode == 7, one_down.stdout + one_down.stderr
    assert f"{campus_config.name}: {RESTARTED}: dead" in one_down.stdout
    assert "no liveliness" in one_down.stdout

    runs = {b: records(tmp_path / f"{b}.jsonl") for b in campus_config.ids}
    again = records(tmp_path / f"{RESTARTED}-again.jsonl")
    every = [r for rows in runs.values() for r in rows] + again
    # one time law: tick k is the campus instant k·h, in real time the wall clock's
    assert all(r["time_s"] == r["tick"] * STEP_S for r in every)
    # each tick starts at its instant (lag_s after it) and publishes within the wait (0.4·h)
    assert all(0.0 <= r["update_wall_s"] - (r["time_s"] + r["lag_s"]) < 0.4 * STEP_S + 0.5
               for r in every)
    starts: dict[int, list[float]] = {}
    for r in every:
        starts.setdefault(r["tick"], []).append(r["time_s"] + r["lag_s"])
    # every tick that five or six of them ran (B3 is away for some)
    spreads = [max(v) - min(v) for v in starts.values() if len(v) >= len(campus_config.ids) - 1]
    assert len(spreads) >= 8
    assert max(spreads) < 0.050, f"tick starts {max(spreads) * 1000:.1f} ms apart"

    # while all are up, every input is of the previous tick and alive (B3's away excepted)
    away = (stopped_at - STEP_S, rejoined_at)
    first_end = min(rows[-1]["time_s"] for rows in [*runs.values(), again])
    for b, rows in runs.items():
        for r in rows:
            if not all_up + 2 * STEP_S <= r["time_s"] < first_end:
                continue
            lags = {s: lag for s, lag in r["neighbour_lag"].items()
                    if not (s == RESTARTED and away[0] <= r["time_s"] <= away[1])}
            assert all(lag == 0 for lag in lags.values()), (b, r["tick"], r["neighbour_lag"])
            assert all(r["alive"][s] for s in lags), (b, r["tick"], r["alive"])
    # the meter: every tick complete while all are up, before and after the restart
    assert meter_b["ticks"] - meter_a["ticks"] >= 1
    assert meter_b["incomplete"] == meter_a["incomplete"]
    assert meter_d["ticks"] - meter_c["ticks"] >= 1
    assert meter_d["incomplete"] == meter_c["incomplete"]
    # the restarted agent is on the same ticks: its neighbours use its state of tick k − 1
    first = again[0]["tick"]
    assert first * STEP_S <= again[0]["time_s"] + again[0]["lag_s"] < (first + 1) * STEP_S
    # ... until its last tick, after which it exits (--duration): there a neighbour may see its
    # token gone already, rightly
    followers = [r for rows in runs.values() for r in rows
                 if RESTARTED in r["neighbour_lag"] and first + 2 <= r["tick"] < again[-1]["tick"]]
    assert followers, "no neighbour of B3 ticked after it was back"
    late = [(r["tick"] - first, r["neighbour_lag"][RESTARTED], r["alive"][RESTARTED])
            for r in followers if r["neighbour_lag"][RESTARTED] != 0 or not r["alive"][RESTARTED]]
    assert not late, f"ticks after the restart with B3 late or not alive: {late}"
    # ... and from its second tick on it has every input of the tick before (its first tick
    # may lack the states its neighbours published before it had subscribed), until the first
    # of its neighbours ends its own --duration (B1, started 4 s after B0, may end before the
    # restarted agent's last tick when the status checks were slow)
    neighbours_end = min(runs[s][-1]["time_s"] for s in again[0]["neighbour_lag"])
    missing = [(r["tick"] - first, r["neighbour_lag"]) for r in again[1:]
               if r["time_s"] <= neighbours_end
               and any(lag != 0 for lag in r["neighbour_lag"].values())]
    assert len(again) >= 3 and again[2]["time_s"] <= neighbours_end, (again, neighbours_end)
    assert not missing, f"the restarted agent's ticks with a late or missing input: {missing}"


def check_status(zenoh: list[str]) -> subprocess.CompletedProcess[str]:
    """``leader-console status --check`` as a monitoring system calls it."""
    return subprocess.run([PY, "-m", "leader_console.cli", "status", "--check", "--wait", "8",
                           *zenoh], capture_output=True, text=True, timeout=60,
                          stdin=subprocess.DEVNULL)


def meter_counts(port: int) -> dict[str, float]:
    return {"ticks": scrape(port, "campus_dr_ticks_total"),
            "incomplete": scrape(port, "campus_dr_meter_incomplete_ticks_total")}
