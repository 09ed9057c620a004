"""The leader's trajectory: the aggregate ODE and each building's share."""

from __future__ import annotations

import math

import numpy as np
from numpy.testing import assert_allclose

from edge_agent.core.schedule import Change, CommitmentSchedule
from edge_agent.core.trajectory import CampusAggregate, TrajectoryGenerator, leader_trajectory
from leader_console.simulation.simulate import Campus


def test_trajectory_solves_the_aggregate_ode(campus: Campus) -> None:
    """Constant R: ε0(t) = ½ + R/S_a (1 − exp(−t S_a/S_b)), ξ0 = dε0/dt."""
    model = campus.params
    agg = CampusAggregate.from_model(model, 0)
    schedule = CommitmentSchedule.request(300.0, 0.0, 7200.0, ramp_s=0.0)
    times = np.arange(0.0, 3600.0, 5.0)
    comfort, rate = leader_trajectory(schedule, model, 0, times)
    tau = agg.slope_capacity / agg.decay_capacity
    assert_allclose(comfort, 0.5 + 300 / agg.decay_capacity * (1 - np.exp(-times / tau)),
                    rtol=1e-12)
    assert_allclose(rate, 300 / agg.slope_capacity * np.exp(-times / tau), rtol=1e-9)
    # docs/design.md, campus facts: 300 kW for an hour moves ε by only about 0.03
    assert 0.025 < comfort[-1] - 0.5 < 0.035


def test_consensus_state_delivers_the_commitment_with_flexibility_shares(campus: Campus) -> None:
    model = campus.params
    agg = CampusAggregate.from_model(model, 0)
    for eps0, commitment in ((0.5, 300.0), (0.53, 300.0), (0.56, 500.0)):
        xi0 = agg.rate_for(commitment, eps0)
        per_building = model.reduction_for_state(eps0, xi0)
        assert_allclose(per_building.sum(), commitment, rtol=1e-12)
    shares = model.reduction_for_state(0.5, agg.rate_for(300.0, 0.5)) / 300.0
    assert_allclose(shares, model.flexibility / model.flexibility.sum())
    assert shares.max() / shares.min() > 3  # far from an equal-fraction cut


def test_the_campus_loop_anchors_on_the_meters_pre_event_mean(campus: Campus) -> None:
    """A campus meter that swings ±40 kW from one minute to the next while the ambient warms
    by 1 °C over the half-hour before the event: the anchor (meter, ambient) lies on the
    true baseline within a few kW, the last reading 40 kW off it; and with the meter then
    delivering the commitment exactly, the loop's correction stays small (one reading as the
    anchor: the correction runs to its bound, ±90 kW, when the reading is 40 kW off)."""
    model = campus.params
    start = 1800.0
    schedule = CommitmentSchedule.request(300.0, start, 3600.0, ramp_s=300.0)
    generator = TrajectoryGenerator(schedule, model, 0, 5.0, campus_loop=True)
    offset_kw = -37.0  # the building's own draw beyond the model: the anchor's job

    def ambient(t: float) -> float:
        return 33.0 + t / start

    def baseline(t: float) -> float:
        return float(np.sum(model.drawn_without_dr(ambient(t)))) + offset_kw

    for t in np.arange(0.0, start, 5.0):
        swing = 40.0 if int(t // 60) % 2 else -40.0
        generator.reference(t, baseline(t) + swing, ambient(t))
    anchor, anchored_at = generator.loop.baseline_power_kw, generator.loop.baseline_ambient
    assert anchor is not None
    truth = float(np.sum(model.drawn_without_dr(anchored_at))) + offset_kw
    ripple = 40.0 * math.tanh(60.0 / 1200.0)  # 2.0 kW: ±A each minute through a 10-min mean
    assert abs(anchor - truth) < ripple + 0.1  # the last reading: 40 kW off
    for t in np.arange(start, start + 3600.0, 5.0):
        generator.reference(t, baseline(t) - schedule.level_at(t), ambient(t))
    # the ripple's error, integrated over the 50 min after the ramp settles (T = 600 s)
    assert abs(generator.loop.correction_kw) < ripple * 3000.0 / 600.0


def test_the_anchor_is_one_reading_while_a_plan_moves_the_meter(campus: Campus) -> None:
    """Within 10 min of a plan's last kW (its event or its recovery leg) the meter still moves
    with it, and a mean would lag that tail: the anchor is the last reading, as it is while
    the meter sums another number of buildings (agents starting one by one); at rest, the
    10-min mean."""
    model = campus.params
    generator = TrajectoryGenerator(CommitmentSchedule.request(100.0, 600.0, 1800.0), model,
                                    0, 5.0, campus_loop=True)
    for t in np.arange(0.0, 3000.0, 5.0):
        generator.reference(t, 1000.0, 30.0)
    active = generator.loop.active_s
    assert active is not None and active > 2400.0  # the recovery leg after the event's end
    generator.replace_schedule(CommitmentSchedule.request(100.0, 7200.0, 1800.0))
    for t, kw in ((3005.0, 1200.0), (3010.0, 1300.0)):  # the tail: each reading, as before
        generator.reference(t, kw, 31.0)
        assert (generator.loop.baseline_power_kw, generator.loop.baseline_ambient) == (kw, 31.0)
    for t in np.arange(3015.0, active + 600.0, 5.0):
        generator.reference(t, 1250.0, 31.0)
    assert generator.loop.baseline_power_kw == 1250.0
    share = -math.expm1(-5.0 / 600.0)
    generator.reference(active + 600.0, 1850.0, 32.0)  # at rest: a mean
    assert_allclose(generator.loop.baseline_power_kw, 1250.0 + share * 600.0)
    assert_allclose(generator.loop.baseline_ambient, 31.0 + share)
    generator.reference(active + 605.0, 1300.0, 31.0, meter_buildings=5)
    generator.reference(active + 610.0, 1500.0, 31.0, meter_buildings=6)
    assert generator.loop.baseline_power_kw == 1500.0
    generator.reference(active + 615.0, 1600.0, 31.0, meter_buildings=6)
    assert_allclose(generator.loop.baseline_power_kw, 1500.0 + share * 100.0)


def test_the_loops_authority_is_of_the_events_size_not_of_a_revised_level(campus: Campus
                                                                           ) -> None:
    """Scenario B's shape: 300 kW, revised to 100 kW two minutes in.  A campus that sheds 40 kW
    more than it is asked, whatever it is asked (a baseline the model has 40 kW low), is
    brought to the commitment: the correction settles at −40 kW, inside ± 0.3 × the plan's
    300 kW peak (± 0.3 × 100 kW would hold it at −30, 10 kW over the commitment all hour);
    one 200 kW over is still stopped at the bound, −90 kW."""
    model = campus.params
    start = 600.0
    schedule = CommitmentSchedule(changes=(Change(time_s=start, level_kw=300.0),
                                           Change(time_s=start + 120.0, level_kw=100.0),
                                           Change(time_s=start + 3600.0, level_kw=0.0)))
    ambient = 33.0
    baseline = float(np.sum(model.drawn_without_dr(ambient)))
    for over_kw, settles_at in ((40.0, -40.0), (200.0, -90.0)):
        generator = TrajectoryGenerator(schedule, model, 0, 5.0, campus_loop=True)
        for t in np.arange(0.0, start + 3595.0, 5.0):
            asked = generator.effective_commitment_kw if t > start else 0.0
            generator.reference(t, baseline - asked - (over_kw if t > start else 0.0), ambient)
        assert_allclose(generator.loop.correction_kw, settles_at, atol=0.5)
