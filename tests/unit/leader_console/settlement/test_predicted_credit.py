"""The credit the settlement method predicts for a plan, from a history and the model."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

from edge_agent.core.schedule import SCENARIOS
from edge_agent.meter.history import MeterHistory
from leader_console.settlement.history_sim import HistoryOptions, simulate_history, write_history
from leader_console.settlement.predicted_credit import event_window, predicted_credit
from leader_console.simulation.simulate import Campus

EVENT_DAY = dt.date(2026, 7, 15)


def test_event_window_runs_from_the_first_change_to_the_last(campus: Campus) -> None:
    c = SCENARIOS["C"].on(campus.calendar, EVENT_DAY)
    window = event_window(c, campus.calendar)
    assert window.label() == "2026-07-15 16:00-18:00"


def test_predicted_credit_on_a_history_like_the_plan_day(campus: Campus, tmp_path: Path) -> None:
    schedule = SCENARIOS["A"].on(campus.calendar, EVENT_DAY)
    path = tmp_path / "h.sqlite"
    with MeterHistory(path) as history:  # 10 ordinary days, then the day we plan for
        write_history(history, simulate_history(
            campus, schedule, HistoryOptions(days=11, event_day=EVENT_DAY)), 5.0, campus)
    with MeterHistory(path, readonly=True) as history:
        credited = predicted_credit(history, schedule, campus)
        pjm = predicted_credit(history, schedule, campus, "pjm-high4of5")
        too_early = predicted_credit(
            history, SCENARIOS["A"].on(campus.calendar, dt.date(2026, 7, 6)), campus)
    # the commitment's mean over 16:00–17:00 with its 5 min ramp in: 300·(55 + 2.5)/60 kW;
    # on a day like the history's the settlement rules credit that within 5 %
    committed = 300.0 * 57.5 / 60.0
    assert credited is not None and abs(credited - committed) < 0.05 * committed
    assert pjm is not None and abs(pjm - committed) < 0.05 * committed
    assert too_early is None  # 3 similar days before it: no CAISO baseline
