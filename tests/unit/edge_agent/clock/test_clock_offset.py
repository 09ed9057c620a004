"""Clock offsets estimated from envelopes' wall times."""

from __future__ import annotations

import time

import pytest

from edge_agent.clock.offset import OffsetEstimator, apply_injected_offset


def test_largest_difference_over_the_window_estimates_the_offset() -> None:
    estimator = OffsetEstimator(window=4, warn_s=0.2)
    # B3's clock is 0.5 s ahead; latencies 10, 3, 40, 7 ms
    for latency in (0.010, 0.003, 0.040, 0.007):
        estimator.observe("B3", 1000.5, 1000.0 + latency)
    estimator.observe("B1", 1000.0, 1000.002)  # in sync, 2 ms latency
    assert estimator.offset("B3") == pytest.approx(0.497)
    assert estimator.offset("B1") == pytest.approx(-0.002)
    assert estimator.offset("B9") is None
    assert set(estimator.flagged()) == {"B3"}
    # the window forgets: after four in-sync messages B3 is no longer flagged
    for _ in range(4):
        estimator.observe("B3", 2000.0, 2000.004)
    assert estimator.offset("B3") == pytest.approx(-0.004)
    assert estimator.flagged() == {}


def test_non_finite_times_are_ignored() -> None:
    estimator = OffsetEstimator()
    estimator.observe("B1", float("nan"), 1.0)
    assert estimator.offsets() == {}


def test_injected_offset_shifts_time(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(time, "time", time.time)  # restored after the test
    assert apply_injected_offset({}) == 0.0
    before = time.time()
    assert apply_injected_offset({"CAMPUS_DR_TEST_CLOCK_OFFSET_S": "30"}) == 30.0
    assert time.time() - before == pytest.approx(30.0, abs=1.0)
    with pytest.raises(ValueError):
        apply_injected_offset({"CAMPUS_DR_TEST_CLOCK_OFFSET_S": "inf"})


def test_a_process_whose_clock_is_off_against_its_peers_says_so_loudly() -> None:
    import logging

    from edge_agent.clock.offset import ClockAlarm

    estimator = OffsetEstimator(window=4, warn_s=0.2)
    alarm = ClockAlarm(estimator, period_wall_s=5.0, repeat_s=600.0)  # limit 0.5 s
    assert alarm.check(0.0) is None  # no peer yet
    # this host is 0.8 s ahead: every peer's message seems to come from 0.8 s in the past
    for peer in ("B1", "B2", "B3"):
        estimator.observe(peer, 1000.0, 1000.8 + 0.004)
    level, line = alarm.check(10.0) or (0, "")
    assert level == logging.ERROR and "CLOCK OFF" in line and "+0.80 s" in line
    assert "3 peers" in line and "early" in line
    assert alarm.check(11.0) is None  # said once ...
    assert alarm.check(611.0) is not None  # ... and again after repeat_s while it lasts
    for peer in ("B1", "B2", "B3"):
        for _ in range(4):
            estimator.observe(peer, 2000.0, 2000.003)
    level, line = alarm.check(612.0) or (0, "")
    assert level == logging.WARNING and "back within ±0.5 s" in line
    assert alarm.check(613.0) is None


def test_one_peer_off_does_not_make_the_median_host_off() -> None:
    from edge_agent.clock.offset import ClockAlarm

    estimator = OffsetEstimator(window=4, warn_s=0.2)
    alarm = ClockAlarm(estimator, period_wall_s=5.0)
    estimator.observe("B1", 1000.0, 1000.004)
    estimator.observe("B2", 1000.0, 1000.003)
    estimator.observe("B3", 1003.0, 1000.003)  # B3's own clock is 3 s ahead
    assert alarm.check(0.0) is None
    assert set(estimator.flagged()) == {"B3"}  # status names B3 instead
