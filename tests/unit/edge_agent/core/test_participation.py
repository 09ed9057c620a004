"""Exclusions by local day (edge_agent/core/participation.py)."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest
from campus_time import CALENDAR, REFERENCE_DAY, at
from pydantic import ValidationError

from edge_agent.core.participation import (
    Exclusion,
    current,
    days_between,
    excluded_at,
    excluded_during,
    with_exclusion,
    without_days,
)

DAY = dt.timedelta(days=1)
IDS = ("B0", "B1", "B2", "B3", "B4", "B5")


def exclusion(building: str, first: dt.date, last: dt.date | None = None,
              reason: str = "") -> Exclusion:
    return Exclusion(building=building, first_day=first, last_day=last or first, reason=reason)


def test_days_are_the_campus_local_days() -> None:
    e = (exclusion("B3", REFERENCE_DAY, reason="exams"),)
    # 00:00 and 23:59 local (07:00 UTC and 06:59 UTC the next day) are both the 15th
    assert excluded_at(e, at("00:00"), CALENDAR) == {"B3"}
    assert excluded_at(e, at("23:59"), CALENDAR) == {"B3"}
    assert excluded_at(e, at("23:59") + 120.0, CALENDAR) == frozenset()
    assert excluded_at(e, at("00:00") - 1.0, CALENDAR) == frozenset()
    # in UTC the 15th's late evening is already the 16th
    assert excluded_at(e, at("23:00")) == frozenset()


def test_an_event_over_midnight_counts_both_days() -> None:
    e = (exclusion("B4", REFERENCE_DAY + DAY),)
    assert days_between(at("23:00"), at("23:00") + 7200.0, CALENDAR) == [REFERENCE_DAY,
                                                                         REFERENCE_DAY + DAY]
    assert list(excluded_during(e, IDS, at("23:00"), at("23:00") + 7200.0, CALENDAR)) == \
        [False, False, False, False, True, False]
    assert not excluded_during(e, IDS, at("16:00"), at("17:00"), CALENDAR).any()


def test_include_cuts_and_splits_a_range() -> None:
    week = (exclusion("B3", REFERENCE_DAY, REFERENCE_DAY + 6 * DAY, "exams"),
            exclusion("B5", REFERENCE_DAY))
    split = without_days(week, "B3", REFERENCE_DAY + 2 * DAY, REFERENCE_DAY + 3 * DAY)
    b3 = sorted((e.first_day, e.last_day) for e in split if e.building == "B3")
    assert b3 == [(REFERENCE_DAY, REFERENCE_DAY + DAY),
                  (REFERENCE_DAY + 4 * DAY, REFERENCE_DAY + 6 * DAY)]
    assert all(e.reason == "exams" for e in split if e.building == "B3")
    assert [e for e in split if e.building == "B5"] == [week[1]]
    # the head of the range included again
    assert [(e.first_day, e.last_day) for e in without_days(
        week[:1], "B3", REFERENCE_DAY - DAY, REFERENCE_DAY)] == \
        [(REFERENCE_DAY + DAY, REFERENCE_DAY + 6 * DAY)]
    assert without_days(week[:1], "B3", REFERENCE_DAY, REFERENCE_DAY + 9 * DAY) == ()


def test_a_newer_exclusion_replaces_the_days_it_covers() -> None:
    old = (exclusion("B3", REFERENCE_DAY, REFERENCE_DAY + 2 * DAY, "exams"),)
    new = with_exclusion(old, exclusion("B3", REFERENCE_DAY + DAY, reason="surgery"))
    assert sorted((e.first_day.day, e.last_day.day, e.reason) for e in new) == \
        [(15, 15, "exams"), (16, 16, "surgery"), (17, 17, "exams")]
    assert current(new, REFERENCE_DAY + DAY) == tuple(e for e in new if e.last_day.day >= 16)


def test_an_exclusion_is_validated_with_its_field() -> None:
    with pytest.raises(ValidationError, match="before first_day"):
        exclusion("B3", REFERENCE_DAY, REFERENCE_DAY - DAY)
    with pytest.raises(ValidationError, match="building"):
        exclusion("B 3", REFERENCE_DAY)
    with pytest.raises(ValidationError, match="at most 366 days"):
        exclusion("B3", REFERENCE_DAY, REFERENCE_DAY + 400 * DAY)
    assert exclusion("B3", REFERENCE_DAY, REFERENCE_DAY + DAY, "exams").describe() == \
        "B3 2026-07-15…2026-07-16 (exams)"
    assert np.asarray(excluded_during((), IDS, 0.0, 1.0)).dtype == bool
