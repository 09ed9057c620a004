"""Buildings at rated power on a hot day: the ceiling, the preview and the run know (issue 13)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest
from campus_files import heat_wave_file
from campus_time import at, scenario_schedule

from edge_agent.config.campus import CampusConfig, parse_campus
from edge_agent.core import saturation
from edge_agent.core.recovery import RecoveryChoice
from edge_agent.core.schedule import CommitmentSchedule
from leader_console.planning.feasibility import feasibility
from leader_console.planning.preview import preview
from leader_console.simulation.kpi import event_kpis
from leader_console.simulation.simulate import Campus, SimulationOptions, simulate


@pytest.fixture(scope="module")
def hot(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Campus]:
    path = heat_wave_file(tmp_path_factory.mktemp("heat"))
    with path.open("rb") as handle:
        return path, Campus.from_config(parse_campus(tomllib.load(handle)))


def test_thresholds_hysteresis_and_who_is_cut_off(campus: Campus) -> None:
    params, graph = campus.params, campus.graph
    b3, b4, b5 = 3, 4, 5
    # baseline n(θ − θset)/(ηR) reaches n·rated at θset + ηR·rated: B4 24 + 12.5, B3 25 + 12.5
    assert list(np.flatnonzero(saturation.saturated(params, 36.4))) == []
    assert list(np.flatnonzero(saturation.saturated(params, 36.5))) == [b4]
    assert list(np.flatnonzero(saturation.saturated(params, 37.5))) == [b3, b4]
    state = saturation.update(np.zeros(6, dtype=bool), params, 36.6)
    assert state[b4]
    assert saturation.update(state, params, 36.4)[b4]  # 98 % of rated: still saturated
    assert not saturation.update(state, params, 36.0)[b4]  # released
    following, hot, lost = saturation.participating(params, 37.0, graph.source, graph.target,
                                                    graph.leader)
    assert list(np.flatnonzero(hot)) == [b4] and list(np.flatnonzero(lost)) == [b5]
    assert list(np.flatnonzero(following)) == [0, 1, 2, 3]


def test_ceiling_at_38_degc_refuses_600_kw_and_names_the_saturated(hot: tuple[Path, Campus]
                                                                     ) -> None:
    _, campus = hot
    request = CommitmentSchedule.request(600.0, 16 * 3600.0, 3600.0)
    edges = (campus.graph.source, campus.graph.target)
    check = feasibility(request, campus.params, campus.leader, campus.ambient, edges=edges)
    assert not check.feasible
    assert check.saturated == ("B3", "B4") and check.cut_off == ("B5",)
    assert "B4" in check.saturation_note()
    assert 300.0 < check.ceiling_kw < 600.0
    # what the buildings that still follow can carry is accepted
    assert feasibility(request.scaled(0.5), campus.params, campus.leader, campus.ambient,
                       edges=edges).feasible
    # without the graph only the saturated drop out: B5 is counted, the ceiling is higher
    no_graph = feasibility(request, campus.params, campus.leader, campus.ambient)
    assert no_graph.saturated == ("B3", "B4") and no_graph.cut_off == ()
    assert no_graph.ceiling_kw >= check.ceiling_kw


def test_the_accepted_commitment_is_met_at_38_degc(hot: tuple[Path, Campus]) -> None:
    _, campus = hot
    # recovery off here: at 38 °C the campus can draw only ~28 kW above baseline, so the
    # default recovery takes six hours to simulate (tests/integration/test_heat_wave_cli.py)
    schedule = scenario_schedule("A").model_copy(update={"recovery": RecoveryChoice(enabled=False)})
    assert preview(campus, schedule).feasible
    result = simulate(campus, schedule, SimulationOptions(sensor_noise=0.01))
    kpis = event_kpis(result, "A")
    assert kpis["commitment"]["rms_error_pct"] < 1.0, kpis["commitment"]
    shares = {b: v["reduction_share"] for b, v in kpis["buildings"].items()}
    assert abs(shares["B3"]) < 0.01 and abs(shares["B4"]) < 0.01 and abs(shares["B5"]) < 0.01


def test_the_leaders_generator_asks_who_follows_for_each_plan(tmp_path: Path) -> None:
    """The edge agent's leader builds its generator with saturation.for_campus: on a day that
    heats up to 38 °C, a plan at night is shared by everyone, one in the afternoon by B0–B2."""
    from edge_agent.config.campus import load_campus
    from edge_agent.core.trajectory import TrajectoryGenerator

    path = heat_wave_file(tmp_path)
    path.write_text(path.read_text().replace(
        'profile = [{ time = "00:00", temperature = "38.0 degC" }]',
        'profile = [{ time = "00:00", temperature = "30.0 degC" },\n'
        '           { time = "12:00", temperature = "38.0 degC" }]'))
    config = load_campus(path)
    campus = Campus.from_config(config)
    night = CommitmentSchedule.request(100.0, at("01:00"), 3600.0)
    generator = TrajectoryGenerator(night, campus.params, campus.leader, 5.0,
                                    following_for=saturation.for_campus(config))
    flexibility = campus.params.flexibility
    assert generator.aggregate.slope_capacity == pytest.approx(float(np.sum(flexibility)))
    generator.replace_schedule(scenario_schedule("A"))  # 16:00, 38 °C
    assert generator.aggregate.slope_capacity == pytest.approx(float(np.sum(flexibility[:3])))



def test_the_leaders_live_count_follows_its_ambient_readings(campus_config: CampusConfig,
                                                            campus: Campus) -> None:
    """What the edge agent's leader runs outside the paper's mode (saturation.Participation
    in its generator): the sums change at the reading that saturates B3 and B4 (B5 cut off
    behind B4), hold without a reading (a resumed leader's missed ticks), and come back only
    below the release threshold (hysteresis)."""
    from edge_agent.core.trajectory import TrajectoryGenerator

    participation = saturation.Participation.of_campus(campus_config)
    generator = TrajectoryGenerator(scenario_schedule("A"), campus.params, campus.leader, 5.0,
                                    participation=participation)
    flexibility = campus.params.flexibility
    t = at("16:00")
    generator.reference(t, ambient=30.0)
    assert generator.aggregate.slope_capacity == pytest.approx(float(np.sum(flexibility)))
    generator.reference(t + 5.0, ambient=38.0)
    assert generator.aggregate.slope_capacity == pytest.approx(float(np.sum(flexibility[:3])))
    assert list(np.flatnonzero(participation.cut_off)) == [5]
    generator.reference(t + 10.0)  # no reading: held
    assert generator.aggregate.slope_capacity == pytest.approx(float(np.sum(flexibility[:3])))
    generator.reference(t + 15.0, ambient=36.3)  # B3 released (< 37.25), B4 not (> 36.25)
    assert generator.aggregate.slope_capacity == pytest.approx(float(np.sum(flexibility[:4])))
    generator.reference(t + 20.0, ambient=36.2)
    assert generator.aggregate.slope_capacity == pytest.approx(float(np.sum(flexibility)))
