"""What a plan would do, before the manager commits to it.

The preview runs the in-process simulator (the same observer and controller code the buildings
run) noise-free on the campus file, and reports the feasibility ceiling, the leader's comfort
trajectory at each change, each building's share per stage, its predicted temperature at the
end of the event against its band, and the campus power against its baseline.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict

from edge_agent.core.modes import DEFAULT_MODE
from edge_agent.core.schedule import CommitmentSchedule
from leader_console.planning.feasibility import Feasibility, feasibility
from leader_console.settlement.predicted_credit import CreditFunction, CreditPrediction
from leader_console.simulation.kpi import day_of_baseline
from leader_console.simulation.rebound import fit_default_cap, plan_recovery, recovery_kpis
from leader_console.simulation.simulate import Campus, SimulationOptions, following_for, simulate


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class StagePreview(_Frozen):
    start: str
    commitment_kw: float
    campus_power_kw: float
    baseline_kw: float
    leader_comfort_index: float
    share_kw: dict[str, float]  # mean reduction per building over the stage's settled part


class BuildingEnd(_Frozen):
    temperature_c: float
    band_low_c: float
    band_high_c: float
    within_band: bool


class RecoveryPreview(_Frozen):
    """The recovery leg after the last change (edge_agent/core/recovery.py), predicted."""

    enabled: bool
    rebound_cap_kw: float = 0.0
    rebound_peak_kw: float = 0.0  # in the noise-free preview simulation
    time_to_comfort_s: float = 0.0  # analytic, after the last change has ramped
    comfort_back_at: str = ""
    energy_paid_back_kwh: float = 0.0
    max_rebound_kw: float = 0.0  # what the campus could draw at the recovery's ambient
    feasible: bool = True
    problem: str = ""


class Preview(_Frozen):
    schedule: str
    feasible: bool
    ceiling_kw: float
    binding_building: str
    binding_limit: str
    saturation: str = ""  # who cannot follow at the event's ambient (planner.Feasibility)
    # left out by the manager, and who is cut off behind them (edge_agent/core/participation.py)
    excluded: str = ""
    weather: str = "daily profile"  # the outdoor air evaluated (edge_agent/core/weather.py)
    stages: list[StagePreview]
    end_of_event: dict[str, BuildingEnd]
    predicted_rms_error_kw: float
    computed_in_s: float
    recovery: RecoveryPreview = RecoveryPreview(enabled=False)
    # the settlement method on the meter history (settlement/predicted_credit.py), if any
    credit: CreditPrediction | None = None

    within_ceiling: bool = True

    @property
    def reason(self) -> str:
        """Why the plan is refused, in one line ('' if it is feasible)."""
        if not self.within_ceiling:
            return (f"exceeds the ceiling of {self.ceiling_kw:.1f} kW ({self.binding_building} "
                    f"binds: {self.binding_limit})"
                    + (f"; {self.saturation}" if self.saturation else ""))
        return self.recovery.problem

    def summary(self) -> dict[str, Any]:
        """What the event log keeps of the preview a decision was based on."""
        return {"feasible": self.feasible, "ceiling_kw": round(self.ceiling_kw, 1),
                "binding_building": self.binding_building, "weather": self.weather,
                **({"excluded": self.excluded} if self.excluded else {}),
                "stages": [(s.start, s.commitment_kw) for s in self.stages],
                "end_temperatures_c": {k: round(v.temperature_c, 2)
                                       for k, v in self.end_of_event.items()},
                "recovery": {"cap_kw": round(self.recovery.rebound_cap_kw, 1),
                             "time_to_comfort_s": round(self.recovery.time_to_comfort_s)}
                if self.recovery.enabled else None} | (
            {} if self.credit is None else {"predicted_credit": self.credit.model_dump()})


def fitted(campus: Campus, schedule: CommitmentSchedule) -> CommitmentSchedule:
    """``schedule`` with its default rebound cap fitted to what the campus can draw."""
    return fit_default_cap(schedule, campus.params, campus.leader, campus.ambient,
                           following_for(campus, schedule))


def preview(campus: Campus, schedule: CommitmentSchedule, mode: str = DEFAULT_MODE,
            credit: CreditFunction | None = None) -> Preview:
    started = time.perf_counter()
    schedule = fitted(campus, schedule)
    check = feasibility(schedule, campus.params, campus.leader, campus.ambient,
                        edges=(campus.graph.source, campus.graph.target),
                        excluded=campus.excluded_mask if campus.excluded else None)
    result = simulate(campus, schedule, SimulationOptions(mode=mode, sensor_noise=0.0,
                                                          quantization=0.0, lead_s=600.0,
                                                          tail_s=900.0))
    t = result.time
    baseline = day_of_baseline(t, result.power, result.counterfactual, schedule.start_s)
    reduction = baseline - result.power
    ids = list(result.ids)
    stages = []
    changes = schedule.changes
    for k, change in enumerate(changes):
        end = changes[k + 1].time_s if k + 1 < len(changes) else change.time_s + \
            change.ramp_s + 600.0
        settled = (t >= min(change.time_s + change.ramp_s, end - 60.0)) & (t < end)
        if not settled.any():
            settled = (t >= change.time_s) & (t < end)
        stages.append(StagePreview(
            start=campus.calendar.format_time(change.time_s),
            commitment_kw=change.level_kw,
            campus_power_kw=float(result.power[settled].sum(axis=1).mean()),
            baseline_kw=float(baseline[settled].sum(axis=1).mean()),
            leader_comfort_index=float(result.reference[settled, 0][-1]),
            share_kw={b: float(reduction[settled, i].mean()) for i, b in enumerate(ids)}))
    k_end = min(int(np.searchsorted(t, schedule.changes[-1].time_s)), len(t) - 1)
    params = campus.params
    low, high = params.setpoint - params.tolerance, params.setpoint + params.tolerance
    end_of_event = {
        b: BuildingEnd(temperature_c=float(result.temperature[k_end, i]),
                       band_low_c=float(low[i]), band_high_c=float(high[i]),
                       within_band=bool(low[i] <= result.temperature[k_end, i] <= high[i]))
        for i, b in enumerate(ids)}
    error = reduction.sum(axis=1) - schedule.level(t)
    in_event = (t >= schedule.start_s) & ((t < schedule.end_s) | (not schedule.recovers))
    rebound = _recovery_preview(campus, schedule, result, baseline)
    return Preview(schedule=schedule.describe(campus.calendar),
                   feasible=check.feasible and rebound.feasible,
                   recovery=rebound, within_ceiling=check.feasible,
                   saturation=check.saturation_note(), weather=campus.ambient.source,
                   excluded=_excluded_note(check),
                   ceiling_kw=check.ceiling_kw, binding_building=check.binding_building,
                   binding_limit=check.binding_limit, stages=stages, end_of_event=end_of_event,
                   predicted_rms_error_kw=float(np.sqrt(np.mean(error[in_event] ** 2))),
                   credit=None if credit is None else credit(campus, schedule, result),
                   computed_in_s=time.perf_counter() - started)


def _excluded_note(check: Feasibility) -> str:
    """'' or who sits the event out, and who is cut off behind them, in one line."""
    if not check.excluded:
        return ""
    behind = [b for b in check.cut_off if b not in check.excluded]
    return (f"{', '.join(check.excluded)} excluded (baseline kept, no shed)"
            + (f"; {', '.join(behind)} cut off behind, back to baseline" if behind else "")
            + "; the others carry the commitment")


def _recovery_preview(campus: Campus, schedule: CommitmentSchedule, result: Any,
                      baseline: Any) -> RecoveryPreview:
    plan = plan_recovery(schedule, campus.params, campus.leader, campus.ambient,
                         following=following_for(campus, schedule))
    if not plan.enabled:
        return RecoveryPreview(enabled=False)
    measured = recovery_kpis(result, baseline)
    return RecoveryPreview(
        enabled=True, rebound_cap_kw=plan.cap_kw, rebound_peak_kw=measured["rebound_peak_kw"],
        time_to_comfort_s=plan.time_to_comfort_s,
        comfort_back_at=campus.calendar.format(schedule.end_s + plan.time_to_comfort_s),
        energy_paid_back_kwh=plan.energy_paid_back_kwh, max_rebound_kw=plan.max_cap_kw,
        feasible=plan.feasible, problem=plan.problem)


def render(p: Preview) -> str:
    lines = [f"plan       {p.schedule}",
             f"ceiling    {p.ceiling_kw:.1f} kW ({p.binding_building} binds: {p.binding_limit})"
             f" — {'feasible' if p.feasible else 'NOT FEASIBLE'}",
             f"weather    {p.weather}"]
    if p.saturation:
        lines.append(f"saturated  {p.saturation}")
    if p.excluded:
        lines.append(f"excluded   {p.excluded}")
    ids = list(p.end_of_event)
    header = f"{'stage':<10}{'commit kW':>10}{'campus kW':>10}{'base kW':>9}{'ε_ref':>7}  " + \
        "".join(f"{b:>7}" for b in ids)
    lines += ["", "share of the reduction per building, kW", header]
    for s in p.stages:
        lines.append(f"{s.start:<10}{s.commitment_kw:>10.1f}{s.campus_power_kw:>10.1f}"
                     f"{s.baseline_kw:>9.1f}{s.leader_comfort_index:>7.3f}  "
                     + "".join(f"{s.share_kw[b]:>7.1f}" for b in ids))
    lines += ["", "temperature at the end of the event",
              f"{'building':<10}{'θ °C':>8}{'band °C':>14}"]
    for b, e in p.end_of_event.items():
        lines.append(f"{b:<10}{e.temperature_c:>8.2f}{e.band_low_c:>7.1f}–{e.band_high_c:<6.1f}"
                     f"{'' if e.within_band else '  OUTSIDE THE BAND'}")
    r = p.recovery
    if r.enabled:
        lines += ["", "recovery after the event (beyond the paper)",
                  f"  rebound cap {r.rebound_cap_kw:.1f} kW above baseline (campus can draw "
                  f"{r.max_rebound_kw:.0f} kW), predicted peak {r.rebound_peak_kw:.1f} kW",
                  f"  every building back within tolerance of its pre-event comfort by "
                  f"{r.comfort_back_at} ({r.time_to_comfort_s / 60:.0f} min after the event), "
                  f"{r.energy_paid_back_kwh:.0f} kWh paid back"]
        if r.problem:
            lines.append(f"  NOT FEASIBLE: {r.problem}")
    else:
        lines += ["", "recovery off: back to baseline power; comfort drifts back over R·C"]
    lines.append(f"\npredicted tracking RMS {p.predicted_rms_error_kw:.2f} kW "
                 f"(preview computed in {p.computed_in_s:.2f} s)")
    if p.credit is not None:
        lines.append(p.credit.line())
    return "\n".join(lines)
