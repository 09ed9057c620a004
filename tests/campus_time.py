"""Campus instants for the tests: the paper's scenarios on one reference day of the campus.

The tests run the embedded campus (America/Los_Angeles) on 2026-07-15, a summer Wednesday
with no daylight-saving change and no holiday near it, so that 16:00 is the local 16:00 of
the paper's scenarios and the ambient profile is the campus file's.
"""

from __future__ import annotations

import datetime as dt

from edge_agent.clock.calendar import CampusCalendar
from edge_agent.config.campus import load_campus
from edge_agent.config.units import parse_clock
from edge_agent.core.schedule import SCENARIOS, CommitmentSchedule

REFERENCE_DAY = dt.date(2026, 7, 15)
CALENDAR: CampusCalendar = load_campus().calendar
MIDNIGHT = CALENDAR.midnight(REFERENCE_DAY)


def at(hhmm: str, day: dt.date = REFERENCE_DAY) -> float:
    """The campus instant of local ``HH:MM[:SS]`` on ``day`` (default the reference day)."""
    return CALENDAR.local_instant(day, parse_clock(hhmm))


def scenario_schedule(name: str, day: dt.date = REFERENCE_DAY) -> CommitmentSchedule:
    """The paper's Scenario ``name`` on ``day``."""
    return SCENARIOS[name].on(CALENDAR, day)


def iso(t: float) -> str:
    """``t`` as the processes' ``--start`` takes it."""
    return CALENDAR.iso(t)


def hhmm(t: float) -> str:
    """``16:07:05``: the local time of day of ``t``, for test reports."""
    return CALENDAR.format_time(t)
