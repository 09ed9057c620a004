"""OpenADR 2.0b completeness against a real openleadr VTN on loopback (real HTTP), the VEN and
the campus as processes.

1. An accelerated campus (hot evening, 100× real time, campus 15:50–17:00, 42 s of wall time),
   the VEN serving its Prometheus metrics:

     15:51  T1, a test event (testEvent) of 200 kW 16:30–16:45: previewed, acknowledged
            (optIn: the preview is feasible), never committed; `respond` refuses it
            N1, 150 kW 16:55–17:00 with responseRequired "never": the policy opts out at its
            deadline, locally; the VTN hears nothing of it
            C1, LOAD_CONTROL x-loadControlCapacity 0.3 16:25–16:55: an import limit of 30 % of
            the campus's 2650 kW (795 kW), 241.5 kW below the 1036.5 kW baseline; the manager
            opts in and the campus delivers it within 2 % RMS
     then   the VTN stops and restarts: campus_dr_vtn_reachable 1 → 0 → 1 as scraped;
            TELEMETRY_STATUS: every building online, none overridden

2. At real time, B3 behind a virtual BMS (`virtual-bms`, `edge-agent --plant bms --points`)
   and B0 simulated: an operator's override at priority 8 on B3's setpoint makes
   TELEMETRY_STATUS say B3 "manual override" (and B0 not), the release clears it; B1, never
   started, is offline. An exclusion of B3 set through the product API
   (`availability.set_exclusions`) reaches the VTN as an optOut opt on resource B3 with its
   interval, and its withdrawal as the cancellation of that opt.
"""

from __future__ import annotations

import asyncio
import json
import socket
import subprocess
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

import pytest
from bacpypes3.app import Application
from bacpypes3.local.device import DeviceObject
from bacpypes3.local.networkport import NetworkPortObject
from bacpypes3.pdu import Address
from bacpypes3.primitivedata import Null, ObjectIdentifier, Real
from campus_time import at, iso
from oadr_vtn import TestVtn
from support import PY, hot_evening, processes, start_evening_campus, start_router, wait_for

from edge_agent.config.campus import DEFAULT_CAMPUS, load_campus
from edge_agent.net.session import free_port
from leader_console.decisions.log import DecisionLog
from leader_console.openadr.availability import Exclusion, set_exclusions
from leader_console.openadr.outbox import NOT_ASKED
from leader_console.openadr.store import VenStore
from leader_console.simulation.kpi import commitment_tracking, day_of_baseline
from leader_console.simulation.records import assemble

pytestmark = pytest.mark.integration

SCALE = 100.0
START, END = at("15:50"), at("17:00")
POLICY = """
[policy]
answer = "at-deadline"
at_deadline = "opt-out"
"""


def scrape(port: int, name: str, **labels: str) -> float | None:
    """One sample of the VEN's /metrics (None if absent)."""
    text = urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics", timeout=5).read().decode()
    for line in text.splitlines():
        if line.startswith(name + "{") and all(f'{k}="{v}"' in line for k, v in labels.items()):
            return float(line.rsplit(" ", 1)[1])
    return None


def stored(store_path: Path, event_id: str) -> Any:
    store = VenStore(store_path)
    try:
        return store.event(event_id), store.response(event_id, 0)
    finally:
        store.close()


def ven_command(vtn: TestVtn, campus_file: Path, store_path: Path, log_path: Path,
                zenoh: list[str], *extra: str) -> list[str]:
    return [PY, "-m", "leader_console.cli", "ven", "--vtn-url", vtn.url, "--ven-name", "campus",
            "--log", str(log_path), "--store", str(store_path), "--campus", str(campus_file),
            "--max-backoff", "1s", *zenoh, *extra]


def test_test_never_and_load_control_events_and_the_metrics(tmp_path: Path) -> None:
    campus_file = hot_evening(tmp_path)
    config = load_campus(campus_file)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log_path, store_path = tmp_path / "decisions.jsonl", tmp_path / "ven.sqlite"
    (tmp_path / "policy.toml").write_text(POLICY)
    zenoh = ["--zenoh-mode", "client", "--connect", endpoint]
    vtn, metrics = TestVtn(free_port(), status_reports=True), free_port()

    def console(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([PY, "-m", "leader_console.cli", *args, "--log", str(log_path),
                               "--store", str(store_path), "--campus", str(campus_file),
                               *zenoh], capture_output=True, text=True, timeout=60,
                              stdin=subprocess.DEVNULL)

    try:
        vtn.start()
        with processes(tmp_path) as procs:
            start_router(procs, [endpoint])
            procs.start("ven", ven_command(
                vtn, campus_file, store_path, log_path, zenoh, "--time-scale", repr(SCALE),
                "--policy", str(tmp_path / "policy.toml"), "--metrics", str(metrics)))
            wait_for(lambda: "registered with" in procs.log("ven"), 60.0, "the VEN registered")
            clock = start_evening_campus(procs, tmp_path, campus_file, config.ids, zenoh,
                                         START, END, SCALE)

            def pieces(a: str, b: str, payload: float) -> list[tuple[float, float, float]]:
                return [(clock.wall_time(at(a)), (at(b) - at(a)) / SCALE, payload)]

            clock.sleep_until(at("15:51"))
            vtn.add_event("T1", "LOAD_DISPATCH", "delta", pieces("16:30", "16:45", -200.0),
                          test_event=True)
            vtn.add_event("N1", "LOAD_DISPATCH", "delta", pieces("16:55", "17:00", -150.0),
                          response_required="never")
            vtn.add_event("C1", "LOAD_CONTROL", "x-loadControlCapacity",
                          pieces("16:25", "16:55", 0.3))
            try:
                check_events(vtn, console, store_path, procs)
                check_metrics(vtn, metrics, config.name)
            except AssertionError as exc:
                raise AssertionError(f"{exc}\n--- VEN log ---\n{procs.log('ven')[-4000:]}"
                                     ) from None
            procs.wait_ok(config.ids, 120.0)
            time.sleep(1.0)  # N1's deadline (16:55) has passed: the outbox had its rounds
            assert all(eid != "N1" for _, eid, _, _ in vtn.answers), vtn.answers
    finally:
        vtn.close()
    n1, n1_answer = stored(store_path, "N1")
    assert n1.status == "opted-out" and n1_answer.who == "policy"
    assert n1_answer.sent_s is None and n1_answer.error == NOT_ASKED
    decisions = [d for d in DecisionLog(log_path).read()[0] if d.acknowledged]
    assert {d.event_id for d in decisions} == {"C1"}, decisions  # T1, N1: nothing committed
    check_capacity_delivered(tmp_path, config.ids, decisions[-1].schedule)


def check_events(vtn: TestVtn, console: Any, store_path: Path, procs: Any) -> None:
    wait_for(lambda: (stored(store_path, "C1")[0] or None) and
             stored(store_path, "C1")[0].preview, 30.0, "C1 previewed")
    ran = console("respond", "C1", "--opt-in", "--yes")  # first: its deadline is the nearest
    assert ran.returncode == 0 and "start" in ran.stdout, ran.stdout + ran.stderr
    assert vtn.answer_to("C1") == "optIn"
    c1 = stored(store_path, "C1")[0]
    interval = c1.event.intervals[0]
    assert interval.level_kind == "limit" and interval.level_kw == pytest.approx(795.0)
    assert interval.reduce_kw == pytest.approx(241.5, abs=0.5)  # of the 1036.5 kW baseline
    assert vtn.answer_to("T1", timeout_s=30.0) == "optIn"  # acknowledged by the VEN
    t1, t1_answer = stored(store_path, "T1")
    assert t1.status == "test" and t1.event.test_event and t1.preview is not None
    assert t1_answer.who == "ven" and "nothing committed" in t1_answer.reason
    refused = console("respond", "T1", "--opt-in", "--yes")
    assert refused.returncode == 2 and "test event" in refused.stderr, refused.stderr
    status = console("status", "--json")
    events = {e["event_id"]: e for e in json.loads(status.stdout)["openadr_events"]}
    assert events["T1"]["status"] == "test" and events["T1"]["test_event"]
    assert not events["N1"]["response_asked"]
    text = console("status").stdout
    assert "T1 mod 0  test" in text and "TEST event" in text, text
    assert "(the VTN asks no response: none sent)" in text


def check_metrics(vtn: TestVtn, port: int, campus: str) -> None:
    def reachable() -> float | None:
        return scrape(port, "campus_dr_vtn_reachable", campus=campus, process="ven")

    assert wait_for(lambda: reachable() == 1.0, 10.0, "reachable 1")
    assert wait_for(lambda: scrape(port, "campus_dr_openadr_events", status="test") == 1.0,
                    5.0, "one test event in the metrics")
    assert (scrape(port, "campus_dr_plan_version") or -1) >= 1
    for building in ("B0", "B3"):  # the simulated campus: all online, nothing overridden
        wait_for(lambda b=building: vtn.status_of(f"{campus}-{b}-status") == (True, False),
                 10.0, f"{building} online, not overridden")
    contact = scrape(port, "campus_dr_vtn_last_contact_timestamp_seconds") or 0.0
    assert time.time() - contact < 10.0
    vtn.stop()
    wait_for(lambda: reachable() == 0.0, 15.0, "reachable 0 during the outage")
    assert wait_for(lambda: (scrape(port, "campus_dr_openadr_reports_waiting") or 0) >= 1,
                    10.0, "reports waiting during the outage")
    assert (scrape(port, "campus_dr_vtn_failed_requests_total") or 0) >= 1
    vtn.start()
    wait_for(lambda: reachable() == 1.0, 15.0, "reachable 1 again")
    wait_for(lambda: scrape(port, "campus_dr_openadr_reports_waiting") == 0.0, 15.0,
             "the reports of the outage sent")


def check_capacity_delivered(tmp_path: Path, ids: list[str], schedule: Any) -> None:
    record = assemble({b: tmp_path / f"{b}.jsonl" for b in ids})
    t = record.time
    baseline = day_of_baseline(t, record.power, record.counterfactual, schedule.start_s)
    reduction = (baseline - record.power).sum(axis=1)
    inside = (t >= START) & (t < END)
    kpis = commitment_tracking(t[inside], reduction[inside], schedule)
    print(schedule.describe(), kpis)
    assert schedule.peak_kw == pytest.approx(241.5, abs=0.5)
    assert kpis.rms_error_pct < 2.0, kpis
    plateau = (t >= at("16:35")) & (t < at("16:55"))
    assert abs(float(reduction[plateau].mean()) - 241.5) < 5.0


# --- 2. a BMS building at real time -------------------------------------------------------

def ready_line(process: subprocess.Popen[bytes], timeout_s: float) -> str:
    """The first line a process prints on its piped stdout ("" if none within the time)."""
    line: list[bytes] = []
    reader = threading.Thread(target=lambda: line.append(process.stdout.readline()  # type: ignore[union-attr]
                                                         ), daemon=True)
    reader.start()
    reader.join(timeout_s)
    return line[0].decode(errors="replace") if line else ""


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


POINTS = """schema_version = 1
building = "B3"
[bacnet]
address = "127.0.0.1/32:{bms}"
device_instance = 3003
local_address = "127.0.0.1/32:{agent}"
timeout = "1 s"
[modbus]
host = "127.0.0.1"
port = {modbus}
unit_id = 1
timeout = "1 s"
[[zone_temperatures]]
name = "zone-1"
protocol = "bacnet"
object = "analog-input,1"
units = "degC"
weight = 1.0
[power_meter]
name = "main-meter"
protocol = "modbus"
register = 0
register_kind = "input"
data_type = "float32"
word_order = "big"
byte_order = "big"
scale = 1.0
units = "kW"
[actuator]
name = "zone-setpoint"
kind = "setpoint-offset"
protocol = "bacnet"
object = "analog-value,1"
priority = 10
units = "degC"
max_offset = "2 degC"
max_rate = "1 degC/min"
[heartbeat]
name = "dr-heartbeat"
protocol = "bacnet"
object = "analog-value,2"
timeout = "30 s"
"""


def operator_override(bms_port: int, value: float | None) -> None:
    """An operator's workstation writes B3's setpoint at priority 8 (None: releases it)."""
    async def write() -> None:
        device = DeviceObject(objectIdentifier=("device", 9998), objectName="operator",
                              vendorIdentifier=999)
        port = NetworkPortObject(f"127.0.0.1/32:{free_udp_port()}",
                                 objectIdentifier=("network-port", 1), objectName="port")
        app = Application.from_object_list([device, port])
        try:
            await app.write_property(Address(f"127.0.0.1:{bms_port}"),
                                     ObjectIdentifier("analog-value,1"), "present-value",
                                     Null(()) if value is None else Real(value), priority=8)
        finally:
            app.close()
    asyncio.run(write())


def test_status_of_an_overridden_bms_building_and_its_exclusion(tmp_path: Path) -> None:
    config = load_campus(DEFAULT_CAMPUS)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    store_path = tmp_path / "ven.sqlite"
    zenoh = ["--zenoh-mode", "client", "--connect", endpoint]
    bms, agent_port, modbus = free_udp_port(), free_udp_port(), free_port()
    points = tmp_path / "B3.toml"
    points.write_text(POINTS.format(bms=bms, agent=agent_port, modbus=modbus))
    vtn = TestVtn(free_port(), status_reports=True)
    b3 = f"{config.name}-B3-status"
    try:
        vtn.start()
        with processes(tmp_path) as procs:
            start_router(procs, [endpoint])
            # real time, given as its epoch and start: without them the virtual BMS's
            # physics would start from campus instant 0 (1970) and catch up for ever
            now = float(int(time.time()))
            device = procs.start("bms-B3", [
                PY, "-m", "deploy.virtual_bms.device", "--building", "B3", "--bacnet-address",
                f"127.0.0.1/32:{bms}", "--device-instance", "3003", "--modbus-port",
                str(modbus), "--time-scale", "1", "--epoch", repr(now), "--start", iso(now)],
                stdout_pipe=True)
            assert ready_line(device, 30.0).startswith("READY"), procs.log("bms-B3")
            procs.start("B3", [PY, "-m", "edge_agent.cli.agent", "--building", "B3",
                               "--plant", "bms", "--points", str(points), *zenoh])
            procs.start("B0", [PY, "-m", "edge_agent.cli.agent", "--building", "B0", *zenoh])
            procs.start("ven", ven_command(vtn, DEFAULT_CAMPUS, store_path,
                                           tmp_path / "decisions.jsonl", zenoh))
            try:
                check_status_and_exclusion(vtn, procs, bms, b3, store_path, config)
            except AssertionError as exc:
                raise AssertionError(f"{exc}\n--- VEN log ---\n{procs.log('ven')[-3000:]}\n"
                                     f"--- B3 log ---\n{procs.log('B3')[-3000:]}") from None
    finally:
        vtn.close()


def check_status_and_exclusion(vtn: TestVtn, procs: Any, bms: int, b3: str,
                               store_path: Path, config: Any) -> None:
    wait_for(lambda: vtn.status_of(b3) == (True, False), 60.0, "B3 online")
    assert vtn.status_of(f"{config.name}-B1-status") == (False, False)  # never started
    overridden = time.time()
    operator_override(bms, 23.0)
    wait_for(lambda: vtn.status_of(b3, overridden) == (True, True), 30.0,
             "B3 manual override")
    assert vtn.status_of(f"{config.name}-B0-status", overridden) == (True, False)
    released = time.time()
    operator_override(bms, None)
    wait_for(lambda: vtn.status_of(b3, released + 1.0) == (True, False), 30.0,
             "B3's override cleared")
    # the product API item 4 (`exclude`) fills: B3 out of DR for an hour from now
    start = float(int(time.time()) + 600)
    store = VenStore(store_path)
    try:
        added = set_exclusions(store, [Exclusion(building="B3", start_s=start,
                                                 end_s=start + 3600.0, reason="exams")], config)
        assert added == (1, 0)
        with pytest.raises(ValueError, match="B9 not a building"):
            set_exclusions(store, [Exclusion(building="B9", start_s=start, end_s=start + 1)],
                           config)
        created = wait_for(lambda: [p for _, k, p in vtn.opts.received if k == "create"],
                           30.0, "the opt")[0]
        print("oadrCreateOpt as the VTN read it:", created)
        assert created["opt_type"] == "optOut" and created["opt_reason"] == "notParticipating"
        assert created["targets"] == [{"resource_id": "B3"}]
        component = created["vavailability"]["components"]["available"]
        assert component["dtstart"].timestamp() == start
        assert component["duration"].total_seconds() == 3600.0
        assert set_exclusions(store, [], config) == (0, 1)
        cancelled = wait_for(lambda: [p for _, k, p in vtn.opts.received if k == "cancel"],
                             30.0, "the opt's cancellation")[0]
        assert cancelled["opt_id"] == created["opt_id"]
        wait_for(lambda: store.availability()[0].cancelled_s, 10.0, "the cancellation stored")
        rows = store.availability()
        assert len(rows) == 1 and rows[0].created_s and not rows[0].wanted
    finally:
        store.close()
