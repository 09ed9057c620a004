"""The simulated multi-day history: weather per day, the event, the stored counterfactual."""

from __future__ import annotations

import dataclasses
import datetime as dt
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from edge_agent.core.schedule import SCENARIOS
from edge_agent.meter.history import MeterHistory
from leader_console.settlement.history_sim import (
    HistoryOptions,
    day_ambient,
    history_days,
    no_event_load,
    simulate_history,
    write_history,
)
from leader_console.simulation.simulate import Campus

EVENT_DAY = dt.date(2026, 7, 15)


def test_history_days_are_business_days_ending_with_the_event() -> None:
    days = history_days(HistoryOptions(days=11, event_day=EVENT_DAY))
    assert days[-1] == EVENT_DAY and len(days) == 11
    assert all(d.weekday() < 5 for d in days) and days[0] == dt.date(2026, 7, 1)
    calendar = history_days(HistoryOptions(days=11, event_day=EVENT_DAY, weekends=True))
    assert calendar[0] == dt.date(2026, 7, 5)


def test_day_ambient_moves_the_peak_and_keeps_the_coldest_point(campus: Campus) -> None:
    hot = day_ambient(campus.ambient, 33.0)
    assert_allclose(hot.temperatures.max(), 33.0)
    assert_allclose(hot.temperatures.min(), campus.ambient.temperatures.min())


def test_no_event_load_is_the_models_clipped_baseline_power(campus: Campus) -> None:
    load, theta = no_event_load(campus, campus.ambient, EVENT_DAY)
    minute = 16 * 60  # 16:00–16:01 at 30 °C: Σ n(θ − θset)/(ηR) over Table 1
    expected = sum(n * (30.0 - s) / (2.5 * r) for n, s, r in
                   [(100, 25, 1.5), (80, 23, 1.25), (100, 24, 1.25), (70, 25, 1.0),
                    (80, 24, 1.0), (100, 23, 1.4)])
    assert_allclose(theta[minute], 30.0)
    assert_allclose(load[minute], expected, rtol=1e-9)
    assert load.min() == 0.0  # a cool night: no cooling, never negative


def test_event_day_is_the_counterfactual_minus_the_simulated_reduction(campus: Campus) -> None:
    schedule = SCENARIOS["A"].on(campus.calendar, EVENT_DAY)  # 300 kW 16:00–17:00, 5 min ramps
    quiet = HistoryOptions(days=3, event_day=EVENT_DAY, day_noise=0.0, slow_noise=0.0,
                           white_noise=0.0, peak_std_c=0.0)
    sim = simulate_history(campus, schedule, quiet)
    truth, metered = sim.counterfactual_kw, sim.metered_kw[-1]
    reduction = truth - metered
    assert_allclose(reduction[:15 * 60 + 45], 0.0, atol=1e-9)  # before the simulated span
    settled = reduction[16 * 60 + 10:17 * 60]
    assert abs(settled.mean() - 300.0) < 0.02 * 300.0
    # without noise or weather spread every day is the same day
    assert_allclose(sim.metered_kw[0], truth, rtol=1e-12)
    noisy = simulate_history(campus, schedule, dataclasses.replace(quiet, seed=1,
                                                                   day_noise=0.01))
    assert not np.allclose(noisy.metered_kw[0], noisy.metered_kw[1])


def test_written_history_holds_the_days_and_the_truth(campus: Campus, tmp_path: Path) -> None:
    schedule = SCENARIOS["A"].on(campus.calendar, EVENT_DAY)
    sim = simulate_history(campus, schedule, HistoryOptions(days=4, event_day=EVENT_DAY))
    path = tmp_path / "h.sqlite"
    with MeterHistory(path) as history:
        assert write_history(history, sim, 5.0, campus) == 4 * 1440
    with MeterHistory(path, readonly=True) as history:
        start = campus.calendar.midnight(EVENT_DAY)
        rows = history.read(start + 16 * 3600.0, start + 16 * 3600.0 + 60.0)
        assert rows[0].samples == 12 and rows[0].complete and rows[0].ambient_c is not None
        assert_allclose(rows[0].mean_kw, sim.metered_kw[-1][16 * 60])
        truth = history.counterfactual(start, start + 86400.0)
        assert_allclose(truth.mean_kw, sim.counterfactual_kw)
        # as the campus meter does: what the leader followed, each minute of the event day
        dispatched = history.dispatched(start - 3 * 86400.0, start + 86400.0)
        assert {campus.calendar.day_of(s) for s, _, _ in dispatched} == {EVENT_DAY}
        assert {v for _, _, v in dispatched} == {1}
        levels = [kw for s, kw, _ in dispatched if start + 16.5 * 3600 <= s < start + 17 * 3600]
        assert_allclose(levels, 300.0)
        assert history.event_days() == {}


def test_weekend_days_draw_less_when_included(campus: Campus) -> None:
    schedule = SCENARIOS["A"].on(campus.calendar, EVENT_DAY)
    quiet = HistoryOptions(days=7, event_day=EVENT_DAY, weekends=True, day_noise=0.0,
                           slow_noise=0.0, white_noise=0.0, peak_std_c=0.0)
    sim = simulate_history(campus, schedule, quiet)
    saturday = sim.days.index(dt.date(2026, 7, 11))
    assert_allclose(sim.metered_kw[saturday], 0.85 * sim.metered_kw[saturday - 1])


def test_several_events_each_on_its_day(campus: Campus, tmp_path: Path) -> None:
    days = (dt.date(2026, 7, 13), EVENT_DAY)
    schedules = [SCENARIOS["A"].on(campus.calendar, d) for d in days]
    sim = simulate_history(campus, schedules, HistoryOptions(days=4, event_day=EVENT_DAY))
    assert set(sim.events) == set(sim.counterfactuals) == set(days)
    for d in days:
        reduction = sim.counterfactuals[d] - sim.metered_kw[sim.days.index(d)]
        assert abs(reduction[16 * 60 + 10:17 * 60].mean() - 300.0) < 6.0
    with MeterHistory(tmp_path / "h.sqlite") as history:
        write_history(history, sim, 5.0, campus)
        dispatched = history.dispatched(0.0, 4e9)
    assert {(campus.calendar.day_of(s), v) for s, _, v in dispatched} == {(days[0], 1),
                                                                           (days[1], 2)}
    with pytest.raises(ValueError, match="each event on its own day"):
        simulate_history(campus, [schedules[0], schedules[0]], HistoryOptions(
            days=4, event_day=EVENT_DAY))
