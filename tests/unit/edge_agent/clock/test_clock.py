"""The campus clock shared by every process of a run."""

from __future__ import annotations

import math

import pytest

from edge_agent.clock.campus_clock import CampusClock


def test_campus_clock() -> None:
    clock = CampusClock.from_args(1_000.0, "15:45", 60.0)
    assert clock.campus_time(1_000.0) == 15 * 3600 + 45 * 60
    assert clock.campus_time(1_010.0) == pytest.approx(clock.start_s + 600.0)
    assert clock.wall_time(clock.start_s + 600.0) == pytest.approx(1_010.0)
    assert clock.tick_time(3, 5.0) == clock.start_s + 15.0
    assert clock.tick_at(clock.start_s + 15.0, 5.0) == 3
    assert clock.tick_at(clock.start_s + 15.1, 5.0) == 4
    assert clock.tick_at(clock.start_s - 4.0, 5.0) == 0
    with pytest.raises(ValueError):
        CampusClock(epoch=0.0, start_s=0.0, time_scale=0.0)
    assert math.isclose(CampusClock.from_args(None, None, 1.0).time_scale, 1.0)
