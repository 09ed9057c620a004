"""The recovery after an event, seen by the manager: predicted, checked, measured.

``plan_recovery`` predicts what the leader's recovery leg (``edge_agent/core/recovery.py``) will do
after a schedule: the cap it holds, the rebound peak, when every building is back within the
tolerance of its pre-event comfort index, the energy paid back; and refuses what cannot be:
a recover-by time that needs more than the manager's cap, or a rebound that some building
cannot draw at the ambient of the recovery.  ``recovery_kpis`` measures the same quantities on
a simulation; ``snap_back`` is the thermostat baseline (every building back to setpoint at its
ramp limit) that the benchmark prints beside them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from edge_agent.core import saturation
from edge_agent.core.arrays import FloatArray
from edge_agent.core.modes import BASELINE_ESTIMATORS
from edge_agent.core.recovery import (
    TRACKING_MARGIN,
    Aggregate,
    energy_paid_back_kj,
    time_to_baseline,
    time_to_comfort,
)
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.thermal import AmbientProfile, BuildingParameters, ThermalPlant
from edge_agent.core.trajectory import TrajectoryGenerator

PRE_EVENT_WINDOW_S = 600.0


@dataclass(frozen=True)
class RecoveryPlan:
    enabled: bool
    cap_kw: float = 0.0  # the rebound cap (the manager's, the recover-by one, or the default)
    held_kw: float = 0.0  # what the leader plans for: cap less the tracking margin
    start_comfort_index: float = 0.5  # ε_ref when the last change has ramped
    time_to_comfort_s: float = 0.0  # after the last change, until every building is back
    time_to_baseline_s: float = 0.0  # after the last change, until the rebound has ended
    energy_paid_back_kwh: float = 0.0
    feasible: bool = True
    problem: str = ""  # why not, naming the building or the pair
    max_cap_kw: float = math.inf  # the largest rebound the campus can draw

    def describe(self) -> str:
        if not self.enabled:
            return "recovery off: back to baseline power, comfort drifts back over R·C"
        return (f"rebound cap {self.cap_kw:.0f} kW (planned {self.held_kw:.0f} kW), back within "
                f"tolerance {self.time_to_comfort_s / 60:.0f} min after the event, "
                f"{self.energy_paid_back_kwh:.0f} kWh paid back")


def aggregate_of(generator: TrajectoryGenerator) -> Aggregate:
    return Aggregate(generator.aggregate.decay_capacity, generator.aggregate.slope_capacity)


def plan_recovery(schedule: CommitmentSchedule, model: BuildingParameters, leader: int,
                  ambient: AmbientProfile, step: float = 30.0,
                  following: NDArray[np.bool_] | None = None) -> RecoveryPlan:
    """Predict and check the recovery leg of ``schedule`` (analytic after the event);
    ``following``: the buildings that follow (default all; see edge_agent/core/saturation.py)."""
    if not schedule.recovers:
        return RecoveryPlan(enabled=False)
    generator = TrajectoryGenerator(schedule, model, leader, step, following=following)
    for t in np.arange(schedule.start_s, schedule.end_s + 0.5 * step, step):
        generator.reference(float(t))  # the leg resolves its cap at end_s
    leg = generator.recovery
    choice = schedule.recovery
    agg = aggregate_of(generator)
    x0 = (leg.start_comfort_index or 0.5) - 0.5
    cap = leg.cap_kw or 0.0
    ramp = leg.ramp_s
    held = leg.held_kw
    duration = float(time_to_comfort(x0, held, ramp, choice.tolerance, agg))
    back_to_baseline = time_to_baseline(x0, held, ramp, agg)
    largest, building = _largest_cap(model, agg, x0, ambient, schedule.end_s,
                                     back_to_baseline, following)
    problem = ""
    if leg.impossible:
        problem = (f"no rebound recovers within {(choice.within_s or 0.0) / 60:.0f} min: "
                   "the comfort debt is too large")
    elif choice.within_s is not None and choice.cap_kw is not None and \
            duration > choice.within_s * (1 + 1e-9):
        problem = (f"recovering within {choice.within_s / 60:.0f} min needs more than the cap "
                   f"of {cap:.0f} kW, which takes {duration / 60:.0f} min")
    elif cap > largest:
        problem = (f"a rebound of {cap:.0f} kW is more than the campus can draw: {building} "
                   f"reaches its rated power at {largest:.0f} kW")
    return RecoveryPlan(
        enabled=True, cap_kw=cap, held_kw=held, start_comfort_index=x0 + 0.5,
        time_to_comfort_s=duration, time_to_baseline_s=back_to_baseline,
        energy_paid_back_kwh=energy_paid_back_kj(x0, held, ramp, agg) / 3600.0,
        feasible=not problem, problem=problem, max_cap_kw=largest)


def _largest_cap(model: BuildingParameters, agg: Aggregate, x0: float, ambient: AmbientProfile,
                 end_s: float, duration_s: float, following: NDArray[np.bool_] | None
                 ) -> tuple[float, str]:
    """The largest held rebound that no building's rated power forbids, and who binds.

    During the hold building i draws (held/S_b + x(S_a/S_b − |a_i|))/|b_i| above its baseline,
    linear in x, so x = x0 and x = 0 bound it; the ambient is the warmest of the recovery.
    """
    window = np.linspace(end_s, end_s + max(duration_s, 1.0), 32)
    baseline = model.counterfactual_power(float(np.max(ambient(window))))
    headroom = model.max_power - baseline
    extra = np.maximum(x0 * (agg.decay / agg.slope - np.abs(model.a)), 0.0) * model.flexibility
    with np.errstate(divide="ignore"):
        per_building = (headroom - extra) * agg.slope / model.flexibility
    if following is not None:
        per_building = np.where(following, per_building, np.inf)
    k = int(np.argmin(per_building))
    return max(float(per_building[k]), 0.0) / (1.0 - TRACKING_MARGIN), model.ids[k]


def fit_default_cap(schedule: CommitmentSchedule, model: BuildingParameters, leader: int,
                    ambient: AmbientProfile, following: NDArray[np.bool_] | None = None
                    ) -> CommitmentSchedule:
    """The schedule with the default cap lowered, explicitly, to 95 % of what the campus can
    draw when it could not draw the default (a hot day); a manager's own choice is kept (and
    refused by the preview if it is impossible)."""
    choice = schedule.recovery
    if not schedule.recovers or choice.cap_kw is not None or choice.within_s is not None:
        return schedule
    plan = plan_recovery(schedule, model, leader, ambient, following=following)
    if plan.cap_kw <= plan.max_cap_kw or plan.max_cap_kw <= 0:
        return schedule
    fitted = choice.model_copy(update={"cap_kw": 0.95 * plan.max_cap_kw})
    return schedule.model_copy(update={"recovery": fitted})


def fit_and_plan(schedule: CommitmentSchedule, model: BuildingParameters, leader: int,
                 ambient: AmbientProfile, following: NDArray[np.bool_] | None = None
                 ) -> tuple[CommitmentSchedule, RecoveryPlan]:
    """:func:`fit_default_cap` and the plan of the schedule it returns, planned once when the
    default cap stands (the simulator's use: planning is the price of a few steps)."""
    choice = schedule.recovery
    if not schedule.recovers or choice.cap_kw is not None or choice.within_s is not None:
        return schedule, plan_recovery(schedule, model, leader, ambient, following=following)
    plan = plan_recovery(schedule, model, leader, ambient, following=following)
    if plan.cap_kw <= plan.max_cap_kw or plan.max_cap_kw <= 0:
        return schedule, plan
    fitted = schedule.model_copy(
        update={"recovery": choice.model_copy(update={"cap_kw": 0.95 * plan.max_cap_kw})})
    return fitted, plan_recovery(fitted, model, leader, ambient, following=following)


def tail_of(plan: RecoveryPlan) -> float:
    """Simulated time the recovery of ``plan`` needs after the event (0 without one)."""
    return plan.time_to_baseline_s if plan.enabled and plan.feasible else 0.0


def recovery_tail_s(schedule: CommitmentSchedule, model: BuildingParameters, leader: int,
                    ambient: AmbientProfile, following: NDArray[np.bool_] | None = None
                    ) -> float:
    """Simulated time the recovery needs after the event (0 without one)."""
    return tail_of(plan_recovery(schedule, model, leader, ambient, following=following))


def pre_event_window(time: FloatArray, start_s: float) -> NDArray[np.bool_]:
    """The samples of the window before the event (the first sample if it has none)."""
    window = (time >= start_s - PRE_EVENT_WINDOW_S) & (time < start_s)
    return np.asarray(window if window.any() else time <= time[0])


def pre_event_comfort(time: FloatArray, comfort: FloatArray, start_s: float) -> FloatArray:
    """Each building's mean ε over the window before the event."""
    window = pre_event_window(time, start_s)
    return np.asarray(comfort[window].mean(axis=0), dtype=np.float64)


def comfort_return(time: FloatArray, comfort: FloatArray, start_s: float, end_s: float,
                   tolerance: float) -> tuple[float | None, float]:
    """(seconds after ``end_s`` until every building is within ``tolerance`` of its pre-event
    ε — None if not within the run —, the largest gap at the run's end)."""
    gap = np.abs(comfort - pre_event_comfort(time, comfort, start_s)).max(axis=1)
    return first_back(time, gap, end_s, tolerance), float(gap[-1])


def first_back(time: FloatArray, gap: FloatArray, end_s: float, tolerance: float
               ) -> float | None:
    """Seconds after ``end_s`` of the first sample whose ``gap`` is within ``tolerance``."""
    back = (gap <= tolerance) & (time >= end_s)
    return float(time[int(np.argmax(back))] - end_s) if back.any() else None


@dataclass(frozen=True)
class RecoveryTotals:
    """What the recovery KPIs reduce a run to (from full histories or streamed)."""

    above_kw: FloatArray  # (T,) campus power above its day-of baseline
    time_to_comfort_s: float | None  # after the event, the following buildings back
    comfort_gap_end: float  # their largest |ε − ε_pre| at the run's end
    comfort_spread_max: float  # their largest ε spread after the event (0: no sample)


def recovery_following(result: Any) -> NDArray[np.bool_]:
    """The buildings asked to come back: a saturated one warms whatever the plan."""
    campus = result.campus
    schedule: CommitmentSchedule = result.schedule
    return saturation.for_event(campus.params, campus.ambient, schedule.start_s,
                                schedule.end_s, campus.graph.source, campus.graph.target,
                                campus.leader)


def recovery_totals(result: Any, baseline: FloatArray) -> RecoveryTotals:
    """The recovery totals of a run that kept its full histories."""
    schedule: CommitmentSchedule = result.schedule
    time = result.time
    after = time >= schedule.end_s
    following = recovery_following(result)
    back, gap_end = comfort_return(time, result.comfort_index[:, following], schedule.start_s,
                                   schedule.end_s, schedule.recovery.tolerance)
    comfort = result.comfort_index[after][:, following]
    return RecoveryTotals(
        above_kw=(result.power - baseline).sum(axis=1), time_to_comfort_s=back,
        comfort_gap_end=gap_end,
        comfort_spread_max=float((comfort.max(axis=1) - comfort.min(axis=1)).max())
        if after.any() else 0.0)


def recovery_kpis(result: Any, baseline: FloatArray) -> dict[str, Any]:
    """The recovery block of ``simulate --json``, measured on the true plant."""
    return recovery_block(result, recovery_totals(result, baseline))


def recovery_block(result: Any, totals: RecoveryTotals) -> dict[str, Any]:
    """The recovery block from a run's totals; the plan is the one the run followed when it
    carries it (``result.recovery_plan``), else planned again."""
    schedule: CommitmentSchedule = result.schedule
    time = result.time
    step = float(time[1] - time[0])
    after = time >= schedule.end_s
    above = totals.above_kw
    plan: RecoveryPlan | None = getattr(result, "recovery_plan", None)
    if plan is None:
        campus = result.campus
        plan = plan_recovery(schedule, result.model, campus.leader, campus.ambient,
                             following=recovery_following(result))
    # the baselines (open loop: R*/N each; fixed offset: +1.1 °C each) follow no
    # trajectory: they have no recovery
    followed = plan.enabled and result.mode.estimator not in BASELINE_ESTIMATORS
    return {
        "enabled": followed,
        "cap_kw": plan.cap_kw if followed else None,
        "rebound_peak_kw": float(above[after].max()) if after.any() else 0.0,
        "time_to_comfort_s": totals.time_to_comfort_s,
        "predicted_time_to_comfort_s": plan.time_to_comfort_s if followed else None,
        "tolerance": schedule.recovery.tolerance,
        "comfort_gap_end": totals.comfort_gap_end,
        "comfort_spread_max": totals.comfort_spread_max,
        "energy_paid_back_kwh": float(np.sum(above[after]) * step / 3600.0),
        # the rebound against the leader's plan for it, 10 min after the recovery began
        "tracking_rms_kw": _rms(above + result.effective_commitment,
                                time >= schedule.end_s + 600.0) if followed else None,
    }


def _rms(error: FloatArray, mask: NDArray[np.bool_]) -> float | None:
    return float(np.sqrt(np.mean(error[mask] ** 2))) if mask.any() else None


def snap_back(result: Any, tolerance: float | None = None, horizon_s: float = 4 * 3600.0
              ) -> dict[str, Any]:
    """Thermostat baseline: from the state at the event's end, each building cools at its
    ramp limit (up to rated power) until it is back at its setpoint, then returns to its
    baseline at its ramp limit.  Returns the recovery KPIs of that snap-back; its time to
    comfort is one-sided (every ε_i down to within tolerance above its pre-event value),
    since a snap-back overshoots below the setpoint."""
    schedule: CommitmentSchedule = result.schedule
    campus = result.campus
    params = campus.params
    tolerance = schedule.recovery.tolerance if tolerance is None else tolerance
    time = result.time
    k = min(int(np.searchsorted(time, schedule.end_s)), len(time) - 1)
    step = float(time[1] - time[0])
    plant = ThermalPlant(params, result.temperature[k], result.power[k])
    pre = pre_event_comfort(time, result.comfort_index, schedule.start_s)
    times = time[k] + step * np.arange(int(horizon_s / step))
    above, back_at = np.empty(len(times)), None
    cooling = np.ones(len(params), dtype=bool)
    for j, t in enumerate(times):
        baseline = params.counterfactual_power(float(campus.ambient(t)))
        above[j] = float((plant.power - baseline).sum())
        cooling &= plant.temperature > params.setpoint
        target = np.where(cooling, params.max_power, np.clip(baseline, 0.0, params.max_power))
        # one-sided: a thermostat overshoots below its setpoint when it stops cooling
        excess = (params.comfort_index(plant.temperature) - pre).max()
        if back_at is None and excess <= tolerance:
            back_at = float(t - schedule.end_s)
        plant.step((target - plant.power) / step, float(campus.ambient(t + 0.5 * step)), step)
    return {"rebound_peak_kw": float(above.max()), "time_to_comfort_s": back_at,
            "energy_paid_back_kwh": float(np.sum(above) * step / 3600.0)}
