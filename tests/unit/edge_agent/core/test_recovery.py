"""Recovery maths (edge_agent/core/recovery.py) against the ODE it solves, leg by leg."""

from __future__ import annotations

import math

import numpy as np
import pytest
from campus_time import scenario_schedule
from numpy.testing import assert_allclose

from edge_agent.core.recovery import (
    Aggregate,
    RecoveryChoice,
    RecoveryLeg,
    after_ramp_in,
    cap_for_time,
    energy_paid_back_kj,
    hold_time,
    recovery_commitment,
    terminal_switch,
    time_to_baseline,
    time_to_comfort,
)
from edge_agent.core.schedule import CommitmentSchedule

# Table 1's campus: S_a = Σ 2Δθ n/(ηR), S_b = Σ 2Δθ C n/η
AGG = Aggregate(decay=685.3, slope=3.283e7)
RAMP = 300.0


def integrate(x0: float, cap: float, until: float, h: float = 0.5,
              tolerance: float | None = None, agg: Aggregate = AGG
              ) -> tuple[float, float, float]:
    """RK4 of dx/dt = (R − S_a x)/S_b under the recovery law; (x, time reached, energy kJ)."""
    def rate(s: float, x: float) -> float:
        return (recovery_commitment(x, s, cap, RAMP, agg) - agg.decay * x) / agg.slope

    x, s, energy = x0, 0.0, 0.0
    while s < until:
        if tolerance is not None and x <= tolerance:
            return x, s, energy
        k1 = rate(s, x)
        k2 = rate(s + h / 2, x + h / 2 * k1)
        k3 = rate(s + h / 2, x + h / 2 * k2)
        k4 = rate(s + h, x + h * k3)
        energy -= h * recovery_commitment(x, s, cap, RAMP, agg)
        x += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        s += h
    return x, s, energy


def test_ramp_in_leg_is_exact() -> None:
    x, _, _ = integrate(0.08, 250.0, RAMP)
    assert_allclose(after_ramp_in(0.08, 250.0, RAMP, AGG), x, rtol=1e-7)


def test_hold_leg_is_the_exponential_to_minus_cap_over_sa() -> None:
    tau, cap, x_r = AGG.tau, 250.0, 0.075
    t = float(hold_time(x_r, 0.01, cap, AGG))
    x_inf = -cap / AGG.decay
    assert_allclose(x_inf + (x_r - x_inf) * math.exp(-t / tau), 0.01, rtol=1e-12)


@pytest.mark.parametrize(("x0", "cap"), [(0.082, 250.0), (0.0316, 150.0), (0.2, 600.0),
                                         (0.05, 1000.0), (0.2, 2000.0)])
def test_time_to_comfort_matches_the_ode_under_the_law(x0: float, cap: float) -> None:
    """(0.2, 2000): the terminal leg starts above the tolerance (x_s = 0.018)."""
    predicted = float(time_to_comfort(x0, cap, RAMP, 0.01, AGG))
    _, reached, _ = integrate(x0, cap, 5e4, tolerance=0.01)
    assert_allclose(predicted, reached, atol=1.0)  # the integration step is 0.5 s


def test_terminal_leg_takes_over_where_the_law_says() -> None:
    cap = 1000.0
    x_s = float(terminal_switch(cap, RAMP, AGG))
    assert_allclose(recovery_commitment(x_s, 1e4, cap, RAMP, AGG), -cap, rtol=1e-12)
    assert recovery_commitment(0.9 * x_s, 1e4, cap, RAMP, AGG) > -cap


def test_energy_paid_back_matches_the_integral() -> None:
    _, _, energy = integrate(0.082, 250.0, 2e4)
    assert_allclose(energy_paid_back_kj(0.082, 250.0, RAMP, AGG), energy, rtol=2e-3)


def test_cap_for_time_inverts_time_to_comfort_and_refuses_the_impossible() -> None:
    cap = cap_for_time(0.082, 2 * 3600.0, RAMP, 0.01, AGG)
    assert_allclose(float(time_to_comfort(0.082, cap, RAMP, 0.01, AGG)), 7200.0, rtol=1e-9)
    times = time_to_comfort(0.082, np.array([100.0, 250.0, 500.0]), RAMP, 0.01, AGG)
    assert np.all(np.diff(times) < 0)  # more cap, faster
    assert cap_for_time(0.082, 200.0, RAMP, 0.01, AGG, upper_kw=1e4) == math.inf
    assert cap_for_time(0.005, 60.0, RAMP, 0.01, AGG) == 0.0  # already within tolerance


def test_a_campus_faster_than_the_ramp_recovers_at_its_baseline() -> None:
    """τ = S_b/S_a = 150 s < T: the terminal leg would be a shed; the law draws nothing."""
    fast = Aggregate(decay=685.3, slope=685.3 * 150.0)
    assert fast.recovers_unaided(RAMP) and not AGG.recovers_unaided(RAMP)
    for x, s in [(0.08, 0.0), (0.08, 100.0), (0.08, 1e4), (-0.02, 1e4)]:
        assert recovery_commitment(x, s, 250.0, RAMP, fast) == 0.0
    predicted = float(time_to_comfort(0.08, 250.0, RAMP, 0.01, fast))
    _, reached, energy = integrate(0.08, 250.0, 5e3, h=0.1, tolerance=0.01, agg=fast)
    assert_allclose(predicted, 150.0 * math.log(8.0), rtol=1e-12)
    assert_allclose(predicted, reached, atol=0.2)
    assert energy == 0.0 and energy_paid_back_kj(0.08, 250.0, RAMP, fast) == 0.0
    assert time_to_baseline(0.08, 250.0, RAMP, fast) == 0.0
    assert cap_for_time(0.08, 400.0, RAMP, 0.01, fast) == 0.0  # 312 s on its own
    assert cap_for_time(0.08, 300.0, RAMP, 0.01, fast) == math.inf  # no cap is faster


def test_old_plans_stay_valid_and_recover_with_the_default() -> None:
    old = '{"changes": [{"time_s": 57600, "level_kw": 300, "ramp_s": 300}]}'
    schedule = CommitmentSchedule.model_validate_json(old)
    assert schedule.recovery == RecoveryChoice()
    assert schedule.recovery.enabled and not schedule.recovers  # ends at 300 kW: no recovery
    c = scenario_schedule("C")
    assert c.recovers
    assert c.scaled(0.5).recovery == c.recovery  # no explicit cap to scale
    capped = c.model_copy(update={"recovery": RecoveryChoice(cap_kw=200.0)})
    assert capped.scaled(0.5).recovery.cap_kw == 100.0
    assert capped.with_change(17.5 * 3600, 400.0).recovery.cap_kw == 200.0
    roundtrip = CommitmentSchedule.model_validate_json(capped.model_dump_json())
    assert roundtrip == capped
    with pytest.raises(ValueError):
        RecoveryChoice(cap_kw=float("inf"))


def test_leg_passes_the_event_through_and_holds_the_cap_after() -> None:
    leg = RecoveryLeg(RecoveryChoice(cap_kw=200.0), AGG, 500.0, end_s=1000.0, ramp_s=RAMP,
                      ends_at_zero=True)
    assert leg.commitment(999.0, 321.0, 0.58) == 321.0
    assert_allclose(leg.commitment(1000.0 + RAMP, 0.0, 0.58), -0.98 * 200.0)
    assert leg.cap_kw == 200.0 and leg.start_comfort_index == 0.58
    off = RecoveryLeg(RecoveryChoice(enabled=False), AGG, 500.0, 1000.0, RAMP, True)
    assert off.commitment(5000.0, 0.0, 0.58) == 0.0
