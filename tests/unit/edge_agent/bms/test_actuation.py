"""The local loop from the controller's ramp to an actuator, against analytic results."""

from __future__ import annotations

import math

import numpy as np
from numpy.testing import assert_allclose

from edge_agent.bms.actuation import LocalLoop, PowerReference, RateLimitedPI
from edge_agent.bms.points import Actuator

H = 5.0  # control period [s]
K = 28.0  # B3 at rest: n/(ηR) = 70/(2.5·1.0) kW per °C of setpoint
K_F = 87.5  # B3's default K_f: n·rated/(2Δθ) = 350/4 kW per °C, what BmsPlant passes
UBAR = 35.0 / 60.0  # B3's ramp limit [kW/s]
P0 = 200.0  # power at offset 0 [kW]
TAU = 300.0  # the building's local loop: power follows the setpoint with this lag [s]

SETPOINT = Actuator(name="sp", kind="setpoint-offset", object="analog-value,1", priority=10,
                    units="degC", max_offset="2 degC",  # type: ignore[arg-type]
                    max_rate="0.5 degC/min")  # type: ignore[arg-type]
LIMIT = Actuator(name="lim", kind="demand-limit", object="analog-value,3", priority=10,
                 units="percent", min_limit=10.0, max_limit=100.0,
                 max_rate="10 %/min")  # type: ignore[arg-type]


def first_order(power: float, target: float) -> float:
    """Exact discretisation of P' = (target − P)/τ over one period."""
    return target + (power - target) * np.exp(-H / TAU)


def run_setpoint_plant(loop: LocalLoop, references: np.ndarray) -> tuple[np.ndarray, ...]:
    power = P0
    loop.engage(power)
    offsets, powers = [], []
    for ref in references:
        loop.reference.value_kw = None
        loop.reference.seed(ref)  # a held reference: u = 0
        offset = loop.update(power, 0.0, H)
        power = first_order(power, P0 - K * offset)
        offsets.append(offset)
        powers.append(power)
    return np.array(offsets), np.array(powers)


def test_power_reference_integrates_the_ramp_within_limits() -> None:
    reference = PowerReference(max_kw=350.0)
    assert reference.seed(400.0) == 350.0
    assert_allclose(reference.advance(-1.0, 5.0), 345.0)
    for _ in range(100):
        reference.advance(-1.0, 5.0)
    assert reference.value_kw == 0.0  # clipped at 0, not below


def test_setpoint_offset_loop_has_no_steady_state_error() -> None:
    loop = LocalLoop(SETPOINT, max_power_kw=350.0, sensitivity_kw_per_c=K_F)
    target = 180.0  # reachable: offset (200 − 180)/28 = 0.714 °C < 2 °C
    offsets, powers = run_setpoint_plant(loop, np.full(8 * 3600 // int(H), target))
    assert_allclose(powers[-1], target, atol=1e-6)
    assert_allclose(offsets[-1], (P0 - target) / K, atol=1e-6)  # eq. (1) at rest
    assert np.all(np.abs(np.diff(offsets)) <= SETPOINT.max_rate * H + 1e-12)  # type: ignore


def test_rate_limit_and_clamp_hold() -> None:
    strong = SETPOINT.model_copy(update={"gain": 0.05})  # K_p·e = 10 °C: far past the clamp
    loop = LocalLoop(strong, max_power_kw=350.0, sensitivity_kw_per_c=K_F)
    offsets, powers = run_setpoint_plant(loop, np.full(600, 0.0))  # unreachable: 0 kW
    rate = 0.5 / 60.0
    ramp_steps = round(2.0 / (rate * H))  # 48 periods to reach 2 °C
    assert_allclose(offsets[:ramp_steps], rate * H * np.arange(1, ramp_steps + 1), atol=1e-12)
    assert_allclose(offsets[ramp_steps:], 2.0)  # clamped at max_offset
    # clamped, the building relaxes exactly exponentially to the most it can shed, P0 − 2K
    floor = P0 - K * 2.0
    excess = powers[ramp_steps:] - floor
    assert_allclose(excess[1:] / excess[:-1], np.exp(-H / TAU), rtol=1e-6)


class NaivePI(RateLimitedPI):
    """The same PI without anti-windup: the integral runs on while clamped."""

    def update(self, error: float, step_s: float, feedforward: float = 0.0) -> float:
        self.integral += self.gain * error * step_s / self.integral_time_s
        desired = feedforward + self.gain * error + self.integral
        step = self.max_rate * step_s
        self.output = min(max(min(max(desired, self.low), self.high), self.output - step),
                          self.output + step)
        return self.output


def settling_s(powers: np.ndarray, target: float, tolerance_kw: float = 1.0) -> float:
    outside = np.nonzero(np.abs(powers - target) > tolerance_kw)[0]
    return float((outside[-1] + 1) * H) if outside.size else 0.0


def test_anti_windup_releases_in_one_period() -> None:
    wound = 2 * 3600 // int(H)  # two hours against the clamp (an unreachable 0 kW)
    after = 6 * 3600 // int(H)
    references = np.concatenate([np.full(wound, 0.0), np.full(after, 170.0)])
    fresh = LocalLoop(SETPOINT, max_power_kw=350.0, sensitivity_kw_per_c=K_F)
    _, fresh_powers = run_setpoint_plant(fresh, np.full(after, 170.0))
    loop = LocalLoop(SETPOINT, max_power_kw=350.0, sensitivity_kw_per_c=K_F)
    offsets, powers = run_setpoint_plant(loop, references)
    # reachable again: (200 − 170)/28 = 1.07 °C; the error changes sign at once (the plant
    # sits at 144 kW) and the offset leaves the clamp in the next period
    assert offsets[wound - 1] == 2.0 and offsets[wound] < 2.0
    assert_allclose(powers[-1], 170.0, atol=1e-6)
    assert_allclose(offsets[-1], 30.0 / K, atol=1e-6)
    # it settles (±1 kW) within 15 min of a loop that never saw the clamp ...
    assert settling_s(powers[wound:], 170.0) <= settling_s(fresh_powers, 170.0) + 900.0
    # ... where the PI without anti-windup has wound up K_p/T_i·∫e ≈ 0.5/87.5/10 · 144 kW ·
    # 7200 s ≈ 590 °C of integral and stays at the clamp for hours
    naive = LocalLoop(SETPOINT, max_power_kw=350.0, sensitivity_kw_per_c=K_F)
    naive.pi = NaivePI(gain=loop.pi.gain, integral_time_s=loop.pi.integral_time_s,
                       low=-2.0, high=2.0, max_rate=loop.pi.max_rate)
    naive_offsets, _ = run_setpoint_plant(naive, references)
    assert np.all(naive_offsets[wound:wound + 3 * 3600 // int(H)] == 2.0)


def test_rate_limited_pi_bumpless_reset() -> None:
    pi = RateLimitedPI(gain=1.0, integral_time_s=100.0, low=-2.0, high=2.0, max_rate=1.0)
    pi.reset(0.5)
    assert pi.update(0.0, H) == 0.5  # no error: the output stays where it was
    loop = LocalLoop(SETPOINT, max_power_kw=350.0, sensitivity_kw_per_c=K_F)
    loop.engage(210.0)
    assert loop.update(210.0, 0.0, H) == 0.0  # rejoining does not move the setpoint


def test_demand_limit_feedforward_plus_trim_tracks_a_part_load_fleet() -> None:
    rated = 350.0
    loop = LocalLoop(LIMIT, max_power_kw=rated, sensitivity_kw_per_c=K_F)
    share = 0.8  # the fleet draws 80 % of its limit: feedforward alone is 20 % short
    power = 200.0
    loop.engage(power, current_limit=100.0 * power / (share * rated))
    limits = []
    target_ramp = -0.1  # kW/s for 10 min, then held
    for k in range(4 * 3600 // int(H)):
        ramp = target_ramp if k < 120 else 0.0
        limit = loop.update(power, ramp, H)
        power = first_order(power, share * rated * limit / 100.0)
        limits.append(limit)
    reference = 200.0 - 0.1 * 120 * H
    assert_allclose(loop.reference.value_kw or 0.0, reference)
    assert_allclose(power, reference, atol=1e-4)
    assert_allclose(limits[-1], 100.0 * reference / (share * rated), atol=1e-3)
    assert np.all(np.abs(np.diff(limits)) <= 10.0 / 60.0 * H + 1e-9)


def run_thermostat_plant(loop: LocalLoop, steps: int) -> np.ndarray:
    """A building whose thermostat sheds K_F kW per °C of setpoint at once, as fast as its
    ramp limit lets it (the room's slow drift left out); P_ref 20 kW below the start."""
    power = P0
    loop.engage(power)
    loop.reference.seed(P0 - 20.0)
    errors = []
    for _ in range(steps):
        offset = loop.update(power, 0.0, H)
        target = P0 - K_F * offset
        power += min(max(target - power, -UBAR * H), UBAR * H)
        errors.append(power - (P0 - 20.0))
    return np.array(errors)


def test_default_gains_do_not_limit_cycle_on_a_thermostat_building() -> None:
    loop = LocalLoop(SETPOINT, max_power_kw=350.0, sensitivity_kw_per_c=K_F)
    errors = run_thermostat_plant(loop, 720)
    assert_allclose(errors[-120:], 0.0, atol=1e-6)  # settled within the hour
    # tuned on the steady-state sensitivity instead (K_p = 1/K, T_i = 300 s), the loop gain is
    # K_F/K ≈ 3: each period overshoots, and the power cycles at the ramp limit for ever
    steady = Actuator(name="sp", kind="setpoint-offset", object="analog-value,1", priority=10,
                      units="degC", max_offset="2 degC",  # type: ignore[arg-type]
                      max_rate="0.5 degC/min", gain=1.0 / K,  # type: ignore[arg-type]
                      integral_time="300 s")  # type: ignore[arg-type]
    cycling = run_thermostat_plant(LocalLoop(steady, 350.0, K_F), 720)
    assert np.ptp(cycling[-120:]) > 2.5  # ±1.5 kW around the reference, an hour later
    assert_allclose(np.ptp(cycling[-120:]), np.ptp(cycling[-240:-120]), rtol=0.05)


def test_a_clamp_saturates_the_loop_on_its_side_until_unsaturated() -> None:
    """The BMS clamped our +offset at +0.5 °C: the loop's output is 0.5 and stays there while
    the error pushes up (the integral holds: no windup), moves down at once when the error
    turns, and has its own ±2 °C again after ``unsaturate``."""
    loop = LocalLoop(SETPOINT, 350.0, K_F)
    loop.engage(P0)
    loop.saturate_at(0.5, above=True)
    assert loop.saturated and loop.pi.output == 0.5
    loop.reference.seed(P0 - 200.0)
    for _ in range(50):  # the meter 200 kW above the reference: it wants ≈ +1.1 °C
        assert loop.update(P0, 0.0, H) == 0.5
    assert loop.pi.integral == 0.0  # held at the clamp all along: no windup
    assert loop.update(P0 - 400.0, 0.0, H) < 0.5  # the error turns: it leaves the clamp
    loop.unsaturate()
    assert not loop.saturated and (loop.pi.low, loop.pi.high) == (-2.0, 2.0)
    loop.saturate_at(-0.3, above=False)  # a low limit on the other side
    assert (loop.pi.low, loop.pi.high) == (-0.3, 2.0)
    loop.engage(P0)  # rejoining starts from the actuator's own limits
    assert not loop.saturated


def test_in_cascade_the_reference_holds_while_the_offset_is_pinned() -> None:
    """The controller takes P_ref as the building's P in cascade: a ramp the actuator cannot
    follow (the offset at +max_offset, the building still above the reference) must not carry
    P_ref, and so the controller's P, away from what the building draws."""
    loop = LocalLoop(SETPOINT.model_copy(update={"controller_power": "reference"}), 350.0,
                     K_F)
    loop.engage(P0)
    assert loop.controlled_power() == P0  # seeded from the meter
    for _ in range(400):  # shed hard on a building that does not answer: the offset pins
        loop.update(P0, -UBAR, H)
    assert loop.pi.output == 2.0 and loop.pinned(-UBAR)
    held = loop.reference.value_kw
    assert held is not None and held > P0 - 400 * UBAR * H  # it stopped when it pinned
    loop.update(P0, -UBAR, H)
    assert loop.reference.value_kw == loop.controlled_power() == held
    # a ramp back towards the building is followed at once, and out of cascade the
    # reference runs on as before (and the controller takes the meter)
    assert loop.update(P0, +UBAR, H) <= 2.0
    assert_allclose(loop.reference.value_kw, held + UBAR * H)
    free = LocalLoop(SETPOINT, 350.0, K_F)
    assert free.controlled_power() is None
    free.engage(P0)
    for _ in range(400):
        free.update(P0, -UBAR, H)
    assert free.controlled_power() is None
    assert_allclose(free.reference.value_kw, max(P0 - 400 * UBAR * H, 0.0))


def test_the_feedforward_offset_is_what_the_settled_building_needs() -> None:
    """With ``feedforward`` K_ss the offset goes to (P_seed − P_ref)/K_ss through a lag of
    ``feedforward_time``: on a building that sheds exactly K_ss per °C once settled, a
    reference 20 kW down is met with no error left for the PI to integrate; without it only
    the (slow) PI gets there."""
    actuator = SETPOINT.model_copy(update={"feedforward": K, "gain": 0.001,
                                           "integral_time": 600.0})
    assert actuator.feedforward_time == 300.0
    loop = LocalLoop(actuator, 350.0, K_F)
    loop.engage(P0)
    loop.reference.value_kw = P0 - 20.0
    for _ in range(60):  # the settled building already there: no error; one lag, 300 s
        offset = loop.update(P0 - 20.0, 0.0, H)
    assert_allclose(offset, 20.0 / K * (1.0 - math.exp(-60 * H / 300.0)))
    for _ in range(660):
        offset = loop.update(P0 - 20.0, 0.0, H)
    assert_allclose(offset, 20.0 / K, rtol=1e-5)
    assert_allclose(loop.pi.integral, 0.0)
    plain = LocalLoop(actuator.model_copy(update={"feedforward": None}), 350.0, K_F)
    plain.engage(P0)
    plain.reference.value_kw = P0 - 20.0
    assert_allclose(plain.update(P0 - 20.0, 0.0, H), 0.0)


def test_the_feedforward_leaves_out_the_baselines_own_drift() -> None:
    """A building seeded at 200 kW whose baseline (its power at offset 0) falls 25 kW over
    the hour, asked to shed 20 kW below it: given the baseline, the feedforward asks for the
    shed's 20/K_ss and the building follows P_ref within a fraction of a kW (what the PI
    integrated while the lag caught up with the 20 kW step); from the seed alone it asks for
    (25 + 20)/K_ss at the hour's end, the slow PI takes little of it back, and the building
    sheds about 20 kW more than it is asked."""
    actuator = SETPOINT.model_copy(update={"feedforward": K, "gain": 0.001,
                                           "integral_time": 600.0})
    ticks = int(3600 / H)
    drift = np.linspace(0.0, -25.0, ticks)
    results = {}
    for given in (True, False):
        loop = LocalLoop(actuator, 350.0, K_F)
        loop.engage(P0, baseline_kw=P0 if given else None)
        offset, meter = 0.0, P0
        for shift in drift:
            baseline = P0 + shift
            loop.reference.value_kw = baseline - 20.0
            offset = loop.update(meter, 0.0, H, baseline if given else None)
            meter = baseline - K * offset  # settled at once: the feedforward's own building
        results[given] = (offset, meter - (P0 + drift[-1] - 20.0), loop.pi.integral)
    offset, error, integral = results[True]
    assert_allclose(offset, 20.0 / K, rtol=0.02)
    assert abs(error) < 0.5 and abs(integral) < 0.02
    offset, error, _ = results[False]
    assert offset > 20.0 / K + 0.5 and error < -15.0
