"""The recovery on the simulated campus: cap held, comfort back when predicted (issue 13)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from campus_time import scenario_schedule

from edge_agent.core.recovery import RecoveryChoice
from edge_agent.core.schedule import CommitmentSchedule
from leader_console.planning.preview import preview
from leader_console.simulation.kpi import event_kpis
from leader_console.simulation.rebound import plan_recovery, snap_back
from leader_console.simulation.simulate import Campus, SimulationOptions, SimulationResult, simulate


def with_choice(schedule: CommitmentSchedule, **choice: Any) -> CommitmentSchedule:
    return schedule.model_copy(update={"recovery": RecoveryChoice(**choice)})


def run(campus: Campus, schedule: CommitmentSchedule, **options: Any
        ) -> tuple[SimulationResult, dict[str, Any]]:
    result = simulate(campus, schedule, SimulationOptions(**options))
    return result, event_kpis(result)


@pytest.fixture(scope="module")
def scenario_c(campus: Campus) -> tuple[SimulationResult, dict[str, Any]]:
    return run(campus, scenario_schedule("C"))


def test_default_cap_is_held_and_comfort_returns_when_predicted(
        scenario_c: tuple[SimulationResult, dict[str, Any]]) -> None:
    result, kpis = scenario_c
    rec = kpis["recovery"]
    assert rec["cap_kw"] == 250.0  # half of the 500 kW peak
    assert 0.95 * rec["cap_kw"] <= rec["rebound_peak_kw"] <= rec["cap_kw"]
    predicted = rec["predicted_time_to_comfort_s"]
    assert 3600 < predicted < 4 * 3600
    assert abs(rec["time_to_comfort_s"] - predicted) <= 0.1 * predicted
    assert rec["comfort_gap_end"] <= rec["tolerance"]
    assert rec["comfort_spread_max"] < 0.005  # evenly: the consensus takes everyone along
    assert rec["tracking_rms_kw"] < 0.02 * rec["cap_kw"]  # the rebound follows its plan
    # at the predicted time every building is back within tolerance of its pre-event ε
    k = np.searchsorted(result.time, result.schedule.end_s + 1.1 * predicted)
    pre = result.comfort_index[result.time < result.schedule.start_s][-1]
    assert np.abs(result.comfort_index[k] - pre).max() <= rec["tolerance"]
    # the event itself is tracked as before
    assert kpis["commitment"]["rms_error_pct"] < 0.5


def test_without_recovery_comfort_stays_up_and_the_snap_back_peaks(
        campus: Campus, scenario_c: tuple[SimulationResult, dict[str, Any]]) -> None:
    result, kpis = scenario_c
    _, off = run(campus, with_choice(scenario_schedule("C"), enabled=False))
    assert not off["recovery"]["enabled"]
    assert off["recovery"]["time_to_comfort_s"] is None  # 30 min later ε is still ~0.58
    assert off["recovery"]["comfort_gap_end"] > 0.07
    assert off["recovery"]["rebound_peak_kw"] < 20.0  # back to baseline power, no rebound
    snap = snap_back(result)
    assert snap["rebound_peak_kw"] > 4 * kpis["recovery"]["rebound_peak_kw"]
    assert snap["time_to_comfort_s"] < kpis["recovery"]["time_to_comfort_s"]


def test_recover_by_time_sets_the_cap_and_is_met(campus: Campus) -> None:
    schedule = with_choice(scenario_schedule("A"), within_s=3600.0)
    plan = plan_recovery(schedule, campus.params, campus.leader, campus.ambient)
    assert plan.feasible and 150.0 < plan.cap_kw < plan.max_cap_kw
    assert abs(plan.time_to_comfort_s - 3600.0) < 1.0
    _, kpis = run(campus, schedule)
    rec = kpis["recovery"]
    assert rec["rebound_peak_kw"] <= plan.cap_kw
    assert abs(rec["time_to_comfort_s"] - 3600.0) <= 360.0


def test_impossible_pairs_are_refused(campus: Campus) -> None:
    c = scenario_schedule("C")
    pair = plan_recovery(with_choice(c, cap_kw=250.0, within_s=7200.0), campus.params,
                         campus.leader, campus.ambient)
    assert not pair.feasible and "needs more than the cap of 250 kW" in pair.problem
    ok = plan_recovery(with_choice(c, cap_kw=250.0, within_s=3 * 3600.0), campus.params,
                       campus.leader, campus.ambient)
    assert ok.feasible
    huge = plan_recovery(with_choice(c, cap_kw=2000.0), campus.params, campus.leader,
                         campus.ambient)
    assert not huge.feasible and "more than the campus can draw" in huge.problem
    assert "B1" in huge.problem  # the building that reaches its rated power first
    fast = with_choice(c, within_s=600.0)
    refused = preview(campus, fast)
    assert not refused.feasible and refused.within_ceiling and refused.reason
