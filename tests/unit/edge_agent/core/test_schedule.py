"""The commitment schedule: the paper's scenarios and the manager's requests."""

from __future__ import annotations

import datetime as dt

import pytest
from campus_time import CALENDAR, at, scenario_schedule
from numpy.testing import assert_allclose

from edge_agent.core.schedule import SCENARIOS, CommitmentSchedule, parse_change, parse_power

T16 = at("16:00")


def test_scenarios_as_in_the_paper() -> None:
    a, b, c = (scenario_schedule(k) for k in "ABC")
    assert_allclose(a.level([T16 - 1, T16 + 150, T16 + 300, T16 + 3599, T16 + 3900]),
                    [0, 150, 300, 300, 0])
    # B: revised to 100 kW after 120 s, from the 120 kW reached by then
    assert_allclose(b.level([T16 + 120, T16 + 270, T16 + 420, T16 + 1800]), [120, 110, 100, 100])
    # C: 300 kW, then the remaining 200 kW at 17:00, end at 18:00
    assert_allclose(c.level([T16 + 1800, T16 + 5400, T16 + 7500]), [300, 500, 0])
    assert_allclose(c.rate_at(T16 + 3700), 200 / 300)


def test_parsing_requests() -> None:
    assert parse_power("300kW") == 300 and parse_power("0.5 MW") == 500
    change = parse_change("16:02=100kW", 300.0, CALENDAR, T16)
    assert (change.time_s, change.level_kw) == (T16 + 120, 100)
    # HH:MM is the next such local time after the event's start: tomorrow's 15:00
    assert parse_change("15:00=0kW", 300.0, CALENDAR, T16).time_s == at("15:00") + 86400
    assert parse_change("2026-07-16T09:00=50kW", 300.0, CALENDAR, T16).level_kw == 50
    with pytest.raises(ValueError):
        parse_change("16:02", 300.0, CALENDAR, T16)
    with pytest.raises(ValueError):
        CommitmentSchedule.model_validate({"changes": [{"time_s": 10, "level_kw": 1},
                                                       {"time_s": 5, "level_kw": 0}]})


def test_a_scenario_is_a_pattern_by_local_time_for_any_day() -> None:
    import datetime as dt

    from edge_agent.core.schedule import SCENARIOS
    winter = SCENARIOS["A"].on(CALENDAR, dt.date(2026, 1, 14))  # PST: UTC−8
    summer = scenario_schedule("A")  # PDT: UTC−7
    assert CALENDAR.format(winter.start_s) == "2026-01-14 16:00 PST"
    assert CALENDAR.format(summer.start_s) == "2026-07-15 16:00 PDT"
    assert winter.end_s - winter.start_s == summer.end_s - summer.start_s == 3900.0
    assert summer.describe(CALENDAR) == ("2026-07-15 16:00 PDT → 300 kW (ramp 300 s); "
                                         "17:00 → 0 kW (ramp 300 s)")


def test_a_scaled_scenario_says_its_scale_and_peak() -> None:
    scaled = SCENARIOS["C"].scaled(0.6)
    assert scaled.description == ("delayed commitment: 300 kW at 16:00, 500 kW from 17:00, "
                                  "end at 18:00, scaled ×0.6 (peak 300 kW)")
    day = dt.date(2026, 7, 15)
    assert scaled.on(CALENDAR, day) == SCENARIOS["C"].on(CALENDAR, day).scaled(0.6)
