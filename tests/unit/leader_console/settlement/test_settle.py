"""Settlement of an event: per-interval baseline, metered, credited, commitment; totals."""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from edge_agent.clock.calendar import UTC
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.meter.history import Interval, MeterHistory
from leader_console.decisions.log import Decision, DecisionLog, logged_commitment
from leader_console.openadr.settlement import from_ven, ven_event
from leader_console.settlement.baseline import BaselineError, EventWindow
from leader_console.settlement.settle import render, settle

midnight = UTC.midnight  # these tests check the rules on a UTC campus

EVENT_DAY = dt.date(2026, 7, 15)  # a Wednesday
WINDOW = EventWindow(EVENT_DAY, 16 * 3600.0, 17 * 3600.0)
T16 = midnight(EVENT_DAY) + 16 * 3600.0  # the campus instant of 16:00 that day


def _write_day(history: MeterHistory, day: dt.date, kw: np.ndarray,
               skip: tuple[int, ...] = ()) -> None:
    start = midnight(day)
    history.extend(Interval(start + 60.0 * m, float(v), float(v) / 60.0, 12, True)
                   for m, v in enumerate(kw) if m not in skip)


@pytest.fixture
def history(tmp_path: Path) -> Iterator[MeterHistory]:
    """10 weekdays at 1000 kW; the event day at 1000 kW except 700 kW during 16:00–17:00."""
    path = tmp_path / "h.sqlite"
    with MeterHistory(path) as writer:
        d = EVENT_DAY
        written = 0
        while written < 10:
            d -= dt.timedelta(days=1)
            if d.weekday() < 5:
                _write_day(writer, d, np.full(1440, 1000.0))
                written += 1
        event = np.full(1440, 1000.0)
        event[16 * 60:17 * 60] = 700.0
        _write_day(writer, EVENT_DAY, event, skip=(16 * 60 + 50,))  # one minute lost
    opened = MeterHistory(path, readonly=True)
    yield opened
    opened.close()


def test_settle_per_interval_and_totals(history: MeterHistory) -> None:
    schedule = CommitmentSchedule.request(300.0, T16, 3600.0, 0.0)
    result = settle(history, WINDOW, "caiso-10in10", schedule.level, "test", 900.0)
    assert [r.start_s / 3600 for r in result.rows] == [16.0, 16.25, 16.5, 16.75]
    assert_allclose([r.baseline_kw for r in result.rows], 1000.0)
    assert_allclose([r.metered_kw for r in result.rows[:3]], 700.0)
    assert_allclose([r.credited_kw for r in result.rows[:3]], 300.0)
    assert_allclose([r.commitment_kw for r in result.rows], 300.0)
    assert np.isnan(result.rows[3].metered_kw)  # the lost minute: never a guess
    assert result.missing_minutes == 1
    totals = result.totals()
    assert_allclose(totals["baseline_kwh"], 1000.0)
    assert_allclose(totals["committed_kwh"], 300.0)
    assert totals["credited_kwh"] is None  # unknown, since one interval has no meter data
    text = render(result)
    assert "16:45" in text and "—" in text and "1 minute(s) of the event have no" in text
    assert result.as_json()["intervals"][3]["metered_kw"] is None


def test_settle_hourly_with_unknown_commitment(history: MeterHistory) -> None:
    window = EventWindow(EVENT_DAY, 16 * 3600.0, 16 * 3600.0 + 45 * 60.0)
    result = settle(history, window, "pjm-high4of5", None, "unknown", 1800.0)
    assert [r.duration_s for r in result.rows] == [1800.0, 900.0]  # the last one is shorter
    assert result.rows[0].commitment_kw is None
    totals = result.totals()
    assert_allclose(totals["credited_kwh"], 300.0 * 0.75)
    assert_allclose(totals["mean_credited_kw"], 300.0)
    assert totals["committed_kwh"] is None


def test_commitment_comes_from_the_decision_log(tmp_path: Path) -> None:
    log = DecisionLog(tmp_path / "decisions.jsonl")
    schedule = CommitmentSchedule.request(250.0, T16, 3600.0, 300.0)
    made = T16 - 600.0
    log.append(Decision(campus="ucr-campus", operator="fm", action="start", plan_version=1,
                        wall_time_s=made, campus_time_s=made, schedule=schedule,
                        request="start --reduce 250kW", preview={}))
    found, source = logged_commitment(log, "ucr-campus", WINDOW)
    assert found == schedule and "plan v1" in source
    other_day = EventWindow(EVENT_DAY + dt.timedelta(days=1), 16 * 3600.0, 17 * 3600.0)
    assert logged_commitment(log, "ucr-campus", other_day)[0] is None
    missing, why = logged_commitment(log, "another-campus", WINDOW)
    assert missing is None and why.startswith("unknown")


def test_a_ven_event_without_a_store_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(BaselineError, match="no VEN store at"):
        ven_event(tmp_path / "campus-ven.sqlite", "evt-1")


def _ven_row(status: str) -> SimpleNamespace:
    start = T16
    intervals = (SimpleNamespace(start_s=start, duration_s=1800.0, shed_kw=300.0),
                 SimpleNamespace(start_s=start + 1800.0, duration_s=1800.0, shed_kw=100.0))
    event = SimpleNamespace(start_s=start, duration_s=3600.0, intervals=intervals)
    return SimpleNamespace(event=event, status=status)


def test_ven_event_window_and_commitment() -> None:
    t = np.array([T16 + 60.0, T16 + 2400.0, T16 + 3660.0])
    row = _ven_row("opted-in")
    answer = SimpleNamespace(commit_kw=250.0, who="fm", automatic=False)
    window, committed, source = from_ven("evt-1", row, (row, answer))
    assert window == WINDOW
    assert_allclose(committed(t), [250.0, 250.0, 0.0])
    assert source == "VEN event evt-1: 250 kW committed by fm"
    policy = SimpleNamespace(commit_kw=None, who="policy", automatic=True)
    _, requested, source = from_ven("evt-1", row, (row, policy))
    assert_allclose(requested(t), [300.0, 100.0, 0.0])  # the event's own levels
    assert "policy (automatic)" in source
    _, out, source = from_ven("evt-1", _ven_row("opted-out"), None)
    assert_allclose(out(t), 0.0) and source.endswith("opted out")
    _, unknown, source = from_ven("evt-1", _ven_row("pending"), None)
    assert unknown is None and source.startswith("unknown")


def test_the_commitment_is_what_the_leader_followed_in_the_meter_history(tmp_path: Path) -> None:
    """Whoever made the plan (a console, another console, the VEN), the history records what
    the leader followed each minute; settle takes that, and the day is a dispatched day."""
    from leader_console.settlement.baseline import dispatched_days
    from leader_console.settlement.settle import followed_commitment
    with MeterHistory(tmp_path / "h.sqlite") as history:
        history.extend(Interval(T16 + 60.0 * m, 700.0, 700.0 / 60, 12, True,
                                commitment_kw=150.0 if m < 30 else 300.0, plan_version=3)
                       for m in range(60))
        followed, source = followed_commitment(history, WINDOW)
        assert followed is not None and "plan v3" in source
        assert_allclose(followed(np.array([T16 + 600.0, T16 + 2700.0])), [150.0, 300.0])
        assert dispatched_days(history, EventWindow(EVENT_DAY + dt.timedelta(days=7),
                                                    16 * 3600.0, 17 * 3600.0)) == {EVENT_DAY}
        empty = EventWindow(EVENT_DAY + dt.timedelta(days=1), 16 * 3600.0, 17 * 3600.0)
        assert followed_commitment(history, empty)[0] is None
