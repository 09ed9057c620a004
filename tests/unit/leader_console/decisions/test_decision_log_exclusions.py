"""Exclusions in the decision log: stored as v2, read back, carried by the next decisions,
adopted from the leader; a log without any is the v1 log an older console reads."""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path

import pytest
from campus_time import CALENDAR, REFERENCE_DAY, at, scenario_schedule

from edge_agent.core.participation import Exclusion, Exclusions
from edge_agent.leader import IDLE_SCHEDULE
from edge_agent.net.wire import AcceptedPlan
from leader_console.cli.participation import days_asked, participants
from leader_console.decisions.adopt import adopted_decision, reconcile
from leader_console.decisions.decide import DecisionError, history_lines
from leader_console.decisions.log import Action, Decision, DecisionLog

DAY = dt.timedelta(days=1)
EXAMS = (Exclusion(building="B3", first_day=REFERENCE_DAY, last_day=REFERENCE_DAY + DAY,
                   reason="exams"),)


def decision(version: int, action: Action = "start", exclusions: Exclusions = (),
             schedule: object = None) -> Decision:
    return Decision.versioned(
        campus="ucr-campus", operator="test", action=action, plan_version=version,
        wall_time_s=0.0, campus_time_s=at("12:00"),
        schedule=scenario_schedule("A") if schedule is None else schedule, request="test",
        preview={}, exclusions=exclusions)


def test_exclusions_are_stored_read_back_and_current(tmp_path: Path) -> None:
    log = DecisionLog(tmp_path / "decisions.jsonl")
    log.append(decision(1))
    log.append(decision(2, "exclude", EXAMS))
    lines = [json.loads(line) for line in log.path.read_text().splitlines()]
    assert lines[0]["schema_version"] == 1 and "exclusions" not in lines[0]  # as before
    assert lines[1]["schema_version"] == 2 and lines[1]["exclusions"][0]["reason"] == "exams"
    decisions, problems = log.read()
    assert problems == [] and decisions[1].exclusions == EXAMS
    assert log.exclusions("ucr-campus", REFERENCE_DAY) == EXAMS
    assert log.exclusions("ucr-campus", REFERENCE_DAY + 2 * DAY) == ()  # over
    active = log.active("ucr-campus", at("16:30"))
    assert active is not None and active.plan_version == 2  # the plan runs on, without B3


def test_an_older_v1_entry_is_read_without_exclusions(tmp_path: Path) -> None:
    log = DecisionLog(tmp_path / "decisions.jsonl")
    entry = json.loads(decision(1).model_dump_json(exclude={"exclusions"}))
    log.path.write_text(json.dumps(entry) + "\n")
    decisions, problems = log.read()
    assert problems == [] and decisions[0].exclusions == ()


def test_exclude_and_include_change_the_logs_list() -> None:
    exclude = participants("exclude", "B3", REFERENCE_DAY, REFERENCE_DAY + 2 * DAY, "exams",
                           CALENDAR)
    week = exclude((), at("12:00"))
    assert [(e.first_day, e.last_day, e.reason) for e in week] == \
        [(REFERENCE_DAY, REFERENCE_DAY + 2 * DAY, "exams")]
    include = participants("include", "B3", 1, 1, "", CALENDAR)  # tomorrow, the campus's
    split = include(week, at("12:00"))
    assert [(e.first_day.day, e.last_day.day) for e in split] == [(15, 15), (17, 17)]
    with pytest.raises(DecisionError, match="B4 is not excluded"):
        participants("include", "B4", 0, 0, "", CALENDAR)(split, at("12:00"))


def test_days_asked_are_checked_against_the_campus_today() -> None:
    assert days_asked(0, 1, REFERENCE_DAY) == (REFERENCE_DAY, REFERENCE_DAY + DAY)
    # a range begun yesterday starts today: a past day is never sent
    assert days_asked(REFERENCE_DAY - DAY, REFERENCE_DAY, REFERENCE_DAY) == \
        (REFERENCE_DAY, REFERENCE_DAY)
    for first, last, why in ((REFERENCE_DAY - 2 * DAY, REFERENCE_DAY - DAY, "already past"),
                             (REFERENCE_DAY + DAY, REFERENCE_DAY, "before the first"),
                             (REFERENCE_DAY, REFERENCE_DAY + 400 * DAY, "at most 366")):
        with pytest.raises(DecisionError, match=why):
            days_asked(first, last, REFERENCE_DAY)


def test_the_leaders_exclusions_are_adopted() -> None:
    newest = decision(2)
    answer = AcceptedPlan(schema_version=2, sender="B0", seq=0, tick=1, campus_time_s=0.0,
                          wall_time_s=0.0, plan_version=2, schedule=newest.schedule,
                          exclusions=EXAMS)
    assert reconcile(newest, answer, "B0").outcome == "adopt"  # same version, other list
    adopted = adopted_decision(answer, "ucr-campus", 0.0)
    assert adopted.exclusions == EXAMS and adopted.schema_version == 2
    same = decision(2, exclusions=EXAMS)
    assert reconcile(same, answer, "B0").outcome == "same"


def test_history_shows_them() -> None:
    line = history_lines([decision(3, "exclude", EXAMS, schedule=IDLE_SCHEDULE)],
                         CALENDAR)[0]
    assert "exclude" in line and "no plan" in line
    assert line.endswith("excluded: B3 2026-07-15…2026-07-16 (exams)")
