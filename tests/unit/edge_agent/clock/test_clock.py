"""The one time law of every process: campus time is (virtual) UTC, tick k at k·h."""

from __future__ import annotations

import datetime as dt
import time

import pytest

from edge_agent.clock.calendar import CampusCalendar
from edge_agent.clock.campus_clock import CampusClock

LA = CampusCalendar("America/Los_Angeles")


def test_real_time_is_the_wall_clock_and_ticks_are_utc_multiples_of_the_step() -> None:
    clock = CampusClock.from_args(None, None, 1.0)
    assert clock.real_time
    wall = time.time()
    assert clock.campus_time(wall) == wall
    # two processes started 7.3 s apart, on any host: the same tick numbers and instants
    first, second = clock.tick_at(wall, 5.0), clock.tick_at(wall + 7.3, 5.0)
    assert clock.tick_time(first, 5.0) % 5.0 == 0.0
    assert second - first in (1, 2)
    assert clock.tick_time(second, 5.0) == 5.0 * second
    assert clock.tick_of(5.0 * first + 4.9, 5.0) == first
    assert clock.run_end(60.0) == pytest.approx(time.time() + 60.0, abs=0.5)


def test_an_accelerated_clock_is_a_virtual_utc_clock_from_a_calendar_instant() -> None:
    start = "2026-07-15T15:45"
    clock = CampusClock.from_args(1_000.0, start, 60.0, LA)
    origin = LA.local_instant(dt.date(2026, 7, 15), 15 * 3600 + 45 * 60)
    assert not clock.real_time and clock.origin_s == origin
    assert clock.campus_time(1_000.0) == origin
    assert clock.campus_time(1_010.0) == pytest.approx(origin + 600.0)
    assert clock.wall_time(origin + 600.0) == pytest.approx(1_010.0)
    assert clock.tick_at(origin, 5.0) * 5.0 == origin  # 15:45 local is a multiple of 5 s UTC
    assert clock.run_end(3600.0) == origin + 3600.0
    # HH:MM is the next such local time after the epoch: the same for every process
    epoch = origin - 3600.0
    assert CampusClock.from_args(epoch, "15:45", 60.0, LA).origin_s == origin


def test_clock_arguments_that_would_split_a_campus_are_refused() -> None:
    with pytest.raises(ValueError, match="needs --start and --epoch"):
        CampusClock.from_args(None, None, 60.0)
    with pytest.raises(ValueError, match="go together"):
        CampusClock.from_args(1_000.0, None, 1.0)
    with pytest.raises(ValueError, match="go together"):
        CampusClock.from_args(None, "15:45", 60.0)
    with pytest.raises(ValueError, match="does not exist"):
        CampusClock.from_args(1_000.0, "2026-03-08T02:30", 60.0, LA)
    with pytest.raises(ValueError):
        CampusClock(epoch=0.0, origin_s=0.0, time_scale=0.0)
