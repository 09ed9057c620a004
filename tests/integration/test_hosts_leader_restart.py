"""A leader that restarts mid-event needs nobody to resend its plan; a console started later
learns the active plan from the leader.

(a) The manager commits Scenario A with ``leader-console start`` (log L1; the console exits
once the leader confirms).  The leader is SIGKILLed at 16:07 and started again at once with the
same command line (no ``--scenario``, no ``resend``): it resumes its accepted plan and
trajectory state from ``--plant-state``'s ``.leader`` checkpoint, and the campus delivers the
commitment within 2 % over the plateau until the revision below.
(c) In the same campus run, a second console with a fresh log L2 (another host's) runs
``status``: it adopts the leader's accepted plan v1 (``dr/<campus>/leader/accepted``) and shows
it; ``revise --to 100kW`` is accepted as v2, the leader follows it; L2's ``history`` shows the
adopted plan, then the revision.
(b) A leader that starts after the console published its plan gets it from the console's
``zenoh.ext`` cache (history, late-joiner detection), published once.
Numbers are printed (``pytest -s``) and reported in docs/failsafe.md.
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from campus_time import CALENDAR, at, hhmm, iso, scenario_schedule
from support import PY, ROOT, RunningCampus, held_record, processes, start_router

from edge_agent.config.campus import CampusConfig
from edge_agent.net.session import free_port
from leader_console.decisions.log import DecisionLog
from leader_console.simulation.records import assemble, read_record

pytestmark = pytest.mark.integration

T16 = at("16:00")
SCENARIO_A = scenario_schedule("A")
# the restart itself takes seconds of wall time (a Python process starting on a loaded 2-core
# VM: 0.5-4 s; under systemd RestartSec=2 s more), which the campus clock multiplies, and the
# followers it isolates meanwhile ramp back to baseline and then ramp in again, so the shortfall
# grows with the square of the outage: at 20x a 4 s restart in a full CI run cost 3.3 % of the
# plateau; at 10x it is 40 campus s without a leader, about 0.6 %
SCALE = 10.0
# the campus window (CI budget): the clock starts 2 min before the event, the leader is killed
# 2 min into the plateau, the late console asks at 16:15 (its revision ramps over the
# default 5 min) and the run ends at 16:23
START_S, KILL_S, LATE_CONSOLE_S, END_S = T16 - 120.0, T16 + 420.0, T16 + 900.0, T16 + 1380.0
PLATEAU_S = T16 + 300.0  # Scenario A's ramp has ended


def merged_leader(tmp: Path, before: str, after: str) -> Path:
    """The leader's record across the restart; the ticks it was down hold its last power (as
    its building did: the plant runs on with its power held, docs/failsafe.md)."""
    second = read_record(tmp / f"{after}.jsonl")
    return held_record(tmp / "B0-merged.jsonl", read_record(tmp / f"{before}.jsonl"),
                       second[0]["tick"], then=second)


def plateau_delivery(paths: dict[str, Path], until_s: float) -> dict[str, float]:
    """Scenario A's plateau from the end of its ramp to ``until_s`` (the revision)."""
    record = assemble(paths)
    reduction = record.reduction(SCENARIO_A.start_s)
    commitment = np.array([SCENARIO_A.level_at(float(t)) for t in record.time])
    plateau = (record.time >= PLATEAU_S) & (record.time < until_s)
    error = reduction[plateau] - commitment[plateau]
    return {"ticks": float(plateau.sum()),
            "mean_delivered_kw": float(reduction[plateau].mean()),
            "mean_gap_pct": 100.0 * abs(float(error.mean())) / SCENARIO_A.peak_kw,
            "rms_error_pct": 100.0 * float(np.sqrt(np.mean(error**2))) / SCENARIO_A.peak_kw}


def console(endpoint: str | None, log: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """``leader-console`` with decision log ``log`` (on the campus's router, if ``endpoint``)."""
    connect = [] if endpoint is None else ["--connect", endpoint]
    return subprocess.run([PY, "-m", "leader_console.cli", *args, "--log", str(log), *connect],
                          capture_output=True, text=True, timeout=60, cwd=ROOT, check=False)


def late_console(endpoint: str, log: Path) -> dict[str, Any]:
    """(c): status, revise and history of a console whose log L2 starts empty."""
    status = console(endpoint, log, "status", "--json")
    assert status.returncode == 0, status.stdout + status.stderr
    revise = console(endpoint, log, "revise", "--to", "100kW", "--yes", "--operator", "late")
    assert revise.returncode == 0, revise.stdout + revise.stderr
    history = console(None, log, "history")
    assert history.returncode == 0, history.stderr
    return {"status": json.loads(status.stdout), "status_note": status.stderr,
            "revise": revise.stdout + revise.stderr, "history": history.stdout}


def check_late_console(late: dict[str, Any], l1: Path, l2: Path, after: list[dict[str, Any]]
                       ) -> float:
    """The late console adopted v1, revised it as v2, the leader follows v2; returns the
    campus time of the revision."""
    committed = DecisionLog(l1).read()[0][-1]  # v1 as the first console committed it
    active = late["status"]["active_plan"]
    assert active is not None and active["plan_version"] == 1, late["status"]
    assert active["schedule"] == committed.schedule.describe(CALENDAR), active
    assert late["status"]["plan_version"] == 1  # the leader's state: it follows v1
    assert f"adopted plan v1 from the leader B0: {committed.schedule.describe(CALENDAR)}" \
        in late["status_note"], late["status_note"]
    assert "adopted" not in late["revise"]  # L2 has v1 now: nothing more to adopt
    assert "plan v2 accepted by B0" in late["revise"], late["revise"]
    decisions, problems = DecisionLog(l2).read()
    assert not problems
    assert [(d.action, d.plan_version, d.acknowledged) for d in decisions] == \
        [("adopt", 1, True), ("revise", 2, None), ("revise", 2, True)], decisions
    adopted, revised = decisions[0], decisions[-1]
    assert adopted.adopted_from == "B0" and adopted.schedule == committed.schedule
    lines = late["history"].splitlines()
    assert len(lines) == 3 and " v1 " in lines[0] and "adopt " in lines[0] \
        and "from the leader B0" in lines[0], late["history"]
    assert " v2 " in lines[2] and "revise" in lines[2] and "by late" in lines[2], lines
    change = next(c for c in revised.schedule.changes if c.level_kw == 100.0)
    # the leader follows v2 (its published state, recorded): 100 kW once the ramp is done
    following = [r for r in after if r["time_s"] >= change.time_s + change.ramp_s]
    assert following and all(r["plan_version"] == 2 and r["commitment_kw"] == 100.0
                             for r in following), following[:3]
    assert all(r["plan_version"] == 1 for r in after if r["time_s"] < revised.campus_time_s)
    return change.time_s


def test_leader_restarted_without_resend_and_a_late_console_adopts_its_plan(
        tmp_path: Path, campus_config: CampusConfig) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    ids = list(campus_config.ids)
    l1, l2 = tmp_path / "decisions-L1.jsonl", tmp_path / "decisions-L2.jsonl"
    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        campus = RunningCampus(procs, campus_config, tmp_path, SCALE, START_S, END_S - START_S,
                               lambda _: ["--connect", endpoint], warmup_s=10.0)
        campus.clock.sleep_until(START_S + 5.0)
        first = console(endpoint, l1, "start", "--scenario", "A", "--yes", "--operator", "test")
        assert first.returncode == 0, first.stdout + first.stderr
        campus.clock.sleep_until(KILL_S)
        procs.children["B0"].kill()
        procs.children["B0"].wait()
        campus.start("B0", "B0-restarted")
        restarted_at = campus.clock.campus_time()
        campus.clock.sleep_until(LATE_CONSOLE_S)
        late = late_console(endpoint, l2)
        campus.wait([*ids[1:], "B0-restarted", "meter"], timeout_s=120.0)
        log = procs.log("B0-restarted")
    after = read_record(tmp_path / "B0-restarted.jsonl")
    assert "leader state resumed: plan v1" in log, log[-3000:]
    resumed = [r for r in after if r["plan_version"] == 1]
    assert resumed and after[0]["plan_version"] == 1 and all(
        r["commitment_kw"] == SCENARIO_A.level_at(r["time_s"]) for r in resumed), \
        "the restarted leader does not follow plan v1"
    revised_s = check_late_console(late, l1, l2, after)
    paths = {b: tmp_path / f"{b}.jsonl" for b in ids} | {
        "B0": merged_leader(tmp_path, "B0", "B0-restarted")}
    result = plateau_delivery(paths, revised_s)
    gap_s = after[0]["time_s"] - read_record(tmp_path / "B0.jsonl")[-1]["time_s"]
    print(f"leader restart: down {gap_s:.0f} campus s (restarted at "
          f"{hhmm(restarted_at)}, {gap_s / SCALE:.1f} s of wall time), first reference ε "
          f"{after[0]['reference'][0]:.4f}; late console revised at {hhmm(revised_s)}",
          result)
    # the energy delivered over the plateau: within 2 % of the commitment (the outage's
    # transient shows in the RMS, printed)
    assert result["mean_gap_pct"] < 2.0, result


CONSOLE = """
import sys, time
from edge_agent.config.campus import load_campus
from edge_agent.net.session import ZenohOptions, open_session, close_session
from edge_agent.core.schedule import CommitmentSchedule
from leader_console.campus.link import CampusLink
from leader_console.campus.publisher import PlanPublisher
import logging
session = open_session(ZenohOptions(connect=[sys.argv[1]]), logging.getLogger("console"))
publisher = PlanPublisher(session, CampusLink(session, load_campus()))
try:
    publisher.publish(1, CommitmentSchedule.model_validate_json(sys.argv[4]), float(sys.argv[2]))
    print("PUBLISHED", flush=True)
    time.sleep(float(sys.argv[3]))
finally:  # an open session keeps the interpreter from exiting
    close_session(session)
"""


def test_late_leader_gets_the_plan_from_the_console_cache(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        console = procs.start("console", [PY, "-c", CONSOLE, endpoint, repr(T16 - 60.0), "40",
                                         SCENARIO_A.model_dump_json()],
                              stdout_pipe=True)
        assert console.stdout is not None and console.stdout.readline() == b"PUBLISHED\n", \
            procs.log("console")
        time.sleep(1.0)  # the plan is published once, before the leader exists
        epoch = time.time() + 4.0
        leader = procs.start("B0", [PY, "-m", "edge_agent.cli.agent", "--building", "B0",
                                    "--connect", endpoint, "--time-scale", "50",
                                    "--epoch", repr(epoch), "--start", iso(T16 - 30.0),
                                    "--duration", "120",
                                    "--record", str(tmp_path / "B0.jsonl")])
        assert leader.wait(60) == 0, procs.log("B0")
    rows: list[dict[str, Any]] = read_record(tmp_path / "B0.jsonl")
    versions = [r["plan_version"] for r in rows]
    print("late leader: plan versions", sorted(set(versions)), "first at tick",
          versions.index(1) if 1 in versions else None)
    assert versions[-1] == 1 and versions.index(1) <= 2, versions  # from its first ticks
    assert rows[-1]["commitment_kw"] == SCENARIO_A.level_at(rows[-1]["time_s"]) > 0
