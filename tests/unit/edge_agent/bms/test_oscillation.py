"""The local loop's limit-cycle watch and its Ziegler–Nichols detune (bms/oscillation.py)."""

from __future__ import annotations

import math

import numpy as np
from numpy.testing import assert_allclose

from edge_agent.bms.actuation import LocalLoop
from edge_agent.bms.oscillation import (
    MAX_DETUNES,
    LimitCycle,
    OscillationWatch,
    ziegler_nichols,
)
from edge_agent.bms.points import Actuator

H = 5.0  # control period [s]
METER_S = 60.0  # the meter is a minute's mean, read once a minute
P0 = 144.0  # the building's draw at offset 0 [kW]
K_SS = 22.0  # what it sheds per °C once settled [kW/°C]
K_1 = 430.0  # what it sheds in the first minute of a small move [kW/°C]: the zone air
RATED = 425.0


def square_wave(amplitude: float, half_s: float, halves: int, decay: float = 1.0
                ) -> list[float]:
    errors = []
    for k in range(halves):
        errors += [(-1.0) ** k * amplitude * decay ** k] * int(half_s / H)
    return errors


def first_cycle(watch: OscillationWatch, errors: list[float]) -> tuple[int, LimitCycle] | None:
    for i, e in enumerate(errors):
        cycle = watch.update(e, H)
        if cycle is not None:
            return i, cycle
    return None


def test_a_sustained_square_wave_is_a_limit_cycle_of_its_period() -> None:
    watch = OscillationWatch(threshold_kw=5.0)
    found = first_cycle(watch, square_wave(10.0, 60.0, 6))
    assert found is not None
    index, cycle = found
    assert index == 4 * 12  # the first tick of the fifth half: four halves closed
    assert_allclose(cycle.period_s, 120.0)
    assert_allclose(cycle.amplitude_kw, 10.0)
    assert watch.detunes == 1


def test_what_is_not_a_limit_cycle() -> None:
    assert first_cycle(OscillationWatch(5.0), square_wave(4.0, 60.0, 12)) is None  # small
    # dying away (×0.8 per half: the later cycle has 0.64 of the earlier's |error|)
    assert first_cycle(OscillationWatch(5.0), square_wave(20.0, 60.0, 12, decay=0.8)) is None
    # a noisy meter: the sign flips within three ticks
    noise = list(np.random.default_rng(3).normal(0.0, 30.0, 2000))
    assert first_cycle(OscillationWatch(5.0), noise) is None
    # a ramp's one-signed error, and irregular half-periods (60 s, then 300 s)
    assert first_cycle(OscillationWatch(5.0), [12.0] * 2000) is None
    irregular = square_wave(10.0, 60.0, 1) + square_wave(-10.0, 300.0, 1) + \
        square_wave(10.0, 60.0, 1) + square_wave(-10.0, 300.0, 1) + [10.0]
    assert first_cycle(OscillationWatch(5.0), irregular) is None


def test_a_watch_detunes_at_most_max_detunes_times() -> None:
    watch = OscillationWatch(threshold_kw=5.0)
    cycles = [c for e in square_wave(10.0, 60.0, 40) if (c := watch.update(e, H)) is not None]
    assert len(cycles) == watch.detunes == MAX_DETUNES


def test_ziegler_nichols_pi_from_the_ultimate_gain_and_period() -> None:
    cycle = LimitCycle(period_s=120.0, amplitude_kw=20.0)
    assert_allclose(ziegler_nichols(0.004, 50.0, cycle), (0.0018, 100.0))
    assert_allclose(ziegler_nichols(0.004, 300.0, cycle), (0.0018, 300.0))  # never faster


def run_kicking_building(loop: LocalLoop, minutes: int) -> np.ndarray:
    """The meter each minute: P0 − K_SS·off − (K_1 − K_SS)·(off − off one minute before), the
    offset being what the loop wrote a minute before the meter's minute (a BMS's dead time);
    P_ref held 10 kW below P0.  Returns the meter − P_ref of each minute."""
    loop.engage(P0)
    loop.reference.seed(P0 - 10.0)
    offsets = [0.0, 0.0]
    meter, errors = P0, []
    for _ in range(minutes):
        for _ in range(int(METER_S / H)):
            output = loop.update(meter, 0.0, H)
        offsets.append(output)
        meter = P0 - K_SS * offsets[-2] - (K_1 - K_SS) * (offsets[-2] - offsets[-3])
        errors.append(meter - (P0 - 10.0))
    return np.array(errors)


def office_loop() -> LocalLoop:
    """Tuned on the commissioned row's kick (58 kW/°C, a seventh of K_1), as the launcher did."""
    actuator = Actuator(name="sp", kind="setpoint-offset", object="analog-value,1", priority=10,
                        units="degC", max_offset="2 degC",  # type: ignore[arg-type]
                        max_rate="1 degC/min", gain=0.25 / 58.0,  # type: ignore[arg-type]
                        integral_time="50 s",  # type: ignore[arg-type]
                        feedforward="22 kW/degC")  # type: ignore[arg-type]
    return LocalLoop(actuator, RATED, 1.0)


def test_a_loop_tuned_on_too_small_a_kick_cycles_until_it_detunes_itself() -> None:
    blind = office_loop()
    blind.watch = OscillationWatch(math.inf)  # no watch
    cycling = run_kicking_building(blind, 240)
    assert np.ptp(cycling[-60:]) > 100.0  # still swinging, four hours on
    assert_allclose(np.ptp(cycling[-60:]), np.ptp(cycling[-120:-60]), rtol=0.05)  # for ever

    loop = office_loop()
    errors = run_kicking_building(loop, 240)
    assert 1 <= loop.watch.detunes <= MAX_DETUNES
    assert_allclose(loop.pi.gain, 0.25 / 58.0 * 0.45 ** loop.watch.detunes)
    assert loop.pi.integral_time_s > 50.0  # P_u/1.2 of the cycle, if slower than before
    last_hour = errors[-60:]
    assert np.ptp(last_hour) < 1.0  # the swing is gone ...
    assert np.all(np.diff(np.abs(last_hour)) < 0)  # ... and the slow integral trims the rest
