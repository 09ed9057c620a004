"""Two meshed routers: SIGKILL one mid-event; the campus keeps delivering.

Every process lists both routers; half the buildings (and the meter) start on router-2, half on
router-1, so the mesh carries the campus's traffic all the time.  Router-1 is SIGKILLed at 16:20
of Scenario A: its clients reconnect to router-2, their liveliness tokens come back, and every
building follows again within the session lease (10 s of wall time).  The campus delivers the
commitment within 2 % over the event's plateau (16:05-16:55; the campus runs 15:50-16:55 at
60x, about a minute).  Numbers are printed (``pytest -s``) and reported in
docs/failsafe.md.
"""

from __future__ import annotations

import re
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from campus_time import at, scenario_schedule
from support import RunningCampus, processes, start_routers

from edge_agent.config.campus import CampusConfig
from edge_agent.net.session import free_port
from leader_console.simulation.records import assemble, read_record

pytestmark = pytest.mark.integration

T16 = at("16:00")
SCENARIO_A = scenario_schedule("A")
LEASE_S = 10.0  # zenoh's default transport lease
SCALE = 60.0
KILL_S, END_S = T16 + 1200.0, T16 + 3300.0  # the kill at 16:20; the plateau checked to 16:55


def delivery(record_dir: Path, ids: list[str]) -> dict[str, float]:
    """Campus reduction against Scenario A's commitment over the event's plateau."""
    record = assemble({b: record_dir / f"{b}.jsonl" for b in ids})
    reduction = record.reduction(SCENARIO_A.start_s)
    commitment = np.array([SCENARIO_A.level_at(float(t)) for t in record.time])
    plateau = (record.time >= T16 + 300.0) & (record.time < END_S)
    error = reduction[plateau] - commitment[plateau]
    return {"mean_delivered_kw": float(reduction[plateau].mean()),
            "mean_gap_pct": 100.0 * abs(float(error.mean())) / SCENARIO_A.peak_kw,
            "rms_error_pct": 100.0 * float(np.sqrt(np.mean(error**2))) / SCENARIO_A.peak_kw,
            "max_error_kw": float(np.abs(error).max())}


def back_to_following_s(rows: list[dict[str, Any]], kill_wall: float) -> float:
    """Wall seconds from the kill to the first tick after which the building is no longer
    isolated and hears every in-neighbour again (0 if it never stopped)."""
    disturbed = [r for r in rows if r["update_wall_s"] > kill_wall
                 and (r["isolated"] or not all(r["alive"].values()))]
    if not disturbed:
        return 0.0
    last = disturbed[-1]
    after = [r for r in rows if r["tick"] > last["tick"]]
    assert after, f"building {last['building']} never followed again"
    return float(after[0]["update_wall_s"] - kill_wall)


def failover_ms(log: str, lost_zid: str) -> float | None:
    """The agent's failover time as it logged it (edge_agent/net/router_watch.py), if it lost
    router ``lost_zid``."""
    lost = log.find(f"zenoh: lost router {lost_zid}")
    if lost < 0:
        return None
    found = re.search(r"connected to router \S+, (\d+) ms after losing one", log[lost:])
    assert found, log[lost:lost + 2000]
    return float(found.group(1))


def test_router_killed_mid_event(tmp_path: Path, campus_config: CampusConfig) -> None:
    endpoints = [f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"]
    ids = list(campus_config.ids)
    first = {b: i % 2 for i, b in enumerate(ids)} | {"meter": 1}

    def connect_args(name: str) -> list[str]:
        ordered = endpoints[first[name]:] + endpoints[:first[name]]
        return [arg for e in ordered for arg in ("--connect", e)]

    with processes(tmp_path) as procs:
        zids = start_routers(procs, endpoints)
        campus = RunningCampus(procs, campus_config, tmp_path, SCALE, T16 - 600.0,
                               END_S - (T16 - 600.0), connect_args,
                               agent_args=lambda b: ["--scenario", "A"]
                               if b == campus_config.leader else [])
        campus.clock.sleep_until(KILL_S)
        procs.children["router-1"].kill()
        kill_wall = time.time()
        procs.children["router-1"].wait()
        campus.wait([*ids, "meter"], timeout_s=150.0)
        failovers = {b: failover_ms(procs.log(b), zids["router-1"]) for b in ids}
    result = delivery(tmp_path, ids)
    recovery = {b: back_to_following_s(read_record(tmp_path / f"{b}.jsonl"), kill_wall)
                for b in ids}
    print("router failover", result, "back to following (wall s):", recovery,
          "failover (ms) of the clients of router-1:", failovers)
    # the buildings that started on router-1 lost it and moved to router-2 (else this test
    # proves nothing); the others never lost theirs
    assert all(failovers[b] is not None for b in ids if first[b] == 0), failovers
    assert all(failovers[b] is None for b in ids if first[b] == 1), failovers
    assert max(v for v in failovers.values() if v is not None) < 1e3 * LEASE_S, failovers
    assert max(recovery.values()) < LEASE_S, recovery
    assert result["mean_gap_pct"] < 2.0, result
    assert result["rms_error_pct"] < 2.0, result
