"""The leader's trajectory: the aggregate ODE and each building's share."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.trajectory import CampusAggregate, leader_trajectory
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
