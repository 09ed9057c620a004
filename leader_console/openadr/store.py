"""The VEN's durable store: every OpenADR event it received, every answer, every report.

One SQLite file per campus (``<campus>-ven.sqlite`` beside the decision log), WAL mode so that
``leader-console status``/``respond``/``settle`` read and write it while the VEN runs, schema
versioned with ``PRAGMA user_version``. Each write is its own committed transaction, so a
crash loses nothing already acknowledged.

* ``events``: one row per (event id, modification number): the event as validated, when it
  arrived, its response deadline, its status (``pending``, ``opted-in``, ``opted-out``,
  ``refused``, ``cancelled``, ``superseded``), the preview the decision is based on, or why it
  was refused.
* ``responses``: every answer (opt in/out, the kW committed, who: the manager's name,
  ``policy`` or ``ven``; whether automatic; the plan version it became) and whether the VTN
  has been told (``sent_s``) or why not yet (``error``).
* ``reports``: every report the VTN asked for, ``pending`` until sent, ``sent``, or
  ``unsent`` with the reason.
* ``notifications``: every notice given to the manager (an event arrived, its deadline is
  near, the policy answered), by which channel, and what came of it.
* ``availability``: every building excluded from DR for an interval (campus instants), as the
  VTN is told it (2.0b: one ``oadrCreateOpt`` each, ``oadrCancelOpt`` once it is withdrawn):
  wanted or withdrawn, and when the VTN acknowledged each, or why it could not be told.

Statuses of an event: ``pending``, ``opted-in``, ``opted-out``, ``refused``, ``cancelled``,
``cancelled-pending``, ``superseded``, ``test`` (a test event: acknowledged, never committed).

Schema 2 (OpenADR 3) adds the event as the VTN sent it (``source_json``: its interval ids and
report descriptors) and the notifications; schema 3 the availability; an older file is
migrated when opened.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from edge_agent.config.state import state_file
from leader_console.openadr.signals import OadrEvent

SCHEMA_VERSION = 3
_AVAILABILITY = """
CREATE TABLE IF NOT EXISTS availability (
    opt_id TEXT PRIMARY KEY, building TEXT NOT NULL, start_s REAL NOT NULL,
    end_s REAL NOT NULL, reason TEXT NOT NULL, wanted INTEGER NOT NULL, set_s REAL NOT NULL,
    created_s REAL, cancelled_s REAL, error TEXT)"""
_SCHEMA = _AVAILABILITY + """;
CREATE TABLE IF NOT EXISTS events (
    event_id TEXT NOT NULL, modification_number INTEGER NOT NULL, received_s REAL NOT NULL,
    request_id TEXT, status TEXT NOT NULL, deadline_s REAL, event_json TEXT,
    refused_reason TEXT, preview_json TEXT, preview_text TEXT, source_json TEXT,
    PRIMARY KEY (event_id, modification_number));
CREATE TABLE IF NOT EXISTS responses (
    id INTEGER PRIMARY KEY AUTOINCREMENT, event_id TEXT NOT NULL,
    modification_number INTEGER NOT NULL, opt_type TEXT NOT NULL, commit_kw REAL,
    who TEXT NOT NULL, automatic INTEGER NOT NULL, reason TEXT NOT NULL, plan_version INTEGER,
    decided_s REAL NOT NULL, sent_s REAL, error TEXT);
CREATE TABLE IF NOT EXISTS reports (
    id INTEGER PRIMARY KEY AUTOINCREMENT, report_request_id TEXT NOT NULL,
    created_s REAL NOT NULL, payload_json TEXT NOT NULL, state TEXT NOT NULL,
    reason TEXT, attempts INTEGER NOT NULL DEFAULT 0, sent_s REAL);
CREATE TABLE IF NOT EXISTS notifications (
    id INTEGER PRIMARY KEY AUTOINCREMENT, event_id TEXT NOT NULL,
    modification_number INTEGER NOT NULL, kind TEXT NOT NULL, channel TEXT NOT NULL,
    created_s REAL NOT NULL, outcome TEXT NOT NULL, detail TEXT);
"""
_MIGRATIONS = {1: "ALTER TABLE events ADD COLUMN source_json TEXT",  # from version k to k+1
               2: _AVAILABILITY}


@dataclass(frozen=True)
class Response:
    id: int
    event_id: str
    modification_number: int
    opt_type: str  # optIn / optOut
    commit_kw: float | None
    who: str
    automatic: bool
    reason: str
    plan_version: int | None
    decided_s: float
    sent_s: float | None
    error: str | None


@dataclass(frozen=True)
class EventRow:
    event_id: str
    modification_number: int
    received_s: float
    request_id: str | None
    status: str
    deadline_s: float | None
    event: OadrEvent | None  # None if it could not be read at all
    refused_reason: str | None
    preview: dict[str, Any] | None
    preview_text: str | None
    source: dict[str, Any] | None = None  # OpenADR 3: the event as the VTN sent it

    def display_status(self, now_s: float) -> str:
        """``previewing`` for a pending event not yet previewed (it cannot be answered yet);
        ``active``/``completed`` for an opted-in event by the wall clock; else its status."""
        if self.status == "pending" and self.preview is None:
            return "previewing"
        if self.status == "opted-in" and self.event is not None:
            if now_s >= self.event.end_s:
                return "completed"
            if now_s >= self.event.start_s:
                return "active"
        return self.status


@dataclass(frozen=True)
class Availability:
    """One building excluded from DR for [start_s, end_s) (campus instants), and what the VTN
    was told of it."""

    opt_id: str
    building: str
    start_s: float
    end_s: float
    reason: str
    wanted: bool  # False: withdrawn (the VTN is to be told to cancel the opt)
    set_s: float
    created_s: float | None  # the VTN acknowledged the opt
    cancelled_s: float | None  # the VTN acknowledged its cancellation
    error: str | None  # why the VTN could not be told (not retried), None if it can

    @property
    def to_create(self) -> bool:
        return self.wanted and self.created_s is None and self.error is None

    @property
    def to_cancel(self) -> bool:
        return (not self.wanted and self.created_s is not None and self.cancelled_s is None
                and self.error is None)


@dataclass(frozen=True)
class Report:
    id: int
    report_request_id: str
    created_s: float
    payload: dict[str, Any]
    state: str
    reason: str | None
    attempts: int


@dataclass(frozen=True)
class Notification:
    id: int
    event_id: str
    modification_number: int
    kind: str  # arrived / reminder / answered
    channel: str  # command / mail / log
    created_s: float
    outcome: str  # queued / ok / failed
    detail: str | None


class AvailabilityRows:
    """The ``availability`` table of the store (a part of :class:`VenStore`)."""

    _db: sqlite3.Connection

    def set_exclusions(self, wanted: list[tuple[str, float, float, str]],
                       new_id: Callable[[], str]) -> tuple[int, int]:
        """Make ``wanted`` (building, start, end, reason) the exclusions, in one transaction:
        each one not yet stored is added (``new_id()`` its opt id), each stored one no longer
        wanted is withdrawn; (added, withdrawn)."""
        added = withdrawn = 0
        with self._db:
            self._db.execute("BEGIN IMMEDIATE")
            rows = self._db.execute("SELECT opt_id, building, start_s, end_s FROM availability"
                                    " WHERE wanted=1").fetchall()
            current = {(r["building"], r["start_s"], r["end_s"]): r["opt_id"] for r in rows}
            keys = {(b, a, e) for b, a, e, _ in wanted}
            for building, start, end, reason in wanted:
                if (building, start, end) not in current:
                    self._db.execute(
                        "INSERT INTO availability (opt_id, building, start_s, end_s, reason, "
                        "wanted, set_s) VALUES (?,?,?,?,?,1,?)",
                        (new_id(), building, start, end, reason, time.time()))
                    current[(building, start, end)] = ""
                    added += 1
            for key, opt_id in current.items():
                if key not in keys and opt_id:
                    self._db.execute("UPDATE availability SET wanted=0, set_s=? WHERE opt_id=?",
                                     (time.time(), opt_id))
                    withdrawn += 1
        return added, withdrawn

    def availability(self) -> list[Availability]:
        return [Availability(**{**dict(r), "wanted": bool(r["wanted"])}) for r in
                self._db.execute("SELECT * FROM availability ORDER BY set_s, opt_id")]

    def mark_availability(self, opt_id: str, *, created_s: float | None = None,
                          cancelled_s: float | None = None, error: str | None = None) -> None:
        self._db.execute("UPDATE availability SET created_s=COALESCE(?, created_s), "
                         "cancelled_s=COALESCE(?, cancelled_s), error=? WHERE opt_id=?",
                         (created_s, cancelled_s, error, opt_id))


class VenStore(AvailabilityRows):
    def __init__(self, path: Path) -> None:
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)
        self._db = sqlite3.connect(path, timeout=10.0, isolation_level=None,
                                   check_same_thread=False)
        self._db.row_factory = sqlite3.Row
        self._db.execute("PRAGMA journal_mode=WAL")
        version = self._db.execute("PRAGMA user_version").fetchone()[0]
        if version > SCHEMA_VERSION:
            raise ValueError(f"{path}: VEN store schema {version}, this version reads "
                             f"{SCHEMA_VERSION}")
        with self._db:  # one transaction: two processes opening an old file migrate it once
            self._db.execute("BEGIN IMMEDIATE")
            version = self._db.execute("PRAGMA user_version").fetchone()[0]
            for step in range(version, SCHEMA_VERSION) if version else ():
                self._db.execute(_MIGRATIONS[step])  # a new file gets the whole schema below
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    self._db.execute(statement)
            self._db.execute(f"PRAGMA user_version={SCHEMA_VERSION}")

    def close(self) -> None:
        self._db.close()

    # events -----------------------------------------------------------------------------
    def record_event(self, event_id: str, modification_number: int, *, event: OadrEvent | None,
                     request_id: str | None, status: str, deadline_s: float | None = None,
                     refused_reason: str | None = None, received_s: float | None = None,
                     source: dict[str, Any] | None = None) -> bool:
        """Store a modification once; False if it was already there (a repeated delivery).
        Older pending modifications of the same event become ``superseded``."""
        with self._db:
            self._db.execute("BEGIN IMMEDIATE")
            if self._db.execute("SELECT 1 FROM events WHERE event_id=? AND "
                                "modification_number=?", (event_id, modification_number)
                                ).fetchone():
                return False
            self._db.execute(
                "UPDATE events SET status='superseded' WHERE event_id=? AND status='pending' "
                "AND modification_number<?", (event_id, modification_number))
            self._db.execute(
                "INSERT INTO events (event_id, modification_number, received_s, request_id, "
                "status, deadline_s, event_json, refused_reason, source_json) "
                "VALUES (?,?,?,?,?,?,?,?,?)",
                (event_id, modification_number, time.time() if received_s is None else
                 received_s, request_id, status, deadline_s,
                 None if event is None else event.model_dump_json(), refused_reason,
                 None if source is None else json.dumps(source)))
        return True

    def set_event(self, event: OadrEvent) -> None:
        """Replace a stored modification's event (its absolute levels resolved)."""
        self._db.execute("UPDATE events SET event_json=? WHERE event_id=? AND "
                         "modification_number=?", (event.model_dump_json(), event.event_id,
                                                   event.modification_number))

    def set_preview(self, event_id: str, modification_number: int, summary: dict[str, Any],
                    text: str) -> None:
        self._db.execute("UPDATE events SET preview_json=?, preview_text=? WHERE event_id=? "
                         "AND modification_number=?",
                         (json.dumps(summary), text, event_id, modification_number))

    def set_status(self, event_id: str, modification_number: int, status: str) -> None:
        self._db.execute("UPDATE events SET status=? WHERE event_id=? AND "
                         "modification_number=?", (status, event_id, modification_number))

    def _row(self, r: sqlite3.Row) -> EventRow:
        return EventRow(
            event_id=r["event_id"], modification_number=r["modification_number"],
            received_s=r["received_s"], request_id=r["request_id"], status=r["status"],
            deadline_s=r["deadline_s"],
            event=None if r["event_json"] is None else
            OadrEvent.model_validate_json(r["event_json"]),
            refused_reason=r["refused_reason"],
            preview=None if r["preview_json"] is None else json.loads(r["preview_json"]),
            preview_text=r["preview_text"],
            source=None if r["source_json"] is None else json.loads(r["source_json"]))

    def events(self, latest_only: bool = True) -> list[EventRow]:
        """Every event in order of arrival (its latest modification, or all of them)."""
        rows = self._db.execute("SELECT * FROM events ORDER BY received_s, modification_number"
                                ).fetchall()
        out = [self._row(r) for r in rows]
        if not latest_only:
            return out
        latest: dict[str, EventRow] = {}
        for row in out:
            if row.event_id not in latest or \
                    row.modification_number > latest[row.event_id].modification_number:
                latest[row.event_id] = row
        return sorted(latest.values(), key=lambda r: r.received_s)

    def event(self, event_id: str, modification_number: int | None = None) -> EventRow | None:
        rows = [r for r in self.events(latest_only=False) if r.event_id == event_id
                and (modification_number is None or r.modification_number == modification_number)]
        return rows[-1] if rows else None

    def accepted(self, event_id: str) -> tuple[EventRow, Response] | None:
        """The latest modification of an event the campus is opted in to, with its answer."""
        for row in reversed(self.events(latest_only=False)):
            if row.event_id == event_id and row.status == "opted-in":
                answer = self.response(event_id, row.modification_number)
                if answer is not None:
                    return row, answer
        return None

    # responses --------------------------------------------------------------------------
    def add_response(self, event_id: str, modification_number: int, opt_type: str, *,
                     who: str, automatic: bool, reason: str, commit_kw: float | None = None,
                     plan_version: int | None = None, status: str | None = None) -> int:
        """Record an answer (and the event's new status) in one transaction."""
        with self._db:
            self._db.execute("BEGIN IMMEDIATE")
            cursor = self._db.execute(
                "INSERT INTO responses (event_id, modification_number, opt_type, commit_kw, who,"
                " automatic, reason, plan_version, decided_s) VALUES (?,?,?,?,?,?,?,?,?)",
                (event_id, modification_number, opt_type, commit_kw, who, int(automatic),
                 reason, plan_version, time.time()))
            if status is not None:
                self._db.execute("UPDATE events SET status=? WHERE event_id=? AND "
                                 "modification_number=?", (status, event_id,
                                                           modification_number))
        return int(cursor.lastrowid or 0)

    @staticmethod
    def _response(r: sqlite3.Row) -> Response:
        fields = dict(r)
        fields["automatic"] = bool(fields["automatic"])
        return Response(**fields)

    def response(self, event_id: str, modification_number: int) -> Response | None:
        r = self._db.execute("SELECT * FROM responses WHERE event_id=? AND "
                             "modification_number=? ORDER BY id DESC LIMIT 1",
                             (event_id, modification_number)).fetchone()
        return None if r is None else self._response(r)

    def responses(self, unsent_only: bool = False) -> list[Response]:
        where = " WHERE sent_s IS NULL" if unsent_only else ""
        return [self._response(r) for r in
                self._db.execute(f"SELECT * FROM responses{where} ORDER BY id").fetchall()]

    def mark_response(self, response_id: int, sent_s: float | None, error: str | None) -> None:
        self._db.execute("UPDATE responses SET sent_s=?, error=? WHERE id=?",
                         (sent_s, error, response_id))

    def owed(self) -> tuple[int | None, int, int]:
        """(the newest plan version an answer committed, answers still to send, reports
        still to send): the VEN's metrics."""
        version = self._db.execute("SELECT MAX(plan_version) FROM responses").fetchone()[0]
        answers = self._db.execute(
            "SELECT COUNT(*) FROM responses WHERE sent_s IS NULL AND (error IS NULL OR "
            "error LIKE 'unreachable%')").fetchone()[0]
        reports = self._db.execute("SELECT COUNT(*) FROM reports WHERE state='pending'"
                                   ).fetchone()[0]
        return (None if version is None else int(version)), int(answers), int(reports)

    # reports ----------------------------------------------------------------------------
    def add_report(self, report_request_id: str, payload: dict[str, Any]) -> int:
        cursor = self._db.execute(
            "INSERT INTO reports (report_request_id, created_s, payload_json, state) "
            "VALUES (?,?,?,'pending')", (report_request_id, time.time(), json.dumps(payload)))
        return int(cursor.lastrowid or 0)

    def add_report_once(self, report_request_id: str, payload: dict[str, Any]) -> bool:
        """Store a report unless one with this id exists (a restarted VEN makes each once)."""
        with self._db:
            self._db.execute("BEGIN IMMEDIATE")
            if self._db.execute("SELECT 1 FROM reports WHERE report_request_id=?",
                                (report_request_id,)).fetchone():
                return False
            self._db.execute(
                "INSERT INTO reports (report_request_id, created_s, payload_json, state) "
                "VALUES (?,?,?,'pending')", (report_request_id, time.time(),
                                             json.dumps(payload)))
        return True

    def reports(self, state: str | None = None) -> list[Report]:
        rows = self._db.execute("SELECT * FROM reports" + (" WHERE state=?" if state else "")
                                + " ORDER BY id", (state,) if state else ()).fetchall()
        return [Report(id=r["id"], report_request_id=r["report_request_id"],
                       created_s=r["created_s"], payload=json.loads(r["payload_json"]),
                       state=r["state"], reason=r["reason"], attempts=r["attempts"])
                for r in rows]

    def mark_report(self, report_id: int, state: str, reason: str | None = None) -> None:
        self._db.execute("UPDATE reports SET state=?, reason=?, attempts=attempts+1, "
                         "sent_s=CASE WHEN ?='sent' THEN ? ELSE sent_s END WHERE id=?",
                         (state, reason, state, time.time(), report_id))


    # notifications ------------------------------------------------------------------------
    def add_notification(self, event_id: str, modification_number: int, kind: str,
                         channel: str, outcome: str, detail: str | None = None) -> int:
        cursor = self._db.execute(
            "INSERT INTO notifications (event_id, modification_number, kind, channel, "
            "created_s, outcome, detail) VALUES (?,?,?,?,?,?,?)",
            (event_id, modification_number, kind, channel, time.time(), outcome, detail))
        return int(cursor.lastrowid or 0)

    def set_notification_outcome(self, notification_id: int, outcome: str,
                                 detail: str | None) -> None:
        self._db.execute("UPDATE notifications SET outcome=?, detail=? WHERE id=?",
                         (outcome, detail, notification_id))

    def notified(self, event_id: str, modification_number: int, kind: str) -> bool:
        """Whether this notice was already given (by any channel): each is given once."""
        return self._db.execute(
            "SELECT 1 FROM notifications WHERE event_id=? AND modification_number=? AND kind=?",
            (event_id, modification_number, kind)).fetchone() is not None

    def notifications(self) -> list[Notification]:
        return [Notification(**dict(r)) for r in self._db.execute(
            "SELECT * FROM notifications ORDER BY id").fetchall()]


def default_store_path(campus: str) -> Path:
    """``<campus>-ven.sqlite`` in the state directory (edge_agent/config/state.py)."""
    return state_file(campus, "ven.sqlite")
