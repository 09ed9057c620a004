"""The durable decision log of the facility manager.

One JSON object per line, appended and fsync'ed before a decision is published, so that it
survives a crash of the console (a torn last line from a crash mid-write is skipped on read,
and reported). A restarted console reads the log to know the active plan; a console started
later on another host (an empty or stale log) first asks the leader for the plan it follows and
records it here as ``adopt`` (``leader_console/decisions/adopt.py``), so that the log's newest entry
is the active plan and the next version continues the leader's.
"""

from __future__ import annotations

import datetime as dt
import json
import os
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from edge_agent.clock.calendar import CampusCalendar
from edge_agent.config.state import state_file
from edge_agent.core.participation import Exclusion, Exclusions, current
from edge_agent.core.schedule import CommitmentSchedule
from leader_console.settlement.baseline import EventWindow

Action = Literal["start", "revise", "extend", "stop", "exclude", "include"]
# what the log holds: the manager's actions, and a plan adopted from the leader
Logged = Literal["start", "revise", "extend", "stop", "exclude", "include", "adopt"]


class Decision(BaseModel):
    """One decision; v2: ``exclusions``, the buildings that sit out which local days under
    this plan version (edge_agent/core/participation.py), written as v2 only when there are
    any, so that a v1 entry is what it always was."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    schema_version: Literal[1, 2] = 1
    campus: str
    operator: str
    action: Logged
    plan_version: int = Field(ge=1)
    wall_time_s: float
    campus_time_s: float
    schedule: CommitmentSchedule
    request: str  # what the manager asked for, in their words (the command line)
    preview: dict[str, Any]
    override_ceiling: bool = False
    acknowledged: bool | None = None  # did the leader confirm it follows this version
    event_id: str | None = None  # the OpenADR event this decision answers, if any
    adopted_from: str | None = None  # action "adopt": the leader whose accepted plan this is
    exclusions: tuple[Exclusion, ...] = ()  # v2

    @classmethod
    def versioned(cls, **fields: Any) -> Decision:
        """A decision, as v2 if it carries exclusions, else v1."""
        return cls(schema_version=2 if fields.get("exclusions") else 1, **fields)


class DecisionLog:
    def __init__(self, path: Path) -> None:
        self.path = path

    def append(self, decision: Decision) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        # a v1 entry without the v2 field: what an older console reads
        line = decision.model_dump_json(exclude=None if decision.exclusions else
                                        {"exclusions"}) + "\n"
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line.encode())
            os.fsync(fd)
        finally:
            os.close(fd)

    def read(self) -> tuple[list[Decision], list[str]]:
        """All decisions in order, and a note for every line that could not be read."""
        if not self.path.exists():
            return [], []
        decisions, problems = [], []
        for number, line in enumerate(self.path.read_text().splitlines(), start=1):
            if not line.strip():
                continue
            try:
                decisions.append(Decision.model_validate(json.loads(line)))
            except (ValueError, ValidationError) as exc:
                problems.append(f"{self.path}:{number}: unreadable entry skipped ({exc})"[:300])
        return decisions, problems

    def latest(self, campus: str) -> Decision | None:
        for decision in reversed(self.read()[0]):
            if decision.campus == campus:
                return decision
        return None

    def active(self, campus: str, campus_time_s: float) -> Decision | None:
        """The decision whose plan is still running at ``campus_time_s`` (None if ended)."""
        last = self.latest(campus)
        if last is None or campus_time_s >= last.schedule.end_s:
            return None
        return last

    def exclusions(self, campus: str, today: dt.date) -> Exclusions:
        """The exclusions of the newest decision not yet over on ``today``."""
        last = self.latest(campus)
        return () if last is None else current(last.exclusions, today)

    def next_version(self, campus: str) -> int:
        last = self.latest(campus)
        return 1 if last is None else last.plan_version + 1


def default_log_path(campus: str) -> Path:
    """``<campus>-decisions.jsonl`` in the state directory (edge_agent/config/state.py)."""
    return state_file(campus, "decisions.jsonl")


def operator_name() -> str:
    return os.environ.get("USER") or os.environ.get("LOGNAME") or f"uid{os.getuid()}"


def logged_commitment(log: DecisionLog, campus: str, window: EventWindow
                      ) -> tuple[CommitmentSchedule | None, str]:
    """The newest plan of the decision log whose schedule overlaps the event window (a
    fallback of ``settle`` for a meter history that did not record what the leader
    followed)."""
    decisions, _ = log.read()
    start, end = window.instant(window.start_s), window.instant(window.end_s)
    for d in reversed(decisions):
        if d.campus != campus:
            continue
        if d.schedule.start_s < end and d.schedule.end_s > start:
            return d.schedule, f"decision log {log.path}: plan v{d.plan_version} " \
                f"({d.schedule.describe(window.calendar)})"
    return None, f"unknown: the decision log {log.path} has no plan on {window.day.isoformat()}"


def logged_event_days(log: DecisionLog, campus: str, calendar: CampusCalendar
                      ) -> set[dt.date]:
    """The local days of every plan the decision log holds (whatever made it): dispatched
    days, never similar days."""
    decisions, _ = log.read()
    return {calendar.day_of(c.time_s) for d in decisions if d.campus == campus
            for c in d.schedule.changes if c.level_kw > 0}
