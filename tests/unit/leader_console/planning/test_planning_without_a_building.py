"""Planning without an excluded building (issue 22 item 4): the others carry the commitment.

Hand-computed sums of Table 1 without B3 (docs/design.md, "From the commitment to the
leader's trajectory"): 1/|b_i| = 2·Δθ_i·C_i·n_i/η and |a_i|/|b_i| = 2·Δθ_i·n_i/(η·R_i), so

    S_b = (5.76 + 10.368 + 3.6 + 6.912 + 3.168)·10⁶ kW·s = 29.808·10⁶ kW·s   (B3's 3.024 out)
    S_a = 320/3 + 153.6 + 64 + 192 + 200/3.5 kW = 573.4095 kW               (B3's 112 out)
"""

from __future__ import annotations

import numpy as np
import pytest
from campus_time import at, scenario_schedule
from numpy.testing import assert_allclose

from edge_agent.core.saturation import participating
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.trajectory import CampusAggregate, TrajectoryGenerator
from leader_console.planning.feasibility import feasibility
from leader_console.simulation.simulate import Campus, SimulationOptions, simulate

FLEX = np.array([5.76e6, 10.368e6, 3.6e6, 3.024e6, 6.912e6, 3.168e6])  # 1/|b_i| [kW·s]
DECAY = np.array([320 / 3, 153.6, 64.0, 112.0, 192.0, 200 / 3.5])  # |a_i|/|b_i| [kW]
WITHOUT_B3 = np.array([True, True, True, False, True, True])


def test_the_sums_leave_the_excluded_building_out(campus: Campus) -> None:
    model = campus.params
    assert_allclose(model.flexibility, FLEX, rtol=1e-12)
    assert_allclose(np.abs(model.a) * model.flexibility, DECAY, rtol=1e-12)
    aggregate = CampusAggregate.from_model(model, 0, WITHOUT_B3)
    assert_allclose(aggregate.slope_capacity, 29.808e6, rtol=1e-12)
    assert_allclose(aggregate.decay_capacity, 573.4095238, rtol=1e-9)


def test_the_other_five_carry_the_commitment_in_hand_computed_shares(campus: Campus) -> None:
    """On the 300 kW plateau, ξ0 = (R − S_a(ε0 − ½))/S_b over the five, and building i
    sheds (ξ0 + |a_i|(ε0 − ½))/|b_i|: B3 nothing, the five together exactly R."""
    model = campus.params
    schedule = scenario_schedule("A")
    generator = TrajectoryGenerator(schedule, model, 0, 5.0, following=WITHOUT_B3)
    for t in np.arange(schedule.start_s - 300.0, at("16:30"), 5.0):
        reference = generator.reference(float(t))
    epsilon, xi = reference.comfort_index, reference.comfort_rate
    assert epsilon > 0.5  # the campus has warmed on the plateau
    s_a, s_b = 573.4095238095, 29.808e6
    assert_allclose(xi, (300.0 - s_a * (epsilon - 0.5)) / s_b, rtol=1e-9)
    hand = np.where(WITHOUT_B3, FLEX * xi + DECAY * (epsilon - 0.5), 0.0)
    shares = np.where(WITHOUT_B3, model.reduction_for_state(epsilon, xi), 0.0)
    assert_allclose(shares, hand, rtol=1e-9)
    assert_allclose(shares.sum(), 300.0, rtol=1e-9)
    # each carries more than with all six (B3's 3.024/32.832 of the slope term shared out)
    everyone = TrajectoryGenerator(schedule, model, 0, 5.0)
    for t in np.arange(schedule.start_s - 300.0, at("16:30"), 5.0):
        reference_all = everyone.reference(float(t))
    with_b3 = model.reduction_for_state(reference_all.comfort_index, reference_all.comfort_rate)
    assert np.all(shares[WITHOUT_B3] > with_b3[WITHOUT_B3])


def test_excluding_a_building_cuts_off_those_behind_it(campus: Campus) -> None:
    """B3 hears only B1: B1 excluded leaves B3 no live source (it returns to baseline and is
    counted out too); B4 still hears B2, B5 hears B4."""
    graph = campus.graph
    excluded = np.array([False, True, False, False, False, False])
    following, hot, lost = participating(campus.params, 30.0, graph.source, graph.target,
                                         graph.leader, excluded)
    assert not hot.any()
    assert list(lost) == [False, False, False, True, False, False]
    assert list(following) == [True, False, True, False, True, True]


def test_the_ceiling_without_a_building_is_lower_and_names_it(campus: Campus) -> None:
    schedule = scenario_schedule("A")
    mask = ~WITHOUT_B3
    everyone = feasibility(schedule, campus.params, 0, campus.ambient,
                           edges=(campus.graph.source, campus.graph.target))
    without = feasibility(schedule, campus.params, 0, campus.ambient,
                          edges=(campus.graph.source, campus.graph.target), excluded=mask)
    assert without.excluded == ("B3",) and everyone.excluded == ()
    # the ceiling is linear in what follows: B1 binds (zero power) in both, its share of a
    # unit commitment grows as the sums lose B3, so the ceiling drops by about B3's share
    assert without.binding_building == everyone.binding_building == "B1"
    assert 0.85 * everyone.ceiling_kw < without.ceiling_kw < 0.95 * everyone.ceiling_kw
    assert without.feasible  # 300 kW is still within it
    too_much = CommitmentSchedule.request(540.0, at("16:00"), 3600.0)
    assert feasibility(too_much, campus.params, 0, campus.ambient,
                       edges=(campus.graph.source, campus.graph.target)).feasible
    assert not feasibility(too_much, campus.params, 0, campus.ambient,
                           edges=(campus.graph.source, campus.graph.target),
                           excluded=mask).feasible


def test_the_simulated_campus_runs_without_the_building(campus: Campus) -> None:
    """The preview's simulator: B3 holds its baseline throughout; the five deliver the
    commitment on the plateau, each close to its hand-computed share."""
    schedule = CommitmentSchedule.request(300.0, at("16:00"), 1200.0, ramp_s=300.0)
    result = simulate(campus.without(("B3",)), schedule, SimulationOptions(
        sensor_noise=0.0, quantization=0.0, lead_s=300.0, tail_s=300.0,
        follow_recovery=False))
    reduction = result.counterfactual - result.power
    assert_allclose(reduction[:, 3], 0.0, atol=1e-9)  # B3: its baseline, no shed
    plateau = (result.time >= at("16:10")) & (result.time < at("16:20"))
    delivered = reduction[plateau].sum(axis=1)
    assert_allclose(np.sqrt(np.mean((delivered - 300.0) ** 2)), 0.0, atol=0.02 * 300.0)
    epsilon, xi = result.reference[plateau, 0], result.reference[plateau, 1]
    hand = FLEX[None, :] * xi[:, None] + DECAY[None, :] * (epsilon[:, None] - 0.5)
    assert_allclose(reduction[plateau][:, WITHOUT_B3].mean(axis=0),
                    hand[:, WITHOUT_B3].mean(axis=0), rtol=0.03)


def test_an_unknown_building_is_refused(campus: Campus) -> None:
    with pytest.raises(ValueError, match="unknown building"):
        campus.without(("B9",))
