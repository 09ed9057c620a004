"""The TELEMETRY_USAGE value: the campus main meter, only when it is current and complete."""

from __future__ import annotations

import time

from edge_agent.net.wire import CampusMeter
from leader_console.campus.link import CampusView
from leader_console.openadr.service import meter_reading


def meter(power_kw: float, complete: bool, age_s: float) -> CampusMeter:
    return CampusMeter(sender="meter", seq=1, tick=10, campus_time_s=57600.0,
                       wall_time_s=time.time() - age_s, power_kw=power_kw, buildings=6,
                       complete=complete)


def test_only_a_current_complete_reading_is_reported() -> None:
    view = CampusView()
    assert meter_reading(view) == []
    view.meter = meter(1036.5, True, 0.5)
    [(when, kw)] = meter_reading(view)
    assert kw == 1036.5 and abs(when.timestamp() - time.time()) < 5.0
    view.meter = meter(0.0, False, 0.5)  # a sum that misses buildings
    assert meter_reading(view) == []
    view.meter = meter(1036.5, True, 60.0)  # the meter went silent
    assert meter_reading(view) == []
