"""The campus calendar: local days and times of an IANA zone, refusing what DST makes unclear."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest
from numpy.testing import assert_allclose

from edge_agent.clock.calendar import UTC, CalendarError, CampusCalendar, zone

LA = CampusCalendar("America/Los_Angeles")
SPRING, FALL = dt.date(2026, 3, 8), dt.date(2026, 11, 1)  # DST starts / ends in 2026


def test_local_times_are_instants_and_back() -> None:
    t = LA.local_instant(dt.date(2026, 7, 15), 16 * 3600.0)
    assert t == dt.datetime(2026, 7, 15, 23, 0, tzinfo=dt.UTC).timestamp()  # PDT = UTC−7
    assert LA.format(t) == "2026-07-15 16:00 PDT"
    assert LA.day_of(t) == dt.date(2026, 7, 15)
    assert LA.iso(t) == "2026-07-15T16:00:00-07:00"
    assert LA.parse(LA.iso(t), 0.0) == t


def test_hh_mm_is_the_next_such_local_time() -> None:
    noon = LA.local_instant(dt.date(2026, 7, 15), 12 * 3600.0)
    assert LA.format(LA.parse("16:00", noon)) == "2026-07-15 16:00 PDT"
    assert LA.format(LA.parse("09:30", noon)) == "2026-07-16 09:30 PDT"  # tomorrow
    assert LA.format(LA.parse("2026-07-20T09:30", noon)) == "2026-07-20 09:30 PDT"
    assert LA.format(LA.parse("2026-07-20 09:30Z", noon)) == "2026-07-20 02:30 PDT"
    with pytest.raises(CalendarError, match="expected HH:MM"):
        LA.parse("tomorrow", noon)
    with pytest.raises(CalendarError, match="out of range"):
        LA.parse("25:00", noon)


def test_a_missing_or_twice_happening_local_time_is_refused_with_a_reason() -> None:
    with pytest.raises(CalendarError, match="does not exist"):
        LA.local_instant(SPRING, 2.5 * 3600.0)
    with pytest.raises(CalendarError, match=r"happens twice.*UTC offset"):
        LA.parse("2026-11-01T01:30", 0.0)
    # with its offset it is unambiguous
    assert LA.format(LA.parse("2026-11-01T01:30-08:00", 0.0)) == "2026-11-01 01:30 PST"
    assert LA.format(LA.local_instant(FALL, 1.5 * 3600.0, strict=False)) == "2026-11-01 01:30 PDT"


def test_seconds_of_day_read_like_a_wall_clock_across_a_dst_change() -> None:
    midnight = LA.midnight(SPRING)
    assert LA.midnight(SPRING + dt.timedelta(days=1)) - midnight == 23 * 3600.0
    hours = midnight + 3600.0 * np.arange(5)
    # 00:00, 01:00, then 03:00 (02:00 is skipped), 04:00, 05:00
    assert_allclose(LA.seconds_of_day(hours) / 3600.0, [0, 1, 3, 4, 5])
    assert_allclose(UTC.seconds_of_day(np.array([90000.0])), [3600.0])


def test_an_unknown_zone_is_named() -> None:
    with pytest.raises(ValueError, match="unknown time zone 'Mars/Olympus'"):
        zone("Mars/Olympus")
