"""One truth for saturation (issue 20 item 4): the ambient rises from 35 °C at 16:00 to 37 °C at
17:00 during a 150 kW event; B4 saturates at 16:45 and B5 is cut off behind it.  The leader's
sums, the buildings and the ceiling/preview must agree on who follows, tick by tick."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from campus_files import rising_heat_file
from campus_time import at

from edge_agent.config.campus import parse_campus
from edge_agent.core import saturation
from edge_agent.core.recovery import RecoveryChoice
from edge_agent.core.schedule import CommitmentSchedule
from leader_console.planning.feasibility import feasibility
from leader_console.planning.preview import preview
from leader_console.simulation.kpi import event_kpis
from leader_console.simulation.simulate import (
    Campus,
    SimulationOptions,
    SimulationResult,
    simulate,
)

B4, B5 = 4, 5


@pytest.fixture(scope="module")
def rising(tmp_path_factory: pytest.TempPathFactory) -> Campus:
    path = rising_heat_file(tmp_path_factory.mktemp("rising"))
    with path.open("rb") as handle:
        return Campus.from_config(parse_campus(tomllib.load(handle)))


def event(kw: float = 150.0) -> CommitmentSchedule:
    """Scenario A's shape (16:00–17:00, 5 min ramps) at ``kw``; recovery off (a shorter run)."""
    return CommitmentSchedule.request(kw, at("16:00"), 3600.0).model_copy(
        update={"recovery": RecoveryChoice(enabled=False)})


@pytest.fixture(scope="module")
def runs(rising: Campus) -> dict[str, SimulationResult]:
    return {mode: simulate(rising, event(), SimulationOptions(mode=mode))
            for mode in ("meter", "meter-campus")}


@pytest.mark.parametrize("mode", ["meter", "meter-campus"])
def test_150_kw_is_met_within_3_percent_as_b4_saturates_mid_event(
        runs: dict[str, SimulationResult], mode: str) -> None:
    result = runs[mode]
    commitment = event_kpis(result, "custom")["commitment"]
    # before: meter 36.7 % RMS (B4 counted out from 16:00, still shedding until 16:45), the
    # default mode 10.2 % RMS, max 42 kW
    assert commitment["rms_error_pct"] <= 3.0, commitment
    assert commitment["max_error_kw"] < 0.1 * 150.0, commitment
    t = result.time
    assert result.saturated[t < at("16:44"), B4].sum() == 0
    assert result.saturated[t >= at("16:46"), B4].all()


@pytest.mark.parametrize("mode", ["meter", "meter-campus"])
def test_the_leader_counts_who_follows_tick_by_tick(runs: dict[str, SimulationResult],
                                                    mode: str) -> None:
    result = runs[mode]
    graph = result.campus.graph
    # the leader leaves out exactly who is saturated at this tick and who is cut off behind
    expected = np.array([~s & ~saturation.cut_off(s, graph.source, graph.target, graph.leader)
                         for s in result.saturated])
    assert np.array_equal(result.counted, expected)
    switches = np.flatnonzero(np.any(result.counted[1:] != result.counted[:-1], axis=1)) + 1
    assert len(switches) == 1  # once, at B4's saturation (it is released after the run)
    k = int(switches[0])
    assert result.saturated[k, B4] and not result.saturated[k - 1, B4]
    assert not result.counted[k, B4] and not result.counted[k, B5]
    # B5 hears B4's following = 0 one tick later (published one step earlier, as over a net)
    assert not result.isolated[k, B5] and result.isolated[k + 1:, B5][:10].all()
    assert 16.74 < (result.time[k] - at("00:00")) / 3600 < 16.76


def test_the_ceiling_and_the_preview_agree(rising: Campus, runs: dict[str, SimulationResult]
                                           ) -> None:
    edges = (rising.graph.source, rising.graph.target)
    check = feasibility(event(), rising.params, rising.leader, rising.ambient, edges=edges)
    # who saturates, when the leader will count them out: mid-event, not from its start
    assert check.saturated == ("B4",) and check.cut_off == ("B5",)
    assert check.feasible and check.ceiling_kw > 150.0
    shown = preview(rising, event())
    assert shown.feasible and shown.predicted_rms_error_kw <= 0.03 * 150.0
    below = preview(rising, event(0.9 * check.ceiling_kw))
    assert below.feasible and below.predicted_rms_error_kw <= 0.03 * 0.9 * check.ceiling_kw
    # above the ceiling the preview refuses, and the binding building's limit is real in the
    # simulation the preview runs: it ramps at its limit where the ceiling said it binds
    above = event(1.3 * check.ceiling_kw)
    assert not preview(rising, above).feasible
    result = simulate(rising, above, SimulationOptions(mode="meter-campus", sensor_noise=0.0))
    b = rising.params.ids.index(check.binding_building)
    near = np.abs(result.time - check.binding_time_s) <= 120.0
    assert check.binding_limit == "ramp limit"
    assert np.max(np.abs(result.ramp[near, b])) >= 0.999 * rising.params.ramp_limit[b]
