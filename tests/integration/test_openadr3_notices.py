"""The OpenADR 3 VEN against the 3.x test VTN, without a campus: what reaches the manager and
the VTN when nobody answers.  Real HTTP on loopback both ways (the VEN's requests, the VTN's
webhook notifications), a real SMTP server (aiosmtpd) on loopback, the notify command as a
process, tokens that expire every 8 s (and all revoked once), the VEN as a process.

  t=0   the utility publishes E (a dispatch setpoint, 3 intervals of 2 s from t+10 s,
        USAGE reported after each) and a PRICE event P
  t<2   the notify command has run for E's arrival (the webhook woke the VEN: it polls only
        every 60 s otherwise); a mail reached the SMTP server; P was refused
  t+6   E's deadline is 4 s away, unanswered: the notify command runs again
  t+10  the deadline: no campus clock was ever heard, so no preview: the VEN opts out, told
        to the VTN as a report (RUNNING_OPTED_OUT, 0 kW), and to the manager
  t+17  the three USAGE reports (MISSING: no meter) have reached the VTN, none lost to an
        expired or revoked token, every report the VEN made valid against the specification
"""

from __future__ import annotations

import json
import time
from email import message_from_bytes
from pathlib import Path
from typing import Any

import pytest
from aiosmtpd.controller import Controller
from oadr3_vtn import CLIENT_ID, CLIENT_SECRET, TestVtn3, stamp
from support import PY, processes, wait_for

from edge_agent.net.session import free_port
from leader_console.openadr.store import VenStore

# it asserts on wall-clock delays (a notice within 2 s, a reminder before the deadline)
pytestmark = [pytest.mark.integration, pytest.mark.exclusive]
NOTIFY = """import json, sys, time
document = json.load(sys.stdin)
with open(sys.argv[1], "a") as out:
    out.write(json.dumps({"t": time.time(), **document}) + "\\n")
"""


class Inbox:
    """aiosmtpd's handler: every message the VEN's mail reached the server with."""

    def __init__(self) -> None:
        self.messages: list[tuple[float, Any]] = []

    async def handle_DATA(self, server: Any, session: Any, envelope: Any) -> str:  # noqa: N802
        self.messages.append((time.time(), message_from_bytes(envelope.content)))
        return "250 OK"


def notices(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines()] if path.exists() else []


def setpoint_event(start: float) -> dict[str, Any]:
    return {"eventName": "peak-shave", "intervalPeriod": {"start": stamp(start),
                                                          "duration": "PT2S"},
            "payloadDescriptors": [{"objectType": "EVENT_PAYLOAD_DESCRIPTOR",
                                    "payloadType": "DISPATCH_SETPOINT", "units": "KW"}],
            "reportDescriptors": [{"payloadType": "USAGE", "readingType": "DIRECT_READ",
                                   "units": "KWH", "startInterval": 0, "numIntervals": 1,
                                   "frequency": 1, "repeat": -1},
                                  {"payloadType": "STORAGE_CHARGE_LEVEL"}],
            "intervals": [{"id": k, "payloads": [{"type": "DISPATCH_SETPOINT",
                                                  "values": [900.0]}]} for k in range(3)]}


def test_notices_mail_webhook_and_tokens_without_a_campus(tmp_path: Path) -> None:
    vtn = TestVtn3(free_port(), token_s=8)  # refreshed 6 s after each grant
    inbox = Inbox()
    smtp = Controller(inbox, hostname="127.0.0.1", port=free_port())
    secret = tmp_path / "secret"
    secret.write_text(CLIENT_SECRET + "\n")
    secret.chmod(0o600)
    (tmp_path / "notify.py").write_text(NOTIFY)
    store_path, out = tmp_path / "ven.sqlite", tmp_path / "notices.jsonl"
    hook = free_port()
    vtn.start()
    smtp.start()
    program = vtn.add_program("DR-CAMPUS", payloadDescriptors=[
        {"objectType": "REPORT_PAYLOAD_DESCRIPTOR", "payloadType": "LOAD_SHED_DELTA_AVAILABLE",
         "readingType": "FORECAST", "units": "KW"}])
    try:
        with processes(tmp_path) as procs:
            ven = procs.start("ven", [
                PY, "-m", "leader_console.cli", "ven", "--openadr", "3", "--vtn-url", vtn.url,
                "--client-id", CLIENT_ID, "--client-secret-file", str(secret),
                "--program", "DR-CAMPUS", "--poll-interval", "60s",
                "--webhook-listen", f"127.0.0.1:{hook}",
                "--webhook-url", f"http://127.0.0.1:{hook}/openadr3/notify",
                "--notify", f"{PY} {tmp_path / 'notify.py'} {out}", "--remind-before", "4s",
                "--mail-to", "manager@campus.example", "--smtp", f"127.0.0.1:{smtp.port}",
                "--store", str(store_path), "--log", str(tmp_path / "decisions.jsonl"),
                "--zenoh-mode", "peer", "--max-backoff", "1s"])
            wait_for(lambda: vtn.subscriptions, 30.0, "the VEN's subscription")
            checks = run_utility(vtn, program, out, inbox, store_path, procs)
            ven.terminate()
            assert ven.wait(20) == 0, procs.log("ven")[-3000:]
            ven_log = procs.log("ven")
    finally:
        smtp.stop()
        vtn.close()
    check_after(vtn, checks, store_path, ven_log)


def run_utility(vtn: TestVtn3, program: str, out: Path, inbox: Inbox, store_path: Path,
                procs: Any) -> dict[str, Any]:
    start = time.time() + 10.0
    event = vtn.add_event(program, **setpoint_event(start))
    price = vtn.add_event(program, intervalPeriod={"start": stamp(start), "duration": "PT1H"},
                          intervals=[{"id": 0, "payloads": [{"type": "PRICE",
                                                             "values": [0.31]}]}])
    arrived = wait_for(lambda: [n for n in notices(out) if n["kind"] == "arrived"
                                and n["event_id"] == event], 10.0, "the arrival notice")[0]
    print("arrival notice after", round(arrived["t"] - vtn.created[event], 3), "s")
    assert arrived["t"] - vtn.created[event] < 2.0, procs.log("ven")[-2000:]
    assert arrived["status"] == "previewing" and arrived["deadline_in_s"] > 6
    assert "setpoint 900 kW" in arrived["request"]
    wait_for(lambda: inbox.messages, 10.0, "the mail")
    store = VenStore(store_path)
    try:
        assert store.event(event).display_status(time.time()) == "previewing"  # type: ignore
        refused = wait_for(lambda: store.event(price), 5.0, "the price event stored")
        assert refused.status == "refused" and "no load change" in refused.refused_reason
    finally:
        store.close()
    # every token issued so far is refused from now on; a new event (a price again) makes
    # the VEN poll at once, with the token it holds, younger than its refresh time: a 401
    vtn.revoke_tokens()
    vtn.add_event(program, intervalPeriod={"start": stamp(start), "duration": "PT1H"},
                  intervals=[{"id": 0, "payloads": [{"type": "PRICE", "values": [0.35]}]}])
    reminder = wait_for(lambda: [n for n in notices(out) if n["kind"] == "reminder"], 12.0,
                        "the reminder")[0]
    answered = wait_for(lambda: [n for n in notices(out) if n["kind"] == "answered"], 12.0,
                        "the automatic answer's notice")[0]
    wait_for(lambda: len(vtn.reports_of(event, "USAGE")) >= 3, 20.0, "three USAGE reports")
    return {"event": event, "price": price, "start": start, "reminder": reminder,
            "answered": answered, "arrived": arrived, "mail": inbox.messages}


def check_after(vtn: TestVtn3, checks: dict[str, Any], store_path: Path, ven_log: str) -> None:
    event, start = checks["event"], checks["start"]
    assert start - 4.0 - 0.5 <= checks["reminder"]["t"] < start, checks["reminder"]
    assert checks["answered"]["answer"]["opt_type"] == "optOut"
    assert checks["answered"]["answer"]["who"] == "ven"
    subjects = [m["Subject"] for _, m in checks["mail"]]
    assert f"[ucr-campus] OpenADR event {event} arrived" in subjects, subjects
    assert all(m["To"] == "manager@campus.example" for _, m in checks["mail"])
    # the answer: the program's report payload descriptors name only the load shed, so the
    # answer report carries it, 0 kW in each of the event's intervals (opted out)
    answer = [r for _, r in vtn.reports_of(event, "LOAD_SHED_DELTA_AVAILABLE")]
    assert len(answer) == 1, answer
    intervals = answer[0]["resources"][0]["intervals"]
    assert [i["id"] for i in intervals] == [0, 1, 2]
    assert all(i["payloads"] == [{"type": "LOAD_SHED_DELTA_AVAILABLE", "values": [0.0]}]
               for i in intervals), intervals
    usage = sorted((r["resources"][0]["intervals"][0]["id"], r) for _, r in
                   vtn.reports_of(event, "USAGE"))
    assert [k for k, _ in usage] == [0, 1, 2]
    for _, report in usage:
        values = {p["type"]: p["values"] for p in report["resources"][0]["intervals"][0][
            "payloads"]}
        assert values == {"USAGE": [0.0], "DATA_QUALITY": ["MISSING"]}  # no meter heard
    assert vtn.rejected_reports == []  # every report valid against the specification
    # the first, one after the revocation, at least one before expiry; none used expired
    assert vtn.grants >= 3 and vtn.expired_401 == 0, (vtn.grants, vtn.expired_401)
    # a refused price event, in a program that asks for the load shed: told 0 kW, once
    told = [r for _, r in vtn.reports if r["eventID"] == checks["price"]]
    assert [i["payloads"] for r in told for i in r["resources"][0]["intervals"]] == [
        [{"type": "LOAD_SHED_DELTA_AVAILABLE", "values": [0.0]}]], told
    store = VenStore(store_path)
    try:
        reports = store.reports()
        assert reports and all(r.state == "sent" for r in reports), reports
        kinds = [(n.kind, n.channel, n.outcome) for n in store.notifications()
                 if n.event_id == event]
    finally:
        store.close()
    for kind in ("arrived", "reminder", "answered"):
        for channel in ("log", "command", "mail"):
            assert (kind, channel, "ok") in kinds, kinds
    assert "fetching a new one" in ven_log  # the revoked token was answered with a new one
    assert "STORAGE_CHARGE_LEVEL" in ven_log  # the report it does not offer, said once
    assert vtn.subscriptions == {}  # dropped at exit
