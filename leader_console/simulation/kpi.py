"""Key performance indicators of a DR event (BOPTEST / CityLearn conventions, docs/design.md).

Baseline.  The counterfactual is the power that holds each building's setpoint at the same
ambient (eq. 1 at steady state with the plant's true parameters; at most its rated power, what
a saturated building draws without DR: edge_agent/core/saturation.py), aligned to the building's
metered power over the 10 minutes before the event (a utility's day-of adjustment): a building
that sat a little off its setpoint before the event, e.g. because of a quantized thermostat, is
not paid for that offset.

Commitment tracking: e(t) = campus reduction − R*(t), RMS and max outside a settling window
after each change; time until the 60 s moving average of the reduction stays within 5 % of the
new level (of the old level when the new one is 0).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from edge_agent.core.arrays import FloatArray
from edge_agent.core.schedule import CommitmentSchedule
from leader_console.simulation.rebound import RecoveryTotals, recovery_block, recovery_totals

SETTLE_S = 600.0
PRE_EVENT_WINDOW_S = 600.0


@dataclass(frozen=True)
class CommitmentKPIs:
    rms_error_kw: float
    max_error_kw: float
    rms_error_pct: float  # of the schedule's peak commitment
    time_to_5pct_s: list[float | None]  # one per change; None: never settled before the next


def day_of_baseline(time: FloatArray, power: FloatArray, counterfactual: FloatArray,
                    event_start_s: float, window_s: float = PRE_EVENT_WINDOW_S) -> FloatArray:
    """(T, n) baseline: the counterfactual shifted by each building's mean offset from it over
    the ``window_s`` before the event (one sample if the run starts later)."""
    k = min(int(np.searchsorted(time, event_start_s)), len(time) - 1)
    first = min(int(np.searchsorted(time, event_start_s - window_s)), k)
    offset = np.mean(power[first:k + 1] - counterfactual[first:k + 1], axis=0)
    return np.asarray(counterfactual + offset, dtype=np.float64)


def settled_mask(time: FloatArray, schedule: CommitmentSchedule, settle_s: float = SETTLE_S
                 ) -> NDArray[np.bool_]:
    """Samples after the event started and outside [change, change + ramp + settle); with a
    recovery leg, only until the last change has ramped (the recovery has its own KPIs)."""
    mask = time >= schedule.start_s
    if schedule.recovers:
        mask &= time < schedule.end_s
    for change in schedule.changes:
        mask &= ~((time >= change.time_s) & (time < change.time_s + change.ramp_s + settle_s))
    return np.asarray(mask)


def commitment_tracking(time: FloatArray, reduction_kw: FloatArray,
                        schedule: CommitmentSchedule, settle_s: float = SETTLE_S
                        ) -> CommitmentKPIs:
    """Tracking of R*(t) by the campus reduction, sampled at ``time`` (uniform)."""
    error = reduction_kw - schedule.level(time)
    mask = settled_mask(time, schedule, settle_s)
    rms = float(np.sqrt(np.mean(error[mask] ** 2))) if mask.any() else float("nan")
    worst = float(np.max(np.abs(error[mask]))) if mask.any() else float("nan")
    step = float(time[1] - time[0]) if len(time) > 1 else 1.0
    window = max(1, round(60.0 / step))
    average = np.convolve(reduction_kw, np.ones(window) / window, mode="full")[:len(time)]
    settle_times: list[float | None] = []
    changes = schedule.changes
    for k, change in enumerate(changes):
        end = changes[k + 1].time_s if k + 1 < len(changes) else time[-1] + step
        previous = float(schedule.level(change.time_s - 1e-6)) if k else 0.0
        tolerance = 0.05 * (change.level_kw if change.level_kw > 0 else previous)
        span = (time >= change.time_s) & (time < end)
        inside = np.abs(average[span] - change.level_kw) <= tolerance
        if inside.size == 0 or not inside[-1]:
            settle_times.append(None)
            continue
        outside = np.flatnonzero(~inside)
        first = 0 if outside.size == 0 else int(outside[-1]) + 1
        settle_times.append(float(time[span][first] - change.time_s))
    peak = schedule.peak_kw
    return CommitmentKPIs(rms_error_kw=rms, max_error_kw=worst,
                          rms_error_pct=100.0 * rms / peak if peak > 0 else float("nan"),
                          time_to_5pct_s=settle_times)


def sign_reversals(ramp: FloatArray) -> FloatArray:
    """Per building: how often u changes sign (zeros skipped)."""
    counts = np.zeros(ramp.shape[1])
    for i in range(ramp.shape[1]):
        signs = np.sign(ramp[:, i])
        signs = signs[signs != 0]
        counts[i] = np.count_nonzero(signs[1:] != signs[:-1])
    return counts


@dataclass(frozen=True)
class EventTotals:
    """What the KPIs reduce a run to: (T,) campus series and (n,) or scalar reductions over
    the buildings; from the full histories (:func:`event_totals`) or streamed step by step
    (``leader_console/simulation/streaming.py``), so that either feeds :func:`kpis_of`."""

    baseline_at_start: FloatArray  # (n,) day-of baseline at the event's first sample [kW]
    campus_reduction: FloatArray  # (T,) Σ_i baseline − power [kW]
    discomfort_kh: FloatArray  # (n,) during the event and after
    band_use_max: float
    comfort_index_max: FloatArray  # (n,) true ε, during and after
    comfort_spread_max: float
    consensus_gap_max_settled: float  # nan: no settled sample
    power_variation_kw: float  # Σ |ΔP| during and after
    sign_reversals: FloatArray  # (n,) of u, during and after
    reduction_in_event: FloatArray  # (n,) Σ baseline − power over the event [kW·samples]
    observer_comfort_error_max: float  # nan: no settled sample
    observer_rate_error_max: float
    recovery: RecoveryTotals
    settle_s: float = SETTLE_S  # of the settled samples above


def event_totals(result: Any, settle_s: float = SETTLE_S) -> EventTotals:
    """The totals of a run that kept its full histories."""
    time = result.time
    schedule: CommitmentSchedule = result.schedule
    params = result.campus.params
    step = float(time[1] - time[0])
    baseline = day_of_baseline(time, result.power, result.counterfactual, schedule.start_s)
    reduction = baseline - result.power  # (T, n)
    k0 = min(int(np.searchsorted(time, schedule.start_s)), len(time) - 1)
    during = time >= schedule.start_s
    in_event = (time >= schedule.start_s) & (time < schedule.end_s)
    deviation = np.abs(result.temperature - params.setpoint)
    comfort = result.comfort_index[during]
    settled = settled_mask(time, schedule, settle_s)
    consensus_gap = np.abs(result.comfort_index - result.comfort_index[:, [result.campus.leader]])
    observer_error = result.observer_error[settled]
    return EventTotals(
        baseline_at_start=baseline[k0],
        campus_reduction=reduction.sum(axis=1),
        discomfort_kh=np.sum(np.maximum(deviation - params.tolerance, 0.0)[during], axis=0)
        * step / 3600.0,
        band_use_max=float((deviation / params.tolerance)[during].max()),
        comfort_index_max=comfort.max(axis=0),
        comfort_spread_max=float((comfort.max(axis=1) - comfort.min(axis=1)).max()),
        consensus_gap_max_settled=float(consensus_gap[settled].max()) if settled.any()
        else float("nan"),
        power_variation_kw=float(np.sum(np.abs(np.diff(result.power[during], axis=0)))),
        sign_reversals=sign_reversals(result.ramp[during]),
        reduction_in_event=np.sum(reduction[in_event], axis=0),
        observer_comfort_error_max=float(np.abs(observer_error[..., 0]).max())
        if observer_error.size else float("nan"),
        observer_rate_error_max=float(np.abs(observer_error[..., 1]).max())
        if observer_error.size else float("nan"),
        recovery=recovery_totals(result, baseline), settle_s=settle_s)


def event_kpis(result: Any, scenario: str = "custom", settle_s: float = SETTLE_S
               ) -> dict[str, Any]:
    """All KPIs of a :class:`~leader_console.simulation.simulate.SimulationResult` (full
    histories) or a :class:`~leader_console.simulation.simulate.StreamedResult` (KPIs
    streamed during the run) as plain JSON types."""
    streamed: EventTotals | None = getattr(result, "totals", None)
    if streamed is not None and streamed.settle_s != settle_s:
        raise ValueError(f"this run streamed its KPIs with a settling window of "
                         f"{streamed.settle_s:g} s, not {settle_s:g} s: simulate it with "
                         "history='full' or that window")
    totals = streamed if streamed is not None else event_totals(result, settle_s)
    return kpis_of(result, totals, scenario, settle_s)


def kpis_of(result: Any, totals: EventTotals, scenario: str = "custom",
            settle_s: float = SETTLE_S) -> dict[str, Any]:
    """The KPI block of ``simulate --json`` from a run's totals and (T,) series."""
    time = result.time
    schedule: CommitmentSchedule = result.schedule
    ids = result.campus.params.ids
    step = float(time[1] - time[0])
    campus_reduction = totals.campus_reduction
    tracking = commitment_tracking(time, campus_reduction, schedule, settle_s)
    in_event = (time >= schedule.start_s) & (time < schedule.end_s)
    hours = float(np.count_nonzero(time >= schedule.start_s)) * step / 3600.0
    discomfort = totals.discomfort_kh
    total = float(np.sum(campus_reduction[in_event]))
    baseline = totals.baseline_at_start
    comfort_max = totals.comfort_index_max
    return {
        "scenario": scenario,
        "mode": result.mode.name,
        "schedule": schedule.describe(result.campus.calendar),
        "step_s": step,
        "baseline_kw": float(baseline.sum()),
        "commitment": {**asdict(tracking), "peak_kw": schedule.peak_kw},
        "comfort": {
            "discomfort_kh": dict(zip(ids, map(float, discomfort), strict=True)),
            "band_use_max": totals.band_use_max,
            "comfort_index_max": float(comfort_max.max()),
            "comfort_spread_max": totals.comfort_spread_max,
            "consensus_gap_max_settled": totals.consensus_gap_max_settled,
        },
        "actuation": {
            "power_variation_kw_per_h": totals.power_variation_kw / hours,
            "input_sign_reversals_per_h": float((totals.sign_reversals / hours).mean()),
        },
        "observer": {
            "comfort_error_max": totals.observer_comfort_error_max,
            "rate_error_max_per_s": totals.observer_rate_error_max,
        },
        "buildings": {
            building: {
                "baseline_kw": float(baseline[i]),
                "reduction_share": float(totals.reduction_in_event[i] / total)
                if total else float("nan"),
                "discomfort_kh": float(discomfort[i]),
                "comfort_index_max": float(comfort_max[i]),
            }
            for i, building in enumerate(ids)
        },
        "recovery": recovery_block(result, totals.recovery),
        "wall_time_s": float(result.wall_time_s),
    }
