"""The campus model baseline: each building's setpoint-holding power at the campus ambient."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from edge_agent.config.campus import CampusConfig
from leader_console.planning.counterfactual import CampusCounterfactual


def test_baseline_is_n_times_the_setpoint_gap_over_eta_r(campus_config: CampusConfig) -> None:
    baseline = CampusCounterfactual.from_config(campus_config)
    t = 57600.0
    ambient = float(baseline.ambient(t))
    p = baseline.params
    expected = p.tcl_count * (ambient - p.setpoint) / (p.cop * p.resistance)
    assert_allclose(baseline.per_building_kw(t), expected, rtol=1e-12)
    assert_allclose(baseline.total_kw(t), np.sum(expected), rtol=1e-12)
