"""CAISO 10-in-10 and PJM High-4-of-5 against hand-computed examples."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from edge_agent.clock.calendar import UTC
from edge_agent.meter.history import Interval, MeterHistory
from leader_console.settlement.baseline import (
    BaselineError,
    DayLoads,
    EventWindow,
    baseline,
    compute_baseline,
    high_4_of_5,
    window_baseline,
)

midnight = UTC.midnight  # these tests check the rules on a UTC campus

EVENT_DAY = dt.date(2026, 7, 15)  # a Wednesday
WINDOW = EventWindow(EVENT_DAY, 16 * 3600.0, 17 * 3600.0)  # adjustment window 12:00–15:00


def _weekdays_before(day: dt.date, n: int) -> list[dt.date]:
    out, d = [], day
    while len(out) < n:
        d -= dt.timedelta(days=1)
        if d.weekday() < 5:
            out.append(d)
    return out  # most recent first


def _profile(adjust_kw: float, event_kw: float) -> np.ndarray:
    """A day at ``adjust_kw`` except ``event_kw`` during 16:00–17:00."""
    kw = np.full(1440, adjust_kw)
    kw[16 * 60:17 * 60] = event_kw
    return kw


def _loads(rows: dict[dt.date, np.ndarray]) -> DayLoads:
    days = tuple(sorted(rows))
    return DayLoads(days, np.array([rows[d] for d in days]))


def test_caiso_averages_the_ten_most_recent_weekdays_and_scales_by_the_day_of_ratio() -> None:
    recent = _weekdays_before(EVENT_DAY, 12)
    rows = {d: _profile(100.0 + k, 100.0 + k) for k, d in enumerate(recent[:10])}  # 100 … 109
    rows |= {d: _profile(500.0, 500.0) for d in recent[10:]}  # older: not selected
    rows[dt.date(2026, 7, 12)] = _profile(900.0, 900.0)  # a Sunday: never similar
    rows[dt.date(2026, 7, 11)] = _profile(900.0, 900.0)  # a Saturday
    # the day of the event: 114.95 kW in 12:00–15:00 → ratio 114.95 / 104.5 = 1.1
    result = compute_baseline(_loads(rows), _profile(114.95, 50.0), WINDOW, "caiso-10in10")
    assert result.selected == tuple(recent[:10])
    assert_allclose(result.unadjusted_kw, np.full(60, 104.5))
    assert_allclose(result.adjustment, 1.1)
    assert_allclose(result.kw, np.full(60, 114.95))
    assert not result.capped
    assert result.excluded[dt.date(2026, 7, 12)] == "weekend"
    assert_allclose(result.minutes_s[[0, -1]], [16 * 3600, 16 * 3600 + 59 * 60])


def test_caiso_day_of_ratio_is_capped_at_20_percent_either_way() -> None:
    recent = _weekdays_before(EVENT_DAY, 10)
    rows = {d: _profile(100.0, 200.0) for d in recent}
    up = compute_baseline(_loads(rows), _profile(150.0, 0.0), WINDOW, "caiso-10in10")
    assert_allclose([up.uncapped_adjustment, up.adjustment], [1.5, 1.2])
    assert_allclose(up.kw, np.full(60, 240.0))
    assert up.capped
    down = compute_baseline(_loads(rows), _profile(50.0, 0.0), WINDOW, "caiso-10in10")
    assert_allclose([down.uncapped_adjustment, down.adjustment], [0.5, 0.8])
    assert_allclose(down.kw, np.full(60, 160.0))


def test_event_days_and_days_with_missing_data_are_skipped_for_earlier_ones() -> None:
    recent = _weekdays_before(EVENT_DAY, 12)
    rows = {d: _profile(100.0, 100.0) for d in recent}
    rows[recent[0]] = _profile(100.0, 400.0)  # an earlier DR event day
    gap = _profile(100.0, 100.0)
    gap[16 * 60 + 30] = np.nan  # one minute missing in the event window
    rows[recent[1]] = gap
    result = compute_baseline(_loads(rows), _profile(100.0, 0.0), WINDOW, "caiso-10in10",
                              event_days=[recent[0]])
    assert result.selected == tuple(recent[2:12])
    assert result.excluded[recent[0]] == "event day"
    assert "missing data" in result.excluded[recent[1]]
    assert_allclose(result.kw, np.full(60, 100.0))


def test_too_few_days_is_a_one_line_error() -> None:
    rows = {d: _profile(100.0, 100.0) for d in _weekdays_before(EVENT_DAY, 9)}
    with pytest.raises(BaselineError, match=r"caiso-10in10 needs 10 similar days before "
                                            r"2026-07-15 within 45 days; the history has 9"):
        compute_baseline(_loads(rows), _profile(100.0, 0.0), WINDOW, "caiso-10in10")
    rows = {d: _profile(100.0, 100.0) for d in _weekdays_before(EVENT_DAY, 4)}
    with pytest.raises(BaselineError, match="pjm-high4of5 needs 5"):
        compute_baseline(_loads(rows), _profile(100.0, 0.0), WINDOW, "pjm-high4of5")


def test_pjm_keeps_the_highest_4_of_5_and_adds_the_day_of_difference() -> None:
    recent = _weekdays_before(EVENT_DAY, 6)
    event_kw = [100.0, 120.0, 90.0, 110.0, 130.0, 999.0]  # the 6th is older: not a candidate
    rows = {d: _profile(80.0, e) for d, e in zip(recent, event_kw, strict=True)}
    # highest 4: 100, 120, 110, 130 → 115 kW; adjustment window 80 kW, metered 70 → −10 kW
    result = compute_baseline(_loads(rows), _profile(70.0, 0.0), WINDOW, "pjm-high4of5")
    assert result.selected == (recent[0], recent[1], recent[3], recent[4])
    assert result.excluded[recent[2]] == "not among the highest 4 of 5"
    assert_allclose(result.unadjusted_kw, np.full(60, 115.0))
    assert_allclose(result.adjustment, -10.0)
    assert_allclose(result.kw, np.full(60, 105.0))
    # symmetric: a higher day-of load adds as much, uncapped
    higher = compute_baseline(_loads(rows), _profile(180.0, 0.0), WINDOW, "pjm-high4of5")
    assert_allclose(higher.kw, np.full(60, 215.0))


def test_pjm_replaces_a_low_usage_day_by_the_next_earlier_one() -> None:
    recent = _weekdays_before(EVENT_DAY, 6)
    event_kw = [100.0, 20.0, 100.0, 100.0, 100.0, 140.0]  # 20 < 25 % of the mean 84
    rows = {d: _profile(100.0, e) for d, e in zip(recent, event_kw, strict=True)}
    result = compute_baseline(_loads(rows), _profile(100.0, 0.0), WINDOW, "pjm-high4of5")
    assert "low usage" in result.excluded[recent[1]]
    # candidates now 100, 100, 100, 100, 140: the highest four include 140
    assert recent[5] in result.selected and len(result.selected) == 4
    assert_allclose(result.unadjusted_kw, np.full(60, 110.0))


def test_high_4_of_5_selection() -> None:
    keep, low = high_4_of_5(np.array([5.0, 1.0, 4.0, 3.0, 2.0]))
    assert keep.tolist() == [0, 2, 3, 4] and low.size == 0


def test_bad_windows_and_methods() -> None:
    with pytest.raises(BaselineError, match="before 04:00"):
        EventWindow(EVENT_DAY, 3 * 3600.0, 5 * 3600.0)
    with pytest.raises(BaselineError, match="within one day"):
        EventWindow(EVENT_DAY, 17 * 3600.0, 16 * 3600.0)
    rows = {d: _profile(100.0, 100.0) for d in _weekdays_before(EVENT_DAY, 10)}
    with pytest.raises(BaselineError, match="unknown method 'nyiso'"):
        compute_baseline(_loads(rows), _profile(100.0, 0.0), WINDOW, "nyiso")


def _store(history: MeterHistory, day: dt.date, kw: np.ndarray) -> None:
    start = midnight(day)
    history.extend(Interval(start + 60.0 * m, float(v), float(v) / 60.0, 12, True)
                   for m, v in enumerate(kw) if np.isfinite(v))


def test_baseline_from_a_history_file(tmp_path: Path) -> None:
    recent = _weekdays_before(EVENT_DAY, 10)
    with MeterHistory(tmp_path / "h.sqlite") as history:
        for k, d in enumerate(recent):
            _store(history, d, _profile(100.0, 200.0 + k))  # event window 200 … 209
        _store(history, EVENT_DAY, _profile(110.0, 0.0))  # day-of ratio 1.1
        result = baseline(history, "2026-07-15", "16:00", "17:00", "caiso-10in10")
        assert_allclose(result.kw, np.full(60, 204.5 * 1.1))
        assert window_baseline(history, WINDOW).selected == result.selected
        with pytest.raises(BaselineError, match="outside the history"):
            baseline(history, EVENT_DAY + dt.timedelta(days=1), 16 * 3600.0, 17 * 3600.0)
        history.mark_event_day(recent[0])
        with pytest.raises(BaselineError, match="the history has 9"):
            window_baseline(history, WINDOW, "caiso-10in10")
