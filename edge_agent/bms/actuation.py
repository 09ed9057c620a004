"""From the controller's power ramp to a point a BMS understands (beyond the paper).

The consensus controller (eq. 13–15) commands a ramp u_i = dP_i/dt; no BMS has a kW/s point.
:class:`PowerReference` integrates the ramp into a power reference seeded from the metered power,
and a :class:`LocalLoop` (a :class:`RateLimitedPI`) moves a setpoint offset or a demand limit so
that the meter follows it.  The consensus layer never sees any of this: it reads the metered
power, as with the simulated plant (docs/integrator.md, "From the controller's ramp to a BMS
point", for the loops, their gains and the anti-windup).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from edge_agent.bms.oscillation import (
    MAX_DETUNES,
    THRESHOLD_SHARE,
    OscillationWatch,
    ziegler_nichols,
)
from edge_agent.bms.points import Actuator

log = logging.getLogger(__name__)


def _clip(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)


class PowerReference:
    """P_ref, the integral of the commanded ramp, within [0, max_kw]."""

    def __init__(self, max_kw: float) -> None:
        self.max_kw = max_kw
        self.value_kw: float | None = None  # None: not seeded (released)

    def seed(self, power_kw: float) -> float:
        self.value_kw = _clip(power_kw, 0.0, self.max_kw)
        return self.value_kw

    def advance(self, ramp_kw_per_s: float, step_s: float) -> float:
        """P_ref at the end of a period that holds ``ramp_kw_per_s``."""
        if self.value_kw is None:
            raise RuntimeError("PowerReference.advance before seed")
        self.value_kw = _clip(self.value_kw + ramp_kw_per_s * step_s, 0.0, self.max_kw)
        return self.value_kw

    def release(self) -> None:
        self.value_kw = None


@dataclass
class RateLimitedPI:
    """y = rate_limit(clip(ff + K_p·e + I)), I' = K_p·e/T_i, with anti-windup.

    Conditional integration: while the clamp or the rate limit cuts the output short in the
    direction the error pushes it, the integral holds, so it never runs beyond the actuator's
    reach (docs/integrator.md, "From the controller's ramp to a BMS point").
    """

    gain: float  # K_p, output units per error unit
    integral_time_s: float  # T_i
    low: float
    high: float
    max_rate: float  # output units per second
    output: float = 0.0
    integral: float = 0.0

    def reset(self, output: float = 0.0, feedforward: float = 0.0) -> None:
        """Bumpless start at ``output`` with zero error."""
        self.output = _clip(output, self.low, self.high)
        self.integral = self.output - feedforward

    def update(self, error: float, step_s: float, feedforward: float = 0.0) -> float:
        integral = self.integral + self.gain * error * step_s / self.integral_time_s
        desired = feedforward + self.gain * error + integral
        step = self.max_rate * step_s
        applied = _clip(_clip(desired, self.low, self.high), self.output - step,
                        self.output + step)
        if (applied - desired) * error < 0:  # cut short in the direction e pushes: hold I
            integral = self.integral
        self.integral = integral
        self.output = applied
        return applied


def proportional_band_sensitivity(max_power_kw: float, tolerance_c: float) -> float:
    """K_f of a thermostat whose proportional band is the comfort band: n·rated per 2Δθ."""
    return max_power_kw / (2.0 * tolerance_c)


def setpoint_offset_loop(actuator: Actuator, sensitivity_kw_per_c: float) -> RateLimitedPI:
    """PI from e = P_meter − P_ref [kW] to a setpoint offset [°C], K_p = ½/K_f by default;
    ``sensitivity_kw_per_c``: K_f, the kW the building sheds at once per °C of setpoint."""
    assert actuator.max_offset is not None and actuator.max_rate is not None
    gain = actuator.gain if actuator.gain is not None else 0.5 / sensitivity_kw_per_c
    return RateLimitedPI(gain=gain, integral_time_s=actuator.integral_time,
                         low=-actuator.max_offset, high=actuator.max_offset,
                         max_rate=actuator.max_rate)


def demand_limit_loop(actuator: Actuator, rated_kw: float) -> RateLimitedPI:
    """Feedforward 100·P_ref/rated plus a PI trim on e = P_ref − P_meter [kW] → limit [%]."""
    assert actuator.max_rate is not None
    gain = actuator.gain if actuator.gain is not None else 0.5 * 100.0 / rated_kw
    return RateLimitedPI(gain=gain, integral_time_s=actuator.integral_time,
                         low=actuator.min_limit, high=actuator.max_limit,
                         max_rate=actuator.max_rate)


class LocalLoop:
    """One actuator's loop: P_ref from the ramp, then the actuator's value (°C offset or %)."""

    def __init__(self, actuator: Actuator, max_power_kw: float,
                 sensitivity_kw_per_c: float) -> None:
        self.kind = actuator.kind
        self.max_power_kw = max_power_kw
        self.reference = PowerReference(max_power_kw)
        # setpoint offset: (P_seed − P_ref)/K_ss, the offset the settled building needs
        self.steady_kw_per_c = actuator.feedforward if actuator.kind == "setpoint-offset" \
            else None
        self.feedforward_time_s = actuator.feedforward_time
        self.settled_offset = 0.0  # the feedforward offset, lagged (feedforward_time)
        self.seed_kw = 0.0
        # the building's baseline (its power at offset 0) when seeded, and its move since:
        # the feedforward offsets the shed, not the day's own drift (None: not known)
        self.seed_baseline_kw: float | None = None
        self.baseline_shift_kw = 0.0
        # in cascade the controller takes P_ref as the building's P (controlled_power)
        self.cascade = actuator.controller_power == "reference"
        self.pi = setpoint_offset_loop(actuator, sensitivity_kw_per_c) \
            if actuator.kind == "setpoint-offset" else demand_limit_loop(actuator, max_power_kw)
        self.limits = (self.pi.low, self.pi.high)  # the actuator's own (a clamp narrows them)
        self.name = actuator.name
        self.watch = OscillationWatch(THRESHOLD_SHARE * max_power_kw)

    @property
    def engaged(self) -> bool:
        return self.reference.value_kw is not None

    def saturate_at(self, output: float, above: bool) -> None:
        """The BMS clamped our output to ``output`` (its own limit): that is the output now,
        and the loop's bound on the side it was cut (``above``: we asked for more), so the
        integral holds there as at the actuator's own limits (anti-windup)."""
        if above:
            self.pi.high = max(min(self.limits[1], output), self.pi.low)
        else:
            self.pi.low = min(max(self.limits[0], output), self.pi.high)
        self.pi.output = _clip(output, self.pi.low, self.pi.high)

    def unsaturate(self) -> None:
        """The actuator's own limits again (a clamp is re-learnt if the BMS still clamps)."""
        self.pi.low, self.pi.high = self.limits

    @property
    def saturated(self) -> bool:
        return (self.pi.low, self.pi.high) != self.limits

    def _feedforward(self, reference_kw: float) -> float:
        if self.kind == "demand-limit":
            return 100.0 * reference_kw / self.max_power_kw
        if self.steady_kw_per_c is None:
            return 0.0
        return (self.seed_kw + self.baseline_shift_kw - reference_kw) / self.steady_kw_per_c

    def _lagged_feedforward(self, reference_kw: float, step_s: float) -> float:
        """The setpoint offset's feedforward through a first-order lag.

        (P_seed + ΔP_base − P_ref)/K_ss is the offset the *settled* building needs.  ΔP_base is
        how far its model baseline moved since the seed: the day's own drift is not a shed (an
        office seeded at 15:45 whose baseline fell 25 kW by 17:00 was otherwise held 1 °C up,
        a PI integral detuned to minutes too slow to undo it).  It settles over minutes; its
        first minute answers a move with the kick K_1, 20 to 70 times K_ss in the EnergyPlus
        prototypes.  Passed on at once, every wiggle of P_ref comes back K_1/K_ss times larger
        (the stand-alone retail building: a ±1.5 kW/min wiggle swung it by ±35 kW;
        ``tests/benchmarks/bench_local_loop.py``).  The demand limit's is not lagged: a fleet
        at its limit draws it at once."""
        target = self._feedforward(reference_kw)
        if self.steady_kw_per_c is None:  # a demand limit, or no feedforward
            return target
        share = -math.expm1(-step_s / self.feedforward_time_s)
        self.settled_offset += share * (target - self.settled_offset)
        return self.settled_offset

    def engage(self, meter_kw: float, current_limit: float | None = None,
               baseline_kw: float | None = None) -> None:
        """(Re)join: P_ref := meter; the output starts where it moves nothing: offset 0, or
        the limit at which the fleet draws what it draws now (``current_limit`` if known, else
        the feedforward 100·P/rated).  ``baseline_kw``: the building's model baseline now
        (what ``update`` is then given, to follow its drift)."""
        reference = self.seed_kw = self.reference.seed(meter_kw)
        self.seed_baseline_kw, self.baseline_shift_kw = baseline_kw, 0.0
        self.unsaturate()
        self.watch.reset()
        if self.kind == "demand-limit":
            start = current_limit if current_limit is not None else self._feedforward(reference)
            self.pi.reset(start, self._feedforward(reference))
        else:
            self.settled_offset = 0.0  # P_ref = P_seed: the feedforward asks for nothing
            self.pi.reset(0.0)

    def release(self) -> None:
        self.reference.release()

    def pinned(self, ramp_kw_per_s: float) -> bool:
        """The output sits at a limit and the ramp asks for more beyond it: shedding more at
        the top of the offset (or the bottom of the limit), drawing more at the other end."""
        shed_side = self.pi.high if self.kind == "setpoint-offset" else self.pi.low
        draw_side = self.pi.low if self.kind == "setpoint-offset" else self.pi.high
        return (ramp_kw_per_s < 0 and self.pi.output == shed_side) or \
            (ramp_kw_per_s > 0 and self.pi.output == draw_side)

    def controlled_power(self) -> float | None:
        """In cascade, P_ref while following (it starts at the meter); else None."""
        return self.reference.value_kw if self.cascade else None

    def update(self, meter_kw: float, ramp_kw_per_s: float, step_s: float,
               baseline_kw: float | None = None) -> float:
        """The actuator's value for the coming period (offset in °C or limit in %).  In
        cascade P_ref does not follow a ramp that the actuator, pinned at its limit, cannot:
        the controller takes P_ref as the building's P, which must not run away from it.
        ``baseline_kw``: the building's model baseline now (None: not known this period, the
        last move of it holds)."""
        if baseline_kw is not None and self.seed_baseline_kw is not None:
            self.baseline_shift_kw = baseline_kw - self.seed_baseline_kw
        if self.cascade and self.pinned(ramp_kw_per_s):
            ramp_kw_per_s = 0.0
        reference = self.reference.advance(ramp_kw_per_s, step_s)
        error = reference - meter_kw if self.kind == "demand-limit" else meter_kw - reference
        self._detune_if_cycling(error, step_s)
        return self.pi.update(error, step_s, self._lagged_feedforward(reference, step_s))

    def _detune_if_cycling(self, error: float, step_s: float) -> None:
        """Ziegler–Nichols from the loop's own limit cycle (:mod:`edge_agent.bms.oscillation`),
        bumpless: the integral takes what the proportional term gives up at this error."""
        cycle = self.watch.update(error, step_s)
        if cycle is None:
            return
        pi = self.pi
        gain, integral_time = ziegler_nichols(pi.gain, pi.integral_time_s, cycle)
        pi.integral += (pi.gain - gain) * error
        log.warning("%s: the power loop cycles (period %.0f s, mean |error| %.1f kW): gain "
                    "%.4g -> %.4g, integral time %.0f -> %.0f s (Ziegler-Nichols, %d of %d); "
                    "put them in the point list's [actuator]", self.name, cycle.period_s,
                    cycle.amplitude_kw, pi.gain, gain, pi.integral_time_s, integral_time,
                    self.watch.detunes, MAX_DETUNES)
        pi.gain, pi.integral_time_s = gain, integral_time
