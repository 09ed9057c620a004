"""The campus answers a utility over OpenADR 3: the 3.x test VTN on loopback (real HTTP, OAuth2
tokens that expire every 3 s unannounced) in this process, the VEN (`leader-console ven
--openadr 3`) and the campus (router, meter, six agents) as processes, the manager's
`respond` as a process.

One campus run (hot evening, 100× real time, about a minute and a half), in campus time:

  15:27  the utility publishes E: a DISPATCH_SETPOINT 250 kW below the campus baseline,
         16:00-17:00 in six 10-min intervals, USAGE reported after each, the load shed
         forecast asked as the answer.  The manager answers at once
         `respond E --opt-in --commit 200kW` (respond waits for the VEN's preview)
  16:15  the VTN stops; 16:35 it restarts: the plan is unaffected, the reports made meanwhile
         are sent afterwards

Checks: the preview resolved the setpoint to 250 kW; the VTN heard the answer (200 kW in every
interval); the campus delivered 200 kW within 2 % RMS; the VTN received the six USAGE reports,
each once, each the campus meter's energy over its interval; no report was lost to an expired
token (each expiry met by a 401, a new token and the request repeated) or to the outage; the
VEN logged the outage once each way.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from campus_time import at
from oadr3_vtn import CLIENT_ID, CLIENT_SECRET, TestVtn3, stamp
from support import PY, hot_evening, processes, start_evening_campus, start_router, wait_for

from edge_agent.config.campus import load_campus
from edge_agent.net.session import free_port
from leader_console.decisions.log import DecisionLog
from leader_console.openadr.store import VenStore
from leader_console.planning.counterfactual import CampusCounterfactual
from leader_console.simulation.kpi import commitment_tracking, day_of_baseline
from leader_console.simulation.records import assemble

pytestmark = pytest.mark.integration

SCALE = 100.0
START, END = at("15:25"), at("17:05")
SHED_KW, COMMIT_KW = 250.0, 200.0


def dispatch(clock: Any, baseline_kw: float) -> dict[str, Any]:
    """The utility's event: the setpoint 250 kW below its estimate of the campus baseline."""
    return {"eventName": "evening-peak",
            "intervalPeriod": {"start": stamp(clock.wall_time(at("16:00"))),
                               "duration": f"PT{600 / SCALE:g}S"},
            "payloadDescriptors": [{"objectType": "EVENT_PAYLOAD_DESCRIPTOR",
                                    "payloadType": "DISPATCH_SETPOINT", "units": "KW"}],
            "reportDescriptors": [
                {"payloadType": "USAGE", "readingType": "DIRECT_READ", "units": "KWH",
                 "startInterval": 0, "numIntervals": 1, "frequency": 1, "repeat": -1},
                {"payloadType": "LOAD_SHED_DELTA_AVAILABLE", "readingType": "FORECAST",
                 "historical": False}],
            "intervals": [{"id": k, "payloads": [{"type": "DISPATCH_SETPOINT",
                                                  "values": [round(baseline_kw - SHED_KW, 1)]}]}
                          for k in range(6)]}


def test_a_dispatch_setpoint_committed_below_the_request(tmp_path: Path) -> None:
    campus_file = hot_evening(tmp_path)
    config = load_campus(campus_file)
    baseline_kw = CampusCounterfactual.from_config(config).total_kw(at("16:00"))
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log_path, store_path = tmp_path / "decisions.jsonl", tmp_path / "ven.sqlite"
    secret = tmp_path / "secret"
    secret.write_text(CLIENT_SECRET)
    secret.chmod(0o600)
    zenoh = ["--zenoh-mode", "client", "--connect", endpoint]
    # tokens die after 3 s but are announced for an hour: the VEN learns of each expiry from
    # the VTN's 401 and must fetch a new token and repeat the request, losing nothing
    vtn = TestVtn3(free_port(), token_s=3, announced_s=3600)
    vtn.start()
    program = vtn.add_program("DR-CAMPUS")
    try:
        with processes(tmp_path) as procs:
            start_router(procs, [endpoint])
            procs.start("ven", [
                PY, "-m", "leader_console.cli", "ven", "--openadr", "3", "--vtn-url", vtn.url,
                "--client-id", CLIENT_ID, "--client-secret-file", str(secret),
                "--poll-interval", "0.5s", "--time-scale", repr(SCALE), "--max-backoff", "1s",
                "--log", str(log_path), "--store", str(store_path), "--campus",
                str(campus_file), *zenoh])
            clock = start_evening_campus(procs, tmp_path, campus_file, config.ids, zenoh,
                                         START, END, SCALE)
            clock.sleep_until(at("15:27"))
            event = vtn.add_event(program, **dispatch(clock, baseline_kw))
            try:
                wait_for(lambda: "OAuth2 token 1 " in procs.log("ven"), 30.0, "a token")
                checks = run_event(clock, vtn, event, procs, campus_file, log_path, store_path,
                                   zenoh)
            except AssertionError as exc:
                raise AssertionError(f"{exc}\n--- VEN log ---\n{procs.log('ven')[-4000:]}"
                                     ) from None
            procs.wait_ok(config.ids, 150.0)
            wait_for(lambda: len(vtn.reports_of(event, "USAGE")) >= 6, 20.0, "6 USAGE reports")
            ven_log = procs.log("ven")
    finally:
        vtn.close()
    check_delivery(tmp_path, config.ids, log_path)
    check_reports(vtn, event, store_path, tmp_path, config.ids, checks, clock, ven_log)


def run_event(clock: Any, vtn: TestVtn3, event: str, procs: Any, campus_file: Path,
              log_path: Path, store_path: Path, zenoh: list[str]) -> dict[str, Any]:
    ran = subprocess.run([PY, "-m", "leader_console.cli", "respond", event, "--opt-in",
                          "--commit", f"{COMMIT_KW:g}kW", "--yes", "--log", str(log_path),
                          "--store", str(store_path), "--campus", str(campus_file), *zenoh],
                         capture_output=True, text=True, timeout=90, stdin=subprocess.DEVNULL)
    assert ran.returncode == 0, ran.stdout + ran.stderr
    assert "start" in ran.stdout, ran.stdout
    answer = wait_for(lambda: vtn.reports_of(event, "LOAD_SHED_DELTA_AVAILABLE"), 20.0,
                      "the answer report")
    clock.sleep_until(at("16:15"))
    vtn.stop()
    down = time.time()
    clock.sleep_until(at("16:35"))
    vtn.start()
    return {"answer": answer, "down": down, "up": time.time()}


def check_delivery(tmp_path: Path, ids: list[str], log_path: Path) -> None:
    record = assemble({b: tmp_path / f"{b}.jsonl" for b in ids})
    decisions = [d for d in DecisionLog(log_path).read()[0] if d.acknowledged]
    assert len(decisions) == 1 and decisions[0].action == "start", decisions
    schedule = decisions[0].schedule
    assert schedule.peak_kw == pytest.approx(COMMIT_KW)
    t = record.time
    inside = (t >= START) & (t < at("17:00"))
    baseline = day_of_baseline(t, record.power, record.counterfactual, schedule.start_s)
    reduction = (baseline - record.power).sum(axis=1)
    kpis = commitment_tracking(t[inside], reduction[inside], schedule)
    print(schedule.describe(), kpis)
    assert kpis.rms_error_pct < 2.0, kpis
    plateau = (t >= at("16:10")) & (t < at("17:00"))
    assert np.abs(reduction[plateau] - COMMIT_KW).max() < 10.0


def check_reports(vtn: TestVtn3, event: str, store_path: Path, tmp_path: Path, ids: list[str],
                  checks: dict[str, Any], clock: Any, ven_log: str) -> None:
    store = VenStore(store_path)
    try:
        row = store.event(event)
        assert row is not None and row.status == "opted-in" and row.event is not None
        shed = [i.reduce_kw for i in row.event.intervals]  # the setpoint resolved
        assert all(kw == pytest.approx(SHED_KW, abs=0.5) for kw in shed), shed
        reports = store.reports()
    finally:
        store.close()
    answer = checks["answer"][0][1]["resources"][0]["intervals"]
    assert [i["payloads"] for i in answer] == [[{"type": "LOAD_SHED_DELTA_AVAILABLE",
                                                  "values": [COMMIT_KW]}]] * 6
    usage = vtn.reports_of(event, "USAGE")
    ids_sent = sorted(r["resources"][0]["intervals"][0]["id"] for _, r in usage)
    assert ids_sent == [0, 1, 2, 3, 4, 5], ids_sent  # each once: none lost, none repeated
    assert all(r.state == "sent" for r in reports), [(r.state, r.reason) for r in reports]
    assert vtn.rejected_reports == []
    during = [r for r in reports if checks["down"] < r.created_s < checks["up"]]
    assert len(during) >= 1, "no report was due while the VTN was down"
    assert any(t > checks["up"] for t, _ in usage) and any(t < checks["down"] for t, _ in usage)
    record = assemble({b: tmp_path / f"{b}.jsonl" for b in ids})
    for _, report in usage:  # the meter's energy over the interval, as the agents recorded
        interval = report["resources"][0]["intervals"][0]
        kwh = interval["payloads"][0]["values"][0]
        start = clock.campus_time(_unix(interval))
        inside = (record.time >= start) & (record.time < start + 600.0)
        mean_kw = record.power[inside].sum(axis=1).mean()
        assert kwh / (600.0 / SCALE / 3600.0) == pytest.approx(mean_kw, rel=0.02), (kwh,
                                                                                   mean_kw)
    print(f"tokens granted {vtn.grants}, refused as expired {vtn.expired_401}")
    assert vtn.grants >= 10 and vtn.expired_401 >= 10, (vtn.grants, vtn.expired_401)
    assert ven_log.count("VTN lost") == 1 and ven_log.count("VTN reachable again") == 1, \
        ven_log[-3000:]


def _unix(interval: dict[str, Any]) -> float:
    from datetime import datetime
    return datetime.fromisoformat(interval["intervalPeriod"]["start"].replace(
        "Z", "+00:00")).timestamp()
