"""An agent process's life: liveliness, clean stop on SIGTERM/SIGINT, the leader's plan key."""

from __future__ import annotations

import json
import signal
import threading
import time
from pathlib import Path

import pytest
import zenoh
from campus_time import iso, scenario_schedule
from support import PY, processes, start_router

from edge_agent.config.campus import CampusConfig
from edge_agent.net import keys
from edge_agent.net.session import ZenohOptions, close_session, free_port
from edge_agent.net.wire import LeaderPlan

pytestmark = pytest.mark.integration


@pytest.mark.exclusive  # asserts on wall-clock timing
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_agent_stops_within_a_second(tmp_path: Path, campus_config: CampusConfig,
                                     signum: int) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    alive_key = keys.building_alive(campus_config.name, "B4")
    events: list[tuple[str, float]] = []
    seen = threading.Event()

    def on_alive(sample: zenoh.Sample) -> None:
        events.append((str(sample.kind), time.monotonic()))
        seen.set()

    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        session = zenoh.open(ZenohOptions(mode="client", connect=[endpoint]).build())
        try:
            session.liveliness().declare_subscriber(alive_key, on_alive, history=True)
            agent = procs.start("B4", [PY, "-m", "edge_agent.cli.agent", "--building", "B4",
                                       "--connect", endpoint])
            assert seen.wait(20), procs.log("B4")  # real time: one tick every 5 s
            seen.clear()
            time.sleep(0.5)
            sent = time.monotonic()
            agent.send_signal(signum)
            code = agent.wait(5)
            stopped = time.monotonic() - sent
            assert seen.wait(2), "liveliness token still there"
        finally:
            close_session(session)
        log = procs.log("B4")
    assert code == 0, log
    assert stopped < 1.0, (stopped, log)
    assert "SampleKind.DELETE" in events[-1][0] or "DELETE" in events[-1][0], events
    assert "stopped" in log and "summary" in log


def test_leader_follows_the_plan_it_receives(tmp_path: Path, campus_config: CampusConfig
                                             ) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    schedule = scenario_schedule("A")
    scale, start, duration = 100.0, schedule.start_s - 120.0, 900.0
    record = tmp_path / "B0.jsonl"
    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        # the epoch once the router runs: on a loaded machine its start took seconds of the 4
        epoch = time.time() + 4.0
        leader = procs.start("B0", [PY, "-m", "edge_agent.cli.agent", "--building", "B0",
                                    "--mode", "meter", "--connect", endpoint,
                                    "--time-scale", repr(scale), "--epoch", repr(epoch),
                                    "--start", iso(start), "--duration", repr(duration),
                                    "--record", str(record)])
        session = zenoh.open(ZenohOptions(mode="client", connect=[endpoint]).build())
        try:
            time.sleep(max(0.0, epoch - time.time()) + 0.2)  # the leader runs, no plan yet
            for seq in range(3):  # re-published, as a console does; same version once applied
                plan = LeaderPlan(sender="console", seq=seq, tick=0, campus_time_s=start,
                                  wall_time_s=time.time(), plan_version=1, schedule=schedule)
                session.put(keys.leader_plan(campus_config.name), plan.encode())
                time.sleep(0.05)
            assert leader.wait(30) == 0, procs.log("B0")
        finally:
            close_session(session)
    rows = [json.loads(line) for line in record.read_text().splitlines()]
    assert rows[0]["plan_version"] == -1 and rows[-1]["plan_version"] == 1
    applied = [r for r in rows if r["plan_version"] == 1]
    assert applied[0]["time_s"] < schedule.start_s  # received before the event started
    for r in applied:
        assert r["commitment_kw"] == pytest.approx(float(schedule.level(r["time_s"])))
    assert rows[-1]["commitment_kw"] == 300.0
    assert "plan v1 from console" in procs.log("B0")
