"""The VEN store: a real SQLite file, durable across reopening, read while written."""

from __future__ import annotations

import sqlite3
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pytest

from leader_console.openadr.signals import OadrEvent, RequestInterval
from leader_console.openadr.store import SCHEMA_VERSION, VenStore

T0 = datetime(2026, 7, 1, 23, 0, tzinfo=UTC).timestamp()


def event(mod: int, kw: float = 300.0) -> OadrEvent:
    return OadrEvent(event_id="E1", modification_number=mod, status="far",
                     signal_name="LOAD_DISPATCH", signal_type="delta",
                     intervals=(RequestInterval(start_s=T0, duration_s=3600.0, payload=-kw,
                                                reduce_kw=kw),),
                     start_s=T0, duration_s=3600.0, response_required=True)


def test_events_answers_and_reports_survive_reopening(tmp_path: Path) -> None:
    path = tmp_path / "campus-ven.sqlite"
    store = VenStore(path)
    assert store.record_event("E1", 0, event=event(0), request_id="r0", status="pending",
                              deadline_s=T0)
    assert not store.record_event("E1", 0, event=event(0), request_id="r0", status="pending")
    store.set_preview("E1", 0, {"ceiling_kw": 567.9, "pieces": [[1.0, 2.0, 300.0]]}, "text")
    reader = VenStore(path)  # another process reading while the VEN writes
    assert reader.event("E1") is not None and reader.event("E1").preview["ceiling_kw"] == 567.9
    store.add_response("E1", 0, "optIn", who="alice", automatic=False, reason="manager",
                       commit_kw=250.0, plan_version=3, status="opted-in")
    assert store.record_event("E1", 1, event=event(1, 100.0), request_id="r1",
                              status="pending")
    report = store.add_report("rr1", {"intervals": [["2026-07-01T23:00:00+00:00", "r", 1.0]]})
    store.close()
    reader.close()

    again = VenStore(path)
    latest = again.event("E1")
    assert latest is not None and latest.modification_number == 1 and latest.status == "pending"
    accepted = again.accepted("E1")
    assert accepted is not None and accepted[0].modification_number == 0
    assert accepted[1].commit_kw == 250.0 and accepted[1].who == "alice"
    assert accepted[1].plan_version == 3 and not accepted[1].automatic
    assert [r.id for r in again.responses(unsent_only=True)] == [1]
    again.mark_response(1, 123.0, None)
    assert again.responses(unsent_only=True) == []
    again.mark_report(report, "unsent", "older than 3600 s")
    assert [(r.state, r.reason, r.attempts) for r in again.reports()] == [
        ("unsent", "older than 3600 s", 1)]
    assert latest.display_status(T0 - 1) == "previewing"  # not answerable yet
    again.set_preview("E1", 1, {"pieces": []}, "text")
    assert again.event("E1").display_status(T0 - 1) == "pending"  # type: ignore[union-attr]
    assert accepted[0].display_status(T0 + 10) == "active"
    assert accepted[0].display_status(T0 + 4000) == "completed"
    again.close()
    db = sqlite3.connect(path)
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    assert db.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION == 3


def test_a_newer_modification_supersedes_a_pending_one(tmp_path: Path) -> None:
    store = VenStore(tmp_path / "s.sqlite")
    store.record_event("E1", 0, event=event(0), request_id=None, status="pending")
    store.record_event("E1", 1, event=event(1), request_id=None, status="pending")
    assert [r.status for r in store.events(latest_only=False)] == ["superseded", "pending"]
    assert store.accepted("E1") is None


def test_a_store_of_a_newer_schema_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    VenStore(path).close()
    db = sqlite3.connect(path)
    db.execute("PRAGMA user_version=9")
    db.close()
    with pytest.raises(ValueError, match="schema 9"):
        VenStore(path)
    assert timedelta(0) == timedelta(0)


SCHEMA_1 = """
CREATE TABLE events (
    event_id TEXT NOT NULL, modification_number INTEGER NOT NULL, received_s REAL NOT NULL,
    request_id TEXT, status TEXT NOT NULL, deadline_s REAL, event_json TEXT,
    refused_reason TEXT, preview_json TEXT, preview_text TEXT,
    PRIMARY KEY (event_id, modification_number));
CREATE TABLE responses (
    id INTEGER PRIMARY KEY AUTOINCREMENT, event_id TEXT NOT NULL,
    modification_number INTEGER NOT NULL, opt_type TEXT NOT NULL, commit_kw REAL,
    who TEXT NOT NULL, automatic INTEGER NOT NULL, reason TEXT NOT NULL, plan_version INTEGER,
    decided_s REAL NOT NULL, sent_s REAL, error TEXT);
CREATE TABLE reports (
    id INTEGER PRIMARY KEY AUTOINCREMENT, report_request_id TEXT NOT NULL,
    created_s REAL NOT NULL, payload_json TEXT NOT NULL, state TEXT NOT NULL,
    reason TEXT, attempts INTEGER NOT NULL DEFAULT 0, sent_s REAL);
PRAGMA user_version=1;
"""


def test_a_schema_1_store_is_migrated_and_keeps_its_events(tmp_path: Path) -> None:
    path = tmp_path / "old.sqlite"
    db = sqlite3.connect(path)
    db.executescript(SCHEMA_1)
    db.execute("INSERT INTO events (event_id, modification_number, received_s, status, "
               "event_json) VALUES ('E1', 0, ?, 'pending', ?)", (T0, event(0).model_dump_json()))
    db.commit()
    db.close()
    store = VenStore(path)
    row = store.event("E1")
    assert row is not None and row.event == event(0) and row.source is None
    assert store.record_event("E2", 0, event=event(0), request_id=None, status="pending",
                              source={"event": {"id": "E2"}})
    assert store.event("E2").source == {"event": {"id": "E2"}}  # type: ignore[union-attr]
    store.add_notification("E1", 0, "arrived", "log", "ok")
    assert store.notified("E1", 0, "arrived") and not store.notified("E1", 0, "reminder")
    assert store.set_exclusions([("B3", T0, T0 + 3600, "exams")], lambda: "opt-1") == (1, 0)
    store.close()
    assert sqlite3.connect(path).execute("PRAGMA user_version").fetchone()[0] == 3
    newer = tmp_path / "newer.sqlite"
    sqlite3.connect(newer).execute("PRAGMA user_version=9")
    with pytest.raises(ValueError, match="schema 9"):
        VenStore(newer)


def test_exclusions_are_added_once_and_withdrawn(tmp_path: Path) -> None:
    store = VenStore(tmp_path / "ven.sqlite")
    ids = iter(f"opt-{k}" for k in range(10))
    day = (T0, T0 + 86400.0)
    assert store.set_exclusions([("B3", *day, "exams"), ("B5", *day, "surgery")],
                                lambda: next(ids)) == (2, 0)
    assert store.set_exclusions([("B3", *day, "exams"), ("B5", *day, "surgery")],
                                lambda: next(ids)) == (0, 0)  # the same list: nothing new
    rows = {r.building: r for r in store.availability()}
    assert rows["B3"].opt_id == "opt-0" and rows["B3"].to_create and not rows["B3"].to_cancel
    store.mark_availability("opt-0", created_s=T0 + 5)
    assert store.set_exclusions([("B5", *day, "surgery")], lambda: next(ids)) == (0, 1)
    rows = {r.building: r for r in store.availability()}
    assert not rows["B3"].wanted and rows["B3"].to_cancel and rows["B3"].created_s == T0 + 5
    store.mark_availability("opt-0", cancelled_s=T0 + 9)
    rows = {r.building: r for r in store.availability()}
    assert not rows["B3"].to_cancel and rows["B3"].created_s == T0 + 5  # kept, not overwritten
    store.mark_availability("opt-1", error="refused: OpenADR 452 invalid")
    assert not next(r for r in store.availability() if r.opt_id == "opt-1").to_create
    # excluded again after a withdrawal: a new opt
    assert store.set_exclusions([("B3", *day, "exams")], lambda: next(ids)) == (1, 1)
    assert sorted(r.opt_id for r in store.availability() if r.wanted) == ["opt-2"]
    store.close()


def test_owed_counts_what_the_vtn_has_not_been_told(tmp_path: Path) -> None:
    store = VenStore(tmp_path / "ven.sqlite")
    assert store.owed() == (None, 0, 0)
    store.record_event("E1", 0, event=event(0), request_id=None, status="pending")
    first = store.add_response("E1", 0, "optIn", who="m", automatic=False, reason="r",
                               plan_version=4)
    second = store.add_response("E1", 0, "optIn", who="m", automatic=False, reason="r",
                                plan_version=5)
    refused = store.add_response("E1", 0, "optOut", who="ven", automatic=True, reason="r")
    store.mark_response(first, T0, None)
    store.mark_response(second, None, "unreachable: ClientConnectorError")
    store.mark_response(refused, None, "refused: OpenADR 452")
    store.add_report("R1", {"intervals": []})
    assert store.owed() == (5, 1, 1)
    store.close()
