"""The campus answers a utility over OpenADR 2.0b: a real openleadr VTN on loopback (real HTTP)
in this process, the VEN (`leader-console ven`) and the campus (router, meter, six agents) as
processes, the manager's `leader-console respond` as processes.

One campus run (hot evening, 100× real time, about three minutes) serves every check, in
campus time:

  15:16  a malformed event (LOAD_DISPATCH delta +200 kW: consume more): refused, answered
         optOut, nothing started
  15:16  E1 asks 350 kW 16:00-17:00; the manager commits 300 kW (below the request)  → start
  16:05  E2 asks 200 kW 16:30-17:00 while E1 runs (Scenario C)                      → extend
  16:08  the VTN stops; 16:30 it restarts (13 s of wall time):
         the plan is unaffected, reports resume
  17:20  E3 asks 300 kW 17:45-18:45                                                   → start
  17:48  E3 modified: 100 kW from 18:15 (Scenario B); the manager confirms           → revise
  18:25  E4 asks 200 kW 19:00-19:30; opted in; 19:10 the utility cancels it           → stop
  19:12  E5 asks 700 kW: opt-in refused above the ceiling; the manager opts out
  19:20  E6 asks 200 kW 20:00-20:30; nobody answers: the policy opts in at the deadline
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from campus_time import at
from oadr_vtn import TestVtn
from rerun.chunk import RrdReader
from support import PY, hot_evening, processes, start_evening_campus, start_router, wait_for

from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import load_campus
from edge_agent.dashboard import schema as d
from edge_agent.net.session import free_port
from leader_console.decisions.log import DecisionLog
from leader_console.openadr.store import VenStore
from leader_console.simulation.kpi import commitment_tracking, day_of_baseline
from leader_console.simulation.records import assemble

pytestmark = pytest.mark.integration

SCALE = 100.0  # 1 campus minute is 0.6 s: room for a respond process on a busy host
START, END = at("15:15"), at("20:15")
POLICY = """
[policy]
answer = "at-deadline"
margin_kw = 50.0
above_ceiling = "opt-out"
"""


class Utility:
    """The test's side: a VTN speaking in campus times, and the campus clock."""

    def __init__(self, vtn: TestVtn, clock: CampusClock) -> None:
        self.vtn, self.clock = vtn, clock

    def pieces(self, *stages: tuple[str, str, float]) -> list[tuple[float, float, float]]:
        return [(self.clock.wall_time(at(a)),
                 (at(b) - at(a)) / SCALE, payload) for a, b, payload in stages]

    def dispatch(self, event_id: str, *stages: tuple[str, str, float]) -> None:
        self.vtn.add_event(event_id, "LOAD_DISPATCH", "delta",
                           self.pieces(*((a, b, -kw) for a, b, kw in stages)))

    def until(self, text: str) -> None:
        self.clock.sleep_until(at(text))


# exclusive: beside another campus test a console's `status` saw no building state within 20 s
# (2026-12-24), and its check must come within the 13 s before the policy answers E6
@pytest.mark.exclusive
@pytest.mark.filterwarnings("ignore:.*no footer")  # the VEN's live .rrd has no footer
def test_vtn_events_answered_by_manager_and_policy(tmp_path: Path) -> None:
    campus_file = hot_evening(tmp_path)
    config = load_campus(campus_file)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log_path, store_path = tmp_path / "decisions.jsonl", tmp_path / "ven.sqlite"
    (tmp_path / "policy.toml").write_text(POLICY)
    zenoh = ["--zenoh-mode", "client", "--connect", endpoint]
    vtn = TestVtn(free_port())

    def console(*args: str) -> subprocess.CompletedProcess[str]:
        # status waits for the buildings' states: 5 s (its default) is short beside a second
        # campus test on a 2-core machine
        wait = ["--wait", "20"] if args[0] == "status" else []
        return subprocess.run([PY, "-m", "leader_console.cli", *args, *wait, "--log", str(log_path),
                               "--store", str(store_path), "--campus", str(campus_file),
                               *zenoh], capture_output=True, text=True, timeout=60,
                              stdin=subprocess.DEVNULL)

    def pending(event_id: str, mod: int = 0) -> bool:
        store = VenStore(store_path)
        try:
            row = store.event(event_id, mod)
            return row is not None and row.status == "pending" and row.preview is not None
        finally:
            store.close()

    def respond(event_id: str, *args: str, mod: int = 0, code: int = 0
                ) -> subprocess.CompletedProcess[str]:
        wait_for(lambda: pending(event_id, mod), 30.0, f"{event_id} mod {mod} pending")
        ran = console("respond", event_id, *args, "--yes")
        assert ran.returncode == code, ran.stdout + ran.stderr
        return ran

    try:
        vtn.start()
        with processes(tmp_path) as procs:
            start_router(procs, [endpoint])
            procs.start("ven", [PY, "-m", "leader_console.cli", "ven", "--vtn-url", vtn.url,
                                "--ven-name", "campus", "--time-scale", repr(SCALE),
                                "--policy", str(tmp_path / "policy.toml"), "--log",
                                str(log_path), "--store", str(store_path), "--campus",
                                str(campus_file), "--max-backoff", "2s", "--rrd",
                                str(tmp_path / "ven.rrd"),
                                # its answers wait for the leader's state like `status` does
                                "--wait", "20", *zenoh], prefix=["env", "-u", "RERUN"])
            wait_for(lambda: "registered with" in procs.log("ven"), 60.0, "the VEN registered")
            utility = Utility(vtn, start_evening_campus(procs, tmp_path, campus_file,
                                                        config.ids, zenoh, START, END, SCALE))
            utility.until("15:16")
            try:
                checks = run_events(utility, vtn, console, respond, pending)
            except AssertionError as exc:
                raise AssertionError(f"{exc}\n--- VEN log ---\n{procs.log('ven')[-4000:]}"
                                     ) from None
            for building in config.ids:
                assert procs.children[building].wait(150) == 0, procs.log(building)[-2000:]
            ven_log = procs.log("ven")
    finally:
        vtn.close()
    check_delivery(tmp_path, config.ids, log_path)
    check_store_and_log(store_path, log_path, vtn, checks, ven_log)
    texts = [c for c in RrdReader(tmp_path / "ven.rrd").stream()
             if c.entity_path == "/" + d.CAMPUS_EVENTS]  # the dashboard's text events
    assert sum(c.num_rows for c in texts) >= 20


def run_events(utility: Utility, vtn: TestVtn, console: Any, respond: Any, pending: Any
               ) -> dict[str, Any]:
    checks: dict[str, Any] = {}
    vtn.add_event("M", "LOAD_DISPATCH", "delta", utility.pieces(("16:00", "17:00", 200.0)))
    utility.dispatch("E1", ("16:00", "17:00", 350.0))
    assert vtn.answer_to("M") == "optOut"
    respond("E1", "--opt-in", "--commit", "300kW")
    assert vtn.answer_to("E1") == "optIn"

    utility.until("16:05")
    utility.dispatch("E2", ("16:30", "17:00", 200.0))
    ran = respond("E2", "--opt-in")
    assert "extend" in ran.stdout, ran.stdout
    assert vtn.answer_to("E2") == "optIn"

    utility.until("16:08")
    vtn.stop()
    checks["vtn_down_wall"] = time.time()
    status = console("status", "--json")
    assert status.returncode == 0, status.stderr
    assert json.loads(status.stdout)["commitment_kw"] == pytest.approx(300.0)
    utility.until("16:30")
    vtn.start()
    checks["vtn_up_wall"] = time.time()

    utility.until("17:20")
    utility.dispatch("E3", ("17:45", "18:45", 300.0))
    respond("E3", "--opt-in")
    utility.until("17:48")
    vtn.modify_event("E3", utility.pieces(("17:45", "18:15", -300.0),
                                          ("18:15", "18:45", -100.0)))
    ran = respond("E3", "--opt-in", mod=1)
    assert "revise" in ran.stdout, ran.stdout
    assert vtn.answer_to("E3", mod="1") == "optIn"

    utility.until("18:25")
    utility.dispatch("E4", ("19:00", "19:30", 200.0))
    respond("E4", "--opt-in")
    utility.until("19:10")
    vtn.cancel_event("E4")
    assert vtn.answer_to("E4", mod="1") == "optIn"  # the cancellation acknowledged

    utility.until("19:12")
    utility.dispatch("E5", ("19:50", "20:20", 700.0))
    refused = respond("E5", "--opt-in", code=3)
    assert "ceiling" in refused.stderr and "--override-ceiling" in refused.stderr
    respond("E5", "--opt-out")
    assert vtn.answer_to("E5") == "optOut"
    status = console("status")
    assert "E5 mod 0  opted-out" in status.stdout, status.stdout
    utility.until("19:20")
    utility.dispatch("E6", ("20:00", "20:30", 200.0))
    wait_for(lambda: pending("E6"), 30.0, "E6 pending")
    status = console("status")
    assert "E6 mod 0  pending" in status.stdout, status.stdout
    assert vtn.answer_to("E6", timeout_s=30.0) == "optIn"
    checks["e6_answered_campus"] = utility.clock.campus_time()
    return checks


def check_delivery(tmp_path: Path, ids: list[str], log_path: Path) -> None:
    record = assemble({b: tmp_path / f"{b}.jsonl" for b in ids})
    decisions = [d for d in DecisionLog(log_path).read()[0] if d.acknowledged]
    t = record.time

    def plan_at(clock_text: str) -> Any:
        when = at(clock_text)
        return [d for d in decisions if d.campus_time_s <= when][-1].schedule

    # one baseline for the day, adjusted over the 10 min before its first event (as a
    # settlement does): adjusted before E3 instead, it took in the recovery of E1/E2 when E3's
    # plan came while that still ran (a near-constant 21 kW error, under load)
    baseline = day_of_baseline(t, record.power, record.counterfactual, plan_at("17:00").start_s)
    reduction = (baseline - record.power).sum(axis=1)
    for plan_time, window in (("17:00", ("15:15", "17:20")), ("18:40", ("17:20", "18:55"))):
        schedule = plan_at(plan_time)
        inside = (t >= at(window[0])) & (t < at(window[1]))
        kpis = commitment_tracking(t[inside], reduction[inside], schedule)
        print(window, schedule.describe(), kpis)
        assert kpis.rms_error_pct < 2.0, (window, kpis)
        if window[0] == "15:15":  # 300 kW committed of E1's 350, plus E2's 200 (Scenario C)
            stage = (t >= at("16:15")) & (t < at("16:30"))
            assert np.abs(reduction[stage] - 300.0).max() < 10.0
            stage = (t >= at("16:45")) & (t < at("17:00"))
            assert np.abs(reduction[stage] - 500.0).max() < 10.0
        if window[0] == "17:20":  # the modification of E3 took effect (Scenario B)
            stage = (t >= at("18:25")) & (t < at("18:45"))
            assert np.abs(reduction[stage] - 100.0).max() < 5.0
    cancelled = plan_at("19:25")  # cancelled at 19:10: stopped at once (ramped to 0)
    print("after the cancellation", cancelled.describe())
    assert cancelled.changes[-1].level_kw == 0.0
    assert at("19:10") <= cancelled.changes[-1].time_s < at("19:20")
    late = (t >= cancelled.end_s + 60.0) & (t < at("19:45"))
    after = reduction[late]
    print(f"reduction after the cancellation: {after.min():.1f} to {after.max():.1f} kW")
    assert after.max() < 50.0  # the campus stopped shedding (its recovery may draw more)


def check_store_and_log(store_path: Path, log_path: Path, vtn: TestVtn,
                        checks: dict[str, Any], ven_log: str) -> None:
    decisions = DecisionLog(log_path).read()[0]
    by_event = {(d.event_id, d.action, d.operator) for d in decisions if d.acknowledged}
    assert all(d.event_id != "M" for d in decisions)  # the malformed event started nothing
    assert {(e, a) for e, a, _ in by_event} >= {
        ("E1", "start"), ("E2", "extend"), ("E3", "start"), ("E3", "revise"), ("E4", "stop"),
        ("E6", "start")}, by_event
    assert ("E6", "start", "policy") in by_event
    assert not any(d.event_id == "E5" for d in decisions)  # refused, then opted out
    store = VenStore(store_path)
    try:
        rows = {r.event_id: r for r in store.events()}
        assert rows["M"].status == "refused" and "more load" in (rows["M"].refused_reason or "")
        assert rows["E4"].status == "cancelled" and rows["E5"].status == "opted-out"
        e6 = store.response("E6", 0)
        assert e6 is not None and e6.who == "policy" and e6.automatic and e6.sent_s
        e1 = store.response("E1", 0)
        assert e1 is not None and e1.commit_kw == 300.0 and not e1.automatic
        assert all(r.sent_s is not None for r in store.responses())
        reports = store.reports()
    finally:
        store.close()
    down, up = checks["vtn_down_wall"], checks["vtn_up_wall"]
    during = [r for r in reports if down + 1.0 < r.created_s < up - 1.0]
    assert during, "no report was due while the VTN was down"
    assert all(r.state in ("sent", "unsent") for r in during), [r.state for r in during]
    assert all(r.reason for r in during if r.state == "unsent")
    assert any(arrived > up for arrived, _, _ in vtn.reports), "reports did not resume"
    assert any(arrived < down for arrived, _, _ in vtn.reports)
    assert all(0.0 < kw < 1e5 for _, _, kw in vtn.reports), vtn.reports[:5]
    assert ven_log.count("VTN lost") == 1 and ven_log.count("VTN reachable again") == 1, \
        ven_log[-3000:]
