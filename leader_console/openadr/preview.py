"""The preview of an OpenADR event: the plan it would make with what runs, as ``plan`` shows it.

An absolute level (OpenADR 3's dispatch setpoint or import capacity limit) is first resolved
against the campus baseline, the model's counterfactual that ``status`` and the leader measure
the reduction from (its mean over the interval for a setpoint, its peak for a limit, so that
the campus stays under the limit throughout); the resolved event replaces the stored one.
The event is mapped to campus time, added to the events already opted in, merged with the
running plan from now on, and previewed by :func:`leader_console.planning.preview.preview` (with the
predicted credit when a meter history exists). The store keeps the summary (with the event's
campus-time pieces, which every later answer reuses) and the rendered text.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from edge_agent.config.campus import CampusConfig
from leader_console.decisions.decide import DecisionSettings, excluded_names
from leader_console.openadr.answer import opted_in_terms
from leader_console.openadr.plan import CampusTimeMap, Term, combined, merged
from leader_console.openadr.signals import OadrEvent
from leader_console.openadr.store import EventRow, VenStore
from leader_console.planning.counterfactual import CampusCounterfactual
from leader_console.planning.preview import preview, render
from leader_console.simulation.simulate import Campus


def preview_event(settings: DecisionSettings, ramp_s: float, config: CampusConfig,
                  campus: Campus, store_path: Path, row: EventRow, clock: CampusTimeMap) -> str:
    """Preview ``row`` and store it; what to tell the manager."""
    assert row.event is not None
    store = VenStore(store_path)
    try:
        event = resolved_event(config, clock, row.event)
        if event is not row.event:
            store.set_event(event)
        term = Term.of(event, clock)
        others = opted_in_terms(store, leave_out=row.event_id)
        now = clock.campus(time.time())
        active = settings.log(config).active(config.name, now)
        schedule = merged(None if active is None else active.schedule,
                          combined([*others, term], ramp_s), now, ramp_s)
        if schedule is None:
            store.set_preview(row.event_id, row.modification_number,
                              {"pieces": term.pieces, "feasible": True, "peak_kw": 0.0,
                               "ceiling_kw": 0.0, "event_peak_kw": 0.0},
                              "nothing left to commit")
            return f"event {row.event_id} mod {row.modification_number}: nothing left to commit"
        credit = settings.credit
        # without the buildings excluded on its days (the decision log's, and the policy's
        # already in ``campus``), as the plan would run
        log_excluded = excluded_names(settings.log(config).exclusions(
            config.name, config.calendar.day_of(now)), config, schedule)
        campus = campus.without(tuple({*campus.excluded, *log_excluded}))
        result = preview(campus, schedule, credit=None if credit is None else credit.function())
        summary = {**result.summary(), "pieces": term.pieces, "peak_kw": schedule.peak_kw,
                   "event_peak_kw": event.peak_kw,
                   "predicted_rms_error_kw": round(result.predicted_rms_error_kw, 2)}
        store.set_preview(row.event_id, row.modification_number, summary, render(result))
    finally:
        store.close()
    return (f"event {row.event_id} mod {row.modification_number} pending: plan peak "
            f"{schedule.peak_kw:.1f} kW, ceiling {result.ceiling_kw:.1f} kW "
            f"({'feasible' if result.feasible else 'NOT FEASIBLE'}), answer within "
            f"{(row.deadline_s or time.time()) - time.time():.0f} s")


BASELINE_STEP_S = 60.0  # campus s between the samples of the baseline over an interval


def campus_baseline(config: CampusConfig, clock: CampusTimeMap
                    ) -> Callable[[float, float, str], float]:
    """The campus baseline [kW] over a wall-clock interval: the mean of the model's
    counterfactual for a ``setpoint``, its peak for a ``limit``."""
    model = CampusCounterfactual.from_config(config)

    def baseline(start_s: float, end_s: float, kind: str) -> float:
        a, b = clock.campus(start_s), clock.campus(end_s)
        samples = np.array([model.total_kw(float(t)) for t in np.linspace(
            a, b, max(2, int((b - a) / BASELINE_STEP_S) + 1))])
        return float(samples.max() if kind == "limit" else samples.mean())
    return baseline


def resolved_event(config: CampusConfig, clock: CampusTimeMap, event: OadrEvent) -> OadrEvent:
    """``event`` with its absolute levels resolved against the campus baseline."""
    return event if event.resolved else event.against_baseline(campus_baseline(config, clock))
