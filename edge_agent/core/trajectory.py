"""From the manager's commitment R*(t) to the leader's comfort trajectory, and its limits.

If every building shares one comfort state (ε0, ξ0), building i's reduction below its own
baseline is (ξ0 + |a_i|(ε0 − ½))/|b_i| (docs/design.md; the ambient term cancels).  Summing over
the campus, the commitment is met when

    ξ0 = (R*(t) − S_a (ε0 − ½)) / S_b,   S_b = Σ 1/|b_i|,   S_a = Σ |a_i|/|b_i|,

an ODE dε0/dt = ξ0 that the leader integrates exactly (first order, time constant S_b/S_a).
Each building's share is then 1/|b_i| / S_b of the slope term: equal comfort use everywhere.

The trajectory generator runs inside the leader (in the simulator or in B0's edge agent), so the
plan is followed to its end whatever happens to the console.  With ``campus_loop`` it also closes
a slow integral loop on the campus main meter (beyond the paper): R_eff = R* + c,
ċ = (R* − R̂_delivered)/T, frozen while the commitment ramps and shortly after, clamped to
± authority·max(|R*|, the plan's peak), and released to 0 outside events.  R̂_delivered is the
metered campus baseline less the meter: the meter's anchor before the event (its mean at rest,
its last reading in a plan's tail: ``ANCHOR_TIME_CONSTANT_S``), moved by the model's ambient
sensitivity.  Given the campus meter's list of buildings that do not follow (an operator
override, bad readings), the others carry their share at once
(``edge_agent/core/non_following.py``, beyond the paper).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from edge_agent.core.arrays import FloatArray
from edge_agent.core.consensus import PlanReference
from edge_agent.core.non_following import NonFollowing
from edge_agent.core.recovery import Aggregate, RecoveryLeg
from edge_agent.core.saturation import Participation
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.thermal import BuildingParameters

# the campus baseline's anchor: an exponential mean of the meter (and of the ambient it was read
# at) over the minutes before the event, while the meter is at rest.  One reading is not a
# baseline: a real campus meter swings by tens of kW from one minute to the next (EnergyPlus
# campus: 1,418 ↔ 1,464 kW in the last quarter-hour), and the last one before the event set the
# baseline 35 to 61 kW off the truth.  The model is affine in the ambient, so a mean of both
# stays exact.  A swing of ±A with a half-period h leaves a ripple of A·tanh(h/2τ) (±40 kW each
# minute: 2 kW), but a mean lags a trend the model does not explain by τ: the tail of a plan
# that ended (its rebound, its recovery leg) is one, so within τ of a plan's last kW the
# anchor is the last reading, as before (a second event in the first's tail: 3.3 % RMS with a
# mean, against the 2 % the reading meets, tests/integration/test_console_campus.py).
ANCHOR_TIME_CONSTANT_S = 600.0


@dataclass(frozen=True)
class CampusAggregate:
    """S_a, S_b of the campus as the planner's model knows it, and the leader's a_0, b_0."""

    slope_capacity: float  # S_b = Σ 1/|b_i| [kW·s]
    decay_capacity: float  # S_a = Σ |a_i|/|b_i| [kW]
    leader_a: float
    leader_b: float

    @classmethod
    def from_model(cls, model: BuildingParameters, leader: int,
                   following: NDArray[np.bool_] | None = None) -> CampusAggregate:
        """Sums over the buildings that follow (all, unless some saturate: saturation.py)."""
        take = np.ones(len(model), dtype=bool) if following is None else following
        return cls(slope_capacity=float(np.sum(model.flexibility[take])),
                   decay_capacity=float(np.sum((np.abs(model.a) * model.flexibility)[take])),
                   leader_a=float(model.a[leader]), leader_b=float(model.b[leader]))

    def rate_for(self, commitment_kw: float, comfort_index: float) -> float:
        return (commitment_kw - self.decay_capacity * (comfort_index - 0.5)) / self.slope_capacity

    def advance(self, comfort_index: float, commitment_kw: float, step: float) -> float:
        """Exact step of dε/dt = (R − S_a(ε − ½))/S_b with R held."""
        equilibrium = 0.5 + commitment_kw / self.decay_capacity
        return equilibrium + (comfort_index - equilibrium) * math.exp(
            -step * self.decay_capacity / self.slope_capacity)


@dataclass
class CampusLoopState:
    """The campus-meter loop's integral correction c and the event's metered baseline."""

    correction_kw: float = 0.0
    baseline_power_kw: float | None = None  # the metered campus power's pre-event anchor
    baseline_ambient: float = 0.0  # the ambient it was read at (a mean: over the same readings)
    baseline_kw: float | None = None  # the last tick's: the anchor, day-of adjusted after it
    anchor_buildings: int | None = None  # how many buildings the meter summed (None: unknown)
    active_s: float | None = None  # the last tick a plan asked for a change (event, recovery)


class TrajectoryGenerator:
    """Steps the leader's reference (ε_ref, ξ_ref) along a schedule, one control period a call."""

    def __init__(self, schedule: CommitmentSchedule, model: BuildingParameters, leader: int,
                 step: float, campus_loop: bool = False, loop_time_constant: float = 600.0,
                 loop_authority: float = 0.3, settle_s: float = 300.0,
                 following: NDArray[np.bool_] | None = None,
                 following_for: Callable[[CommitmentSchedule], NDArray[np.bool_]] | None = None,
                 participation: Participation | None = None) -> None:
        """Who the sums count (edge_agent/core/saturation.py): ``participation``, tick by tick
        from the ambient each ``reference`` is given (saturation, and who is cut off behind
        it, as the buildings see it); else ``following`` (default all), or ``following_for``
        each new schedule (fixed over the plan: the paper modes, as before)."""
        self.schedule = schedule
        self._model, self._leader, self._following_for = model, leader, following_for
        self.participation = participation
        if participation is not None:
            participation.plan(schedule)
            following = participation.following if participation.following.any() else None
        elif following is None and following_for is not None:
            following = following_for(schedule)
        self.outside = NonFollowing(model, following, step)
        self.aggregate = CampusAggregate.from_model(model, leader, self.outside.mask)
        self.step_s = step
        self.campus_loop = campus_loop
        self.loop_time_constant = loop_time_constant
        self.loop_authority = loop_authority
        self.settle_s = settle_s
        self.comfort_index = 0.5
        self.loop = CampusLoopState()
        self._drawn_cache: tuple[float, FloatArray] | None = None
        self._previous_effective: float | None = None
        self._previous_outside_kw = 0.0
        self._rate = 0.0  # ξ_ref of the last reference
        self.recovery = self._recovery_leg(schedule)

    def _recovery_leg(self, schedule: CommitmentSchedule) -> RecoveryLeg:
        agg = self.aggregate
        return RecoveryLeg(schedule.recovery, Aggregate(agg.decay_capacity, agg.slope_capacity),
                           schedule.peak_kw, schedule.end_s, schedule.changes[-1].ramp_s,
                           ends_at_zero=schedule.changes[-1].level_kw == 0.0)

    def replace_schedule(self, schedule: CommitmentSchedule) -> None:
        """A newer plan takes over from the current state (no jump in ε_ref)."""
        same_end = (schedule.end_s, schedule.recovery) == (self.schedule.end_s,
                                                           self.schedule.recovery)
        self.schedule = schedule
        following = None if self._following_for is None or self.participation is not None \
            else self._following_for(schedule)
        if self.participation is not None and self.participation.plan(schedule) \
                and self.participation.following.any():
            following = self.participation.following
        if following is not None:
            self.outside.base = following
            self._sum_followers()
        if not same_end or (following is not None and self.recovery.cap_kw is None):
            self.recovery = self._recovery_leg(schedule)

    def _sum_followers(self) -> None:
        """S_a, S_b over who follows now; the recovery leg plans with the same sums."""
        self.aggregate = agg = CampusAggregate.from_model(self._model, self._leader,
                                                          self.outside.mask)
        self.recovery.agg = Aggregate(agg.decay_capacity, agg.slope_capacity)

    def _update_loop(self, t: float, commitment: float, campus_meter_kw: float | None,
                     ambient: float, meter_buildings: int | None) -> None:
        loop = self.loop
        if campus_meter_kw is None:
            return
        before_event = t < self.schedule.start_s
        if commitment != 0.0:
            loop.active_s = t
        anchor = loop.baseline_power_kw
        at_rest = loop.active_s is None or t - loop.active_s >= ANCHOR_TIME_CONSTANT_S
        if anchor is None or (before_event and (not at_rest
                                                or loop.anchor_buildings != meter_buildings)):
            # one reading: the first (mid-event: the only one); the last while a plan's tail
            # still moves the meter (a mean would lag it), or while the meter sums another
            # number of buildings (agents starting one by one)
            anchor, loop.baseline_ambient = campus_meter_kw, ambient
            loop.anchor_buildings = meter_buildings
        elif before_event:  # at rest: the mean (day-of adjustment by the model's ambient later)
            share = -math.expm1(-self.step_s / ANCHOR_TIME_CONSTANT_S)
            anchor += share * (campus_meter_kw - anchor)
            loop.baseline_ambient += share * (ambient - loop.baseline_ambient)
        loop.baseline_power_kw = loop.baseline_kw = anchor
        if before_event:
            return
        # a building at its rated power draws no more as it gets warmer (saturation.py)
        drawn = self._model.drawn_without_dr
        baseline = anchor + float(np.sum(drawn(ambient) - self._drawn_at(loop.baseline_ambient)))
        loop.baseline_kw = baseline
        delivered = baseline - campus_meter_kw
        change = self.schedule.changes[self.schedule.change_index(t)]
        settling = t < change.time_s + change.ramp_s + self.settle_s
        # a recovery leg (negative commitment) is tracked on the meter too: its cap holds
        if commitment == 0.0:
            loop.correction_kw *= max(0.0, 1.0 - self.step_s / self.loop_time_constant)
        elif not settling:
            loop.correction_kw += self.step_s * (commitment - delivered) / self.loop_time_constant
            # of the event's size, not of the level now: a model's error is mostly its
            # baseline's, which a commitment revised down (Scenario B) does not shrink
            bound = self.loop_authority * max(abs(commitment), self.schedule.peak_kw)
            loop.correction_kw = min(max(loop.correction_kw, -bound), bound)

    def _drawn_at(self, ambient: float) -> FloatArray:
        """drawn_without_dr at the baseline's ambient, computed when it changes (it is fixed
        from the event's start on: one (n,) evaluation less per tick)."""
        if self._drawn_cache is None or self._drawn_cache[0] != ambient:
            self._drawn_cache = (ambient, self._model.drawn_without_dr(ambient))
        return self._drawn_cache[1]

    def _update_participation(self, ambient: float | None) -> bool:
        """Who follows after this ambient reading (None: no reading, hold); whether it
        changed (the caller then sums S_a, S_b anew, for the recovery leg too)."""
        if self.participation is None or ambient is None or \
                not self.participation.update(ambient):
            return False
        following = self.participation.following
        if not following.any():  # nobody can follow (the leader saturated): hold the sums
            return False
        self.outside.base = following
        return True

    def reference(self, t: float, campus_meter_kw: float | None = None,
                  ambient: float | None = None, not_following: Mapping[int, float] | None = None,
                  rejoining: Mapping[int, float] | None = None,
                  unheard: Collection[int] = (),
                  meter_buildings: int | None = None) -> PlanReference:
        """The plan at time t; call once per control period, in time order.
        ``ambient``: the leader's reading [°C] (None: none, the participation is held);
        ``not_following``: building index → metered kW of the buildings that said they do not
        follow at this tick (the campus meter's list; None: unknown, as before);
        ``rejoining``: those that follow again since shortly, with theirs; ``unheard``: those
        the meter never heard (at their baseline: out of the sums, delivering nothing);
        ``meter_buildings``: how many buildings' readings the meter summed."""
        air = 0.0 if ambient is None else ambient
        commitment = self.schedule.level_at(t)
        joined = self._update_participation(ambient)
        planned = self.recovery.commitment(t, commitment, self.comfort_index)
        if self.campus_loop:
            self._update_loop(t, planned, campus_meter_kw, air, meter_buildings)
        effective = planned + self.loop.correction_kw
        changed = self.outside.update(not_following, air, self.comfort_index, self._rate,
                                      committing=planned != 0.0, rejoining=rejoining,
                                      unheard=unheard) or joined
        if changed:
            self._sum_followers()
        outside_kw = self.outside.delivered_kw  # what the non-followers deliver themselves
        aggregate = self.aggregate
        rate = aggregate.rate_for(effective - outside_kw, self.comfort_index)
        effective_rate = self.schedule.rate_at(t) if self._previous_effective is None else \
            (effective - self._previous_effective) / self.step_s
        if not changed:  # the followers' part changes as the others' delivery does
            effective_rate -= (outside_kw - self._previous_outside_kw) / self.step_s
        acceleration = (effective_rate - aggregate.decay_capacity * rate) / \
            aggregate.slope_capacity
        reference = PlanReference(comfort_index=self.comfort_index, comfort_rate=rate,
                                  input_effect=acceleration - aggregate.leader_a * rate,
                                  commitment_kw=commitment)
        self._previous_effective, self._previous_outside_kw, self._rate = \
            effective, outside_kw, rate
        self.comfort_index = float(aggregate.advance(self.comfort_index, effective - outside_kw,
                                                     self.step_s))
        return reference

    @property
    def model_ids(self) -> tuple[str, ...]:
        return self._model.ids

    @property
    def effective_commitment_kw(self) -> float:
        return (self._previous_effective or 0.0)


def leader_trajectory(schedule: CommitmentSchedule, model: BuildingParameters, leader: int,
                      times: FloatArray, following: NDArray[np.bool_] | None = None
                      ) -> tuple[FloatArray, FloatArray]:
    """(ε_ref, ξ_ref) of the open-loop plan at uniformly spaced ``times``."""
    comfort, rate, _ = participating_trajectory(schedule, model, leader, times,
                                                following=following)
    return comfort, rate


def participating_trajectory(schedule: CommitmentSchedule, model: BuildingParameters,
                             leader: int, times: FloatArray,
                             following: NDArray[np.bool_] | None = None,
                             ambient: FloatArray | None = None,
                             participation: Participation | None = None
                             ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """(ε_ref, ξ_ref, who the sums count (T, n)) of the open-loop plan at uniformly spaced
    ``times``; with ``participation``, stepped on ``ambient`` (one value per time) as the
    leader steps it on its readings."""
    step = float(times[1] - times[0]) if len(times) > 1 else 1.0
    generator = TrajectoryGenerator(schedule, model, leader, step, following=following,
                                    participation=participation)
    comfort, rate = np.empty(len(times)), np.empty(len(times))
    counted = np.empty((len(times), len(model)), dtype=bool)
    for k, t in enumerate(times):
        ref = generator.reference(float(t), ambient=None if ambient is None
                                  else float(ambient[k]))
        comfort[k], rate[k] = ref.comfort_index, ref.comfort_rate
        counted[k] = generator.outside.mask
    return comfort, rate, counted
