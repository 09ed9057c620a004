"""What the utility would credit for a plan: its baseline rule on our history and our forecast.

The preview's reduction is against the model's counterfactual; the campus is paid against the
program's settlement baseline.  This applies the settlement method to the meter history (the
similar days before the event day) and to the model's predicted event-day load (the model's
no-event load at the campus file's ambient, with the simulated campus power over the
simulated span — so the day-of adjustment sees what the model expects before the event) and
reports the mean credited reduction over the event beside the model's.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict

from edge_agent.clock.calendar import CampusCalendar
from edge_agent.core.arrays import FloatArray
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.meter.history import INTERVAL_S, HistoryError, MeterHistory
from leader_console.settlement.baseline import (
    MINUTES,
    BaselineError,
    EventWindow,
    compute_baseline,
    day_loads,
    dispatched_days,
    lookback,
)
from leader_console.settlement.history_sim import no_event_load
from leader_console.settlement.holidays import campus_holidays
from leader_console.simulation.simulate import (
    Campus,
    SimulationOptions,
    SimulationResult,
    simulate,
)


class CreditPrediction(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    method: str
    event: str  # DATE HH:MM-HH:MM the credit is computed for
    model_reduction_kw: float  # mean over the event: model's no-event load − predicted load
    credited_kw: float | None  # mean over the event: settlement baseline − predicted load
    baseline_days: int = 0
    note: str = ""  # why there is no credit, or what the adjustment was

    def line(self) -> str:
        if self.credited_kw is None:
            return f"predicted credited reduction unavailable ({self.method}): {self.note}"
        return (f"predicted credited reduction {self.credited_kw:.1f} kW ({self.method}, "
                f"{self.baseline_days} days of history; {self.note}) beside the model's "
                f"{self.model_reduction_kw:.1f} kW over {self.event}")


def event_window(schedule: CommitmentSchedule, calendar: CampusCalendar) -> EventWindow:
    """The request as the utility sees it: from the first change to the last (whole minutes
    of the local day it starts on)."""
    day = calendar.day_of(schedule.start_s)
    start = math.floor(float(calendar.seconds_of_day(schedule.start_s)) / INTERVAL_S) * INTERVAL_S
    end = start + math.ceil((schedule.changes[-1].time_s - schedule.start_s) / INTERVAL_S
                            ) * INTERVAL_S
    return EventWindow(day, start, min(max(end, start + INTERVAL_S), 86400.0), calendar)


def predicted_day_load(campus: Campus, result: SimulationResult, day: dt.date
                       ) -> tuple[FloatArray, FloatArray]:
    """(predicted, no-event) campus load of each minute of the event day, by the model."""
    no_event, _ = no_event_load(campus, campus.ambient, day)
    t, power = result.time, result.power.sum(axis=1)
    h = float(t[1] - t[0]) if len(t) > 1 else INTERVAL_S
    minute = np.floor((t - campus.calendar.midnight(day)) / INTERVAL_S).astype(np.intp)
    inside = (minute >= 0) & (minute < MINUTES)
    total = np.bincount(minute[inside], weights=power[inside] * h, minlength=MINUTES)
    covered = np.bincount(minute[inside], weights=np.full(int(inside.sum()), h),
                          minlength=MINUTES)
    whole = covered >= INTERVAL_S - 1e-6
    predicted = np.where(whole, total / np.maximum(covered, 1e-9), no_event)
    return predicted, no_event


def credit_prediction(history: MeterHistory | Path, schedule: CommitmentSchedule,
                      method: str, campus: Campus, result: SimulationResult
                      ) -> CreditPrediction:
    """The credit of a simulated plan; ``history`` open, or the path of one to open."""
    window = event_window(schedule, campus.calendar)
    predicted, no_event = predicted_day_load(campus, result, window.day)
    part = window.event_slice
    model = float((no_event[part] - predicted[part]).mean())
    try:
        if isinstance(history, Path):
            with MeterHistory(history, readonly=True) as opened:
                loads = day_loads(opened, lookback(window), campus.calendar)
                events = dispatched_days(opened, window)
        else:
            loads = day_loads(history, lookback(window), campus.calendar)
            events = dispatched_days(history, window)
        b = compute_baseline(loads, predicted, window, method, events,
                             campus_holidays(campus.holidays, lookback(window)))
    except (BaselineError, HistoryError) as exc:
        return CreditPrediction(method=method, event=window.label(), model_reduction_kw=model,
                                credited_kw=None, note=str(exc))
    note = (f"day-of ratio {b.adjustment:.3f}" + (" capped" if b.capped else "")
            if method == "caiso-10in10" else f"day-of adjustment {b.adjustment:+.1f} kW")
    return CreditPrediction(method=method, event=window.label(), model_reduction_kw=model,
                            credited_kw=float((b.kw - predicted[part]).mean()),
                            baseline_days=len(b.selected), note=note)


CreditFunction = Callable[[Campus, CommitmentSchedule, SimulationResult], CreditPrediction]


@dataclass(frozen=True)
class CreditChoice:
    """Where the predicted credit comes from: the meter history and the method (the event's
    day is the local day its plan starts on)."""

    history: Path
    method: str

    def function(self) -> CreditFunction | None:
        return credit_function(self.history, self.method)


def credit_function(path: Path, method: str) -> CreditFunction | None:
    """What the preview calls for the credit, or None when there is no history at ``path``
    (then nothing about the preview changes)."""
    if not path.exists():
        return None

    def credit(campus: Campus, schedule: CommitmentSchedule, result: SimulationResult
               ) -> CreditPrediction:
        return credit_prediction(path, schedule, method, campus, result)
    return credit


def predicted_credit(history: MeterHistory, schedule: CommitmentSchedule, campus: Campus,
                     method: str = "caiso-10in10") -> float | None:
    """Mean credited reduction [kW] the settlement method predicts for ``schedule`` (the
    preview's noise-free simulation of the campus), None if it cannot be computed."""
    result = simulate(campus, schedule, SimulationOptions(sensor_noise=0.0, quantization=0.0,
                                                          lead_s=600.0, tail_s=900.0))
    return credit_prediction(history, schedule, method, campus, result).credited_kw
