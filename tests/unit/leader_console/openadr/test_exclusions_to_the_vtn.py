"""The console's exclusions by day reach the VEN store (EiOpt availability), and the OpenADR
policy's buildings are excluded from every plan the VEN commits (issue 22 item 4)."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import pytest
from campus_time import CALENDAR, REFERENCE_DAY, at, scenario_schedule

from edge_agent.config.campus import load_campus
from edge_agent.core.participation import Exclusion
from leader_console.decisions.decide import _always_excluded, excluded_names
from leader_console.openadr.availability import from_participation, tell_exclusions
from leader_console.openadr.policy import PolicyError, load_policy
from leader_console.openadr.store import VenStore

DAY = dt.timedelta(days=1)
NOVEMBER_1 = dt.date(2026, 11, 1)  # daylight saving time ends in Los Angeles: 25 hours


def test_local_days_become_intervals_midnight_to_midnight() -> None:
    days = from_participation([
        Exclusion(building="B3", first_day=REFERENCE_DAY, last_day=REFERENCE_DAY + DAY,
                  reason="exams"),
        Exclusion(building="B5", first_day=NOVEMBER_1, last_day=NOVEMBER_1)], CALENDAR)
    assert (days[0].start_s, days[0].end_s) == (at("00:00"), at("00:00", REFERENCE_DAY + 2 * DAY))
    assert days[0].end_s - days[0].start_s == 2 * 86400.0 and days[0].reason == "exams"
    assert days[1].end_s - days[1].start_s == 25 * 3600.0


def test_every_accepted_decision_makes_the_logs_exclusions_the_stores(tmp_path: Path) -> None:
    config = load_campus()
    path = tmp_path / "ven.sqlite"
    week = (Exclusion(building="B3", first_day=REFERENCE_DAY, last_day=REFERENCE_DAY + 2 * DAY,
                      reason="exams"),)
    assert tell_exclusions(path, week, config, at("12:00")) == (1, 0)
    assert tell_exclusions(path, week, config, at("12:00")) == (0, 0)  # nothing new to tell
    split = (Exclusion(building="B3", first_day=REFERENCE_DAY, last_day=REFERENCE_DAY),
             Exclusion(building="B3", first_day=REFERENCE_DAY + 2 * DAY,
                       last_day=REFERENCE_DAY + 2 * DAY))
    assert tell_exclusions(path, split, config, at("12:00")) == (2, 1)  # include B3 the 16th
    # days later the log no longer carries the 15th (over): the VTN is not told to cancel it
    later = at("12:00", REFERENCE_DAY + 2 * DAY)
    assert tell_exclusions(path, split[1:], config, later) == (0, 0)
    store = VenStore(path)
    wanted = sorted((r.start_s, r.end_s) for r in store.availability() if r.wanted)
    store.close()
    assert wanted == [(at("00:00"), at("00:00", REFERENCE_DAY + DAY)),
                      (at("00:00", REFERENCE_DAY + 2 * DAY),
                       at("00:00", REFERENCE_DAY + 3 * DAY))]


def test_the_policys_buildings_sit_out_every_plan_on_its_days(tmp_path: Path) -> None:
    policy = tmp_path / "policy.toml"
    policy.write_text('[policy]\nexclude = ["B3", "B5"]\n')
    rules = load_policy(policy).policy
    assert rules is not None and rules.exclude == ("B3", "B5")
    config = load_campus()
    over_midnight = scenario_schedule("A").with_change(at("23:30"), 100.0).with_change(
        at("23:30") + 3600.0, 0.0)
    already = (Exclusion(building="B3", first_day=REFERENCE_DAY, last_day=REFERENCE_DAY,
                         reason="exams"),)
    out = _always_excluded(already, rules.exclude, over_midnight, CALENDAR)
    assert sorted((e.building, e.first_day.day, e.reason) for e in out) == [
        ("B3", 15, "exams"), ("B3", 16, "OpenADR policy: never in DR"),
        ("B5", 15, "OpenADR policy: never in DR"), ("B5", 16, "OpenADR policy: never in DR")]
    assert excluded_names(out, config, scenario_schedule("A")) == ("B3", "B5")
    policy.write_text('[policy]\nexclude = "B3"\n')
    with pytest.raises(PolicyError, match=r"policy\.exclude"):
        load_policy(policy)
