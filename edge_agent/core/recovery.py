"""Recovery after a DR event: bring comfort back under a rebound cap (beyond the paper).

A thermostat would snap back to setpoint at full power after the event, a rebound peak that
utilities penalise.  Instead the leader's commitment continues as
R(s) = max(−cap·min(1, s/T), (S_a − S_b/T)(ε0 − ½)), the campus drawing at most ``cap`` kW above
its baseline, until its comfort index is back where it was before the event (a campus whose
own time constant S_b/S_a is shorter than T needs no rebound: there the gain is 0).  Each leg of the
leader's aggregate of eq. (3)–(4) under this law has a closed form (docs/design.md, "Beyond the
paper", item 8).  Everything here is pure and vectorized over caps where it says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from edge_agent.core.arrays import FloatArray

# The default rebound cap is this fraction of the plan's peak commitment: the grid sees at most
# half as much extra load after the event as it was relieved of during it, and the campus
# repays its comfort debt in about 1.3 times the event's length (Scenarios A and C).
DEFAULT_CAP_FRACTION = 0.5
DEFAULT_TOLERANCE = 0.01  # |ε_i − ε_i,pre| counted as "back": 1 % of the band, 0.02–0.06 °C
MIN_RAMP_S = 60.0  # T, the ramp of the plan's last change, is at least this
# The leader holds (1 − margin)·cap: consensus transients and meter noise stay below the cap.
TRACKING_MARGIN = 0.02


class RecoveryChoice(BaseModel):
    """The manager's recovery choice, carried by the plan (every field has a default)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    enabled: bool = True
    cap_kw: float | None = Field(default=None, gt=0, le=1e5,
                                 description="rebound cap: campus power above baseline [kW]")
    within_s: float | None = Field(default=None, gt=0, le=7 * 86400.0,
                                   description="recover-by: seconds after the last change ramped")
    tolerance: float = Field(default=DEFAULT_TOLERANCE, gt=0, lt=0.5)

    def scaled(self, factor: float) -> RecoveryChoice:
        """The same choice for a schedule scaled by ``factor`` (a cap scales with it)."""
        if self.cap_kw is None:
            return self
        return self.model_copy(update={"cap_kw": self.cap_kw * factor})


@dataclass(frozen=True)
class Aggregate:
    """S_a = Σ|a_i|/|b_i| [kW], S_b = Σ1/|b_i| [kW·s] of the buildings that follow."""

    decay: float
    slope: float

    @property
    def tau(self) -> float:
        return self.slope / self.decay

    def recovers_unaided(self, ramp_s: float) -> bool:
        """The campus's own time constant S_b/S_a is no longer than T: at its baseline power
        (R = 0) comfort already comes back faster than the terminal leg's e^(−s/T), so the law
        draws nothing above the baseline (campuses fitted on the DR time scale, minutes)."""
        return self.tau <= ramp_s


def terminal_gain(ramp_s: float, agg: Aggregate) -> float:
    """k of the terminal leg R = k·x: x decays as e^(−s/T); never a shed (k ≤ 0)."""
    return min(0.0, agg.decay - agg.slope / ramp_s)


def after_ramp_in(x0: float, cap: FloatArray | float, ramp_s: float, agg: Aggregate
                  ) -> FloatArray:
    """x at the end of the ramp-in leg (R = −cap·s/T), exact."""
    tau, decay = agg.tau, math.exp(-ramp_s / agg.tau)
    forced = (tau * ramp_s - tau * tau * (1.0 - decay)) / (agg.slope * ramp_s)
    return np.asarray(x0 * decay - np.asarray(cap) * forced, dtype=np.float64)


def terminal_switch(cap: FloatArray | float, ramp_s: float, agg: Aggregate) -> FloatArray:
    """x_s where the terminal leg takes over from the hold at −cap."""
    return np.asarray(np.asarray(cap) / (agg.slope / ramp_s - agg.decay), dtype=np.float64)


def hold_time(x_from: FloatArray | float, x_to: FloatArray | float, cap: FloatArray | float,
              agg: Aggregate) -> FloatArray:
    """Time at R = −cap from x_from down to x_to (x_to ≤ x_from), exact."""
    offset = np.asarray(cap) / agg.decay
    return np.asarray(agg.tau * np.log((np.asarray(x_from) + offset)
                                       / (np.asarray(x_to) + offset)), dtype=np.float64)


def time_to_comfort(x0: float, cap: FloatArray | float, ramp_s: float, tolerance: float,
                    agg: Aggregate) -> FloatArray:
    """Seconds after the event until x ≤ tolerance under the recovery law (vectorized in cap).

    Exact when x stays above x_s through the ramp-in (every realistic event); a tiny event,
    already within ``tolerance``, needs 0 s.
    """
    if x0 <= tolerance:
        return np.zeros(np.shape(cap))
    if agg.recovers_unaided(ramp_s):  # R = 0 throughout: x = x0·e^(−s/τ)
        return np.full(np.shape(cap), agg.tau * math.log(x0 / tolerance))
    x_r = after_ramp_in(x0, cap, ramp_s, agg)
    x_s = terminal_switch(cap, ramp_s, agg)
    stop = np.maximum(x_s, tolerance)
    hold = hold_time(x_r, np.minimum(stop, x_r), cap, agg)
    # the terminal leg starts at x_s, or where the ramp-in left x if that is already below
    start = np.maximum(np.minimum(x_s, x_r), tolerance)
    tail = np.where(x_s > tolerance, ramp_s * np.log(start / tolerance), 0.0)
    return np.asarray(ramp_s + hold + tail, dtype=np.float64)


def time_to_baseline(x0: float, cap: float, ramp_s: float, agg: Aggregate) -> float:
    """Seconds after the event until the recovery leg has all but ended (x at 5 % of x_s,
    three terminal time constants): when the campus is back at its baseline power."""
    if x0 <= 0.0 or cap <= 0.0 or agg.recovers_unaided(ramp_s):
        return 0.0
    x_s = float(terminal_switch(cap, ramp_s, agg))
    return float(time_to_comfort(x0, cap, ramp_s, 0.05 * x_s, agg))


def energy_paid_back_kj(x0: float, cap: float, ramp_s: float, agg: Aggregate) -> float:
    """∫ −R dt over the whole recovery [kJ]: ramp-in, hold to x_s, terminal leg to the end."""
    if x0 <= 0.0 or cap <= 0.0 or agg.recovers_unaided(ramp_s):
        return 0.0
    x_s = float(terminal_switch(cap, ramp_s, agg))
    hold = float(hold_time(after_ramp_in(x0, cap, ramp_s, agg), x_s, cap, agg))
    return 0.5 * cap * ramp_s + cap * max(hold, 0.0) + (agg.slope / ramp_s - agg.decay) * \
        x_s * ramp_s


def cap_for_time(x0: float, within_s: float, ramp_s: float, tolerance: float,
                 agg: Aggregate, upper_kw: float = 1e5) -> float:
    """The smallest cap that brings x within ``tolerance`` by ``within_s`` (inf if none ≤
    ``upper_kw`` does), by bisection: the time to comfort decreases strictly with the cap."""
    if x0 <= tolerance:
        return 0.0
    if agg.recovers_unaided(ramp_s):  # no cap changes the time: it is the campus's own
        return 0.0 if float(time_to_comfort(x0, 0.0, ramp_s, tolerance, agg)) <= within_s \
            else math.inf
    if float(time_to_comfort(x0, upper_kw, ramp_s, tolerance, agg)) > within_s:
        return math.inf
    low, high = 0.0, upper_kw
    for _ in range(80):
        middle = 0.5 * (low + high)
        if float(time_to_comfort(x0, middle, ramp_s, tolerance, agg)) > within_s:
            low = middle
        else:
            high = middle
    return high


def recovery_commitment(x: float, since_s: float, cap: float, ramp_s: float, agg: Aggregate
                        ) -> float:
    """The recovery law R [kW] (negative: above baseline) at x, ``since_s`` after the event."""
    ramp_in = -cap * min(1.0, max(since_s, 0.0) / ramp_s)
    return max(ramp_in, terminal_gain(ramp_s, agg) * x)


def resolve_cap(choice: RecoveryChoice, x0: float, peak_kw: float, ramp_s: float,
                agg: Aggregate) -> float:
    """The cap the leader holds: the manager's, the one meeting the recover-by time, or the
    default fraction of the peak commitment."""
    if choice.cap_kw is not None:
        return choice.cap_kw
    if choice.within_s is not None:  # the leader holds (1 − margin)·cap: that must be enough
        return cap_for_time(x0, choice.within_s, ramp_s, choice.tolerance, agg) / (
            1.0 - TRACKING_MARGIN)
    return DEFAULT_CAP_FRACTION * peak_kw


class RecoveryLeg:
    """The leader's recovery after the last change: a hook of its trajectory generator.

    ``commitment(t, R, ε0)`` returns R unchanged during the event; after ``end_s`` it returns
    the recovery law, with the cap resolved once from ε0 when the event ends.
    """

    def __init__(self, choice: RecoveryChoice, agg: Aggregate, peak_kw: float, end_s: float,
                 ramp_s: float, ends_at_zero: bool) -> None:
        self.choice = choice
        self.agg = agg
        self.peak_kw = peak_kw
        self.end_s = end_s
        self.ramp_s = max(ramp_s, MIN_RAMP_S)
        self.active = choice.enabled and ends_at_zero and peak_kw > 0
        self.cap_kw: float | None = None
        self.start_comfort_index: float | None = None
        self.impossible = False  # no cap recovers within the manager's time

    def commitment(self, t: float, commitment_kw: float, comfort_index: float) -> float:
        if not self.active or t < self.end_s:
            return commitment_kw
        x = comfort_index - 0.5
        if self.cap_kw is None:
            self.start_comfort_index = comfort_index
            cap = resolve_cap(self.choice, x, self.peak_kw, self.ramp_s, self.agg)
            self.impossible = not math.isfinite(cap)  # the planner refuses such a plan
            self.cap_kw = 0.0 if self.impossible else cap
        return recovery_commitment(x, t - self.end_s, self.held_kw, self.ramp_s, self.agg)

    @property
    def held_kw(self) -> float:
        """The rebound the leader plans for: the cap less the tracking margin."""
        return (1.0 - TRACKING_MARGIN) * (self.cap_kw or 0.0)
