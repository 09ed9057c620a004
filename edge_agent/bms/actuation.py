"""From the controller's power ramp to a point a BMS understands (beyond the paper).

The consensus controller (eq. 13–15) commands a ramp u_i = dP_i/dt; no BMS has a kW/s point.
The agent turns it into an actuator value in two stages:

1. :class:`PowerReference` integrates the ramp into a power reference,
   P_ref(t + h) = clip(P_ref(t) + u·h, 0, n·rated), seeded from the *metered* power whenever
   the building starts or rejoins (bumpless: at that instant the BMS runs its own schedule and
   the meter is what it produces).
2. A local loop moves the actuator so that the metered power follows P_ref:

   - ``setpoint-offset`` (:func:`setpoint_offset_loop`): a PI on e = P_meter − P_ref producing
     a zone-setpoint offset Δθ_sp = K_p·e + (K_p/T_i)∫e dt (too much power → warmer setpoint →
     less cooling), clamped to ±max_offset and rate-limited to max_rate.
   - ``demand-limit`` (:func:`demand_limit_loop`): limit % = 100·P_ref/(n·rated) (feedforward:
     a fleet at its limit draws the limit) plus a PI trim on e = P_ref − P_meter
     (K_p = ½·100/(n·rated) % per kW) that removes what the feedforward gets wrong (part load,
     a fleet that never reaches its limit), clamped to [min_limit, max_limit] and rate-limited.

Anti-windup (:class:`RateLimitedPI`, conditional integration): while the clamp or the rate
limit cuts the output short in the direction the error pushes it, the integral holds.  The
integral thus never runs beyond the actuator's reach: the output leaves a limit in the first
period after the error changes sign, and moves at exactly ``max_rate`` while it is rate-limited
(tests/unit/test_actuation.py checks this, the rate limit, the clamp and the zero steady-state
error against analytic results).

Gains (overridable per point list: ``gain``, ``integral_time``), as a commissioning bump test
would set them: a BMS thermostat sheds K_f kW per °C of setpoint *at once* (its proportional
band), far more than the steady-state n/(ηR) of eq. (1) at rest that the room reaches hours
later.  K_p = ½/K_f removes half of a power error per period, and T_i = 10 s (two periods) the
rest.  Without a measured K_f the default assumes a proportional band as wide as the comfort
band, K_f = n·rated/(2Δθ).  (Tuned on n/(ηR) instead, the loop gain on a thermostat building
is 3…9 and the power limit-cycles at the ramp limit around the reference; on a building whose
power follows its setpoint like a first-order lag, these gains also settle faster than a
slower PI: tests/unit/test_actuation.py.)

The consensus layer never sees any of this: it reads the metered power, as with the simulated
plant.
"""

from __future__ import annotations

from dataclasses import dataclass

from edge_agent.bms.points import Actuator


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
    """y = rate_limit(clip(ff + K_p·e + I)), I' = K_p·e/T_i, with anti-windup (module doc)."""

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
    """PI from e = P_meter − P_ref [kW] to a setpoint offset [°C] (see the module's doc);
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
        self.pi = setpoint_offset_loop(actuator, sensitivity_kw_per_c) \
            if actuator.kind == "setpoint-offset" else demand_limit_loop(actuator, max_power_kw)

    @property
    def engaged(self) -> bool:
        return self.reference.value_kw is not None

    def _feedforward(self, reference_kw: float) -> float:
        return 100.0 * reference_kw / self.max_power_kw if self.kind == "demand-limit" else 0.0

    def engage(self, meter_kw: float, current_limit: float | None = None) -> None:
        """(Re)join: P_ref := meter; the output starts where it moves nothing: offset 0, or
        the limit at which the fleet draws what it draws now (``current_limit`` if known, else
        the feedforward 100·P/rated)."""
        reference = self.reference.seed(meter_kw)
        if self.kind == "demand-limit":
            start = current_limit if current_limit is not None else self._feedforward(reference)
            self.pi.reset(start, self._feedforward(reference))
        else:
            self.pi.reset(0.0)

    def release(self) -> None:
        self.reference.release()

    def update(self, meter_kw: float, ramp_kw_per_s: float, step_s: float) -> float:
        """The actuator's value for the coming period (offset in °C or limit in %)."""
        reference = self.reference.advance(ramp_kw_per_s, step_s)
        if self.kind == "demand-limit":
            return self.pi.update(reference - meter_kw, step_s, self._feedforward(reference))
        return self.pi.update(meter_kw - reference, step_s)
