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
from leader_console.simulation.rebound import recovery_kpis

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


def event_kpis(result: Any, scenario: str = "custom", settle_s: float = SETTLE_S
               ) -> dict[str, Any]:
    """All KPIs of a :class:`~leader_console.simulation.simulate.SimulationResult` as plain
    JSON types."""
    time = result.time
    schedule: CommitmentSchedule = result.schedule
    params = result.campus.params
    ids = params.ids
    step = float(time[1] - time[0])
    baseline = day_of_baseline(time, result.power, result.counterfactual, schedule.start_s)
    reduction = baseline - result.power  # (T, n)
    campus_reduction = reduction.sum(axis=1)
    tracking = commitment_tracking(time, campus_reduction, schedule, settle_s)
    k0 = min(int(np.searchsorted(time, schedule.start_s)), len(time) - 1)
    during = time >= schedule.start_s
    in_event = (time >= schedule.start_s) & (time < schedule.end_s)
    hours = float(np.count_nonzero(during)) * step / 3600.0

    deviation = np.abs(result.temperature - params.setpoint)
    discomfort = np.sum(np.maximum(deviation - params.tolerance, 0.0)[during], axis=0) * step \
        / 3600.0
    band_use = (deviation / params.tolerance)[during]
    comfort = result.comfort_index[during]
    spread = comfort.max(axis=1) - comfort.min(axis=1)
    settled = settled_mask(time, schedule, settle_s)
    consensus_gap = np.abs(result.comfort_index - result.comfort_index[:, [result.campus.leader]])
    power_variation = np.sum(np.abs(np.diff(result.power[during], axis=0))) / hours
    reversals = sign_reversals(result.ramp[during]) / hours
    total = float(np.sum(campus_reduction[in_event]))
    observer_error = result.observer_error[settled]

    return {
        "scenario": scenario,
        "mode": result.mode.name,
        "schedule": schedule.describe(result.campus.calendar),
        "step_s": step,
        "baseline_kw": float(baseline[k0].sum()),
        "commitment": {**asdict(tracking), "peak_kw": schedule.peak_kw},
        "comfort": {
            "discomfort_kh": dict(zip(ids, map(float, discomfort), strict=True)),
            "band_use_max": float(band_use.max()),
            "comfort_index_max": float(comfort.max()),
            "comfort_spread_max": float(spread.max()),
            "consensus_gap_max_settled": float(consensus_gap[settled].max()) if settled.any()
            else float("nan"),
        },
        "actuation": {
            "power_variation_kw_per_h": float(power_variation),
            "input_sign_reversals_per_h": float(reversals.mean()),
        },
        "observer": {
            "comfort_error_max": float(np.abs(observer_error[..., 0]).max())
            if observer_error.size else float("nan"),
            "rate_error_max_per_s": float(np.abs(observer_error[..., 1]).max())
            if observer_error.size else float("nan"),
        },
        "buildings": {
            building: {
                "baseline_kw": float(baseline[k0, i]),
                "reduction_share": float(np.sum(reduction[in_event, i]) / total)
                if total else float("nan"),
                "discomfort_kh": float(discomfort[i]),
                "comfort_index_max": float(comfort[:, i].max()),
            }
            for i, building in enumerate(ids)
        },
        "recovery": recovery_kpis(result, baseline),
        "wall_time_s": float(result.wall_time_s),
    }
