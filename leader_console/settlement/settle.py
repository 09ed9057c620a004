"""What the campus is credited for an event: baseline − metered, per settlement interval.

``settle`` puts the program's baseline (``settlement_baseline``), the campus main meter's
history and the manager's commitment side by side for each interval of the event, with
totals.  The commitment is what the leader followed (the meter history records it every
minute, whoever made the plan), else the VEN's opt-in or the decision log; it is shown as
unknown when none has the event.
"""

from __future__ import annotations

import datetime as dt
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from edge_agent.config.units import format_clock
from edge_agent.core.arrays import FloatArray
from edge_agent.meter.history import INTERVAL_S, MeterHistory
from leader_console.settlement.baseline import Baseline, EventWindow, day_loads, window_baseline

Commitment = Callable[[FloatArray], FloatArray]  # campus instants → kW


@dataclass(frozen=True)
class SettlementRow:
    start_s: float  # seconds after the event day's local midnight
    duration_s: float
    baseline_kw: float
    metered_kw: float  # NaN where the history has no complete data
    credited_kw: float
    commitment_kw: float | None


@dataclass(frozen=True)
class Settlement:
    baseline: Baseline
    interval_s: float
    rows: tuple[SettlementRow, ...]
    commitment_source: str  # where the commitment came from, or why it is unknown
    missing_minutes: int

    def totals(self) -> dict[str, float | None]:
        hours = sum(r.duration_s for r in self.rows) / 3600.0

        def energy(values: Iterable[float | None]) -> float | None:
            """kWh over the rows; None if a row has no value (unknown, or no meter data)."""
            v = list(values)
            if any(x is None or not math.isfinite(x) for x in v):
                return None
            return sum(float(x) * r.duration_s for x, r in zip(v, self.rows, strict=True)
                       if x is not None) / 3600.0
        credited = energy(r.credited_kw for r in self.rows)
        return {"baseline_kwh": energy(r.baseline_kw for r in self.rows),
                "metered_kwh": energy(r.metered_kw for r in self.rows),
                "credited_kwh": credited,
                "committed_kwh": energy(r.commitment_kw for r in self.rows),
                "mean_credited_kw": None if credited is None else credited / hours}

    def as_json(self) -> dict[str, Any]:
        b = self.baseline
        return {"event": b.window.label(), "method": b.method,
                "interval_s": self.interval_s,
                "adjustment": b.adjustment, "uncapped_adjustment": b.uncapped_adjustment,
                "selected_days": [d.isoformat() for d in b.selected],
                "excluded_days": {d.isoformat(): why for d, why in b.excluded.items()},
                "commitment_source": self.commitment_source,
                "missing_minutes": self.missing_minutes,
                "intervals": [{"start": format_clock(r.start_s), "duration_s": r.duration_s,
                               "baseline_kw": r.baseline_kw,
                               "metered_kw": _finite(r.metered_kw),
                               "credited_kw": _finite(r.credited_kw),
                               "commitment_kw": r.commitment_kw} for r in self.rows],
                "totals": self.totals()}


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def followed_commitment(history: MeterHistory, window: EventWindow
                        ) -> tuple[Commitment | None, str]:
    """What the leader followed over the event, from the meter history (None if the history
    did not record it: an older or a simulated one)."""
    start, end = window.instant(window.start_s), window.instant(window.end_s)
    rows = [(i.start_s, i.commitment_kw) for i in history.read(start, end)
            if i.commitment_kw is not None]
    if not rows:
        return None, "unknown: the meter history did not record what the leader followed"
    times = np.array([s + 0.5 * INTERVAL_S for s, _ in rows])
    levels = np.array([kw for _, kw in rows])
    versions = sorted({i.plan_version for i in history.read(start, end)
                       if i.plan_version is not None and i.plan_version >= 0})

    def followed(instants: FloatArray) -> FloatArray:
        return np.asarray(np.interp(instants, times, levels), dtype=np.float64)
    return followed, ("the meter history: what the leader followed (plan v"
                      + ", v".join(map(str, versions)) + ")" if versions else
                      "the meter history: what the leader followed")


def settle(history: MeterHistory, window: EventWindow, method: str,
           commitment: Commitment | None, commitment_source: str, interval_s: float = 900.0,
           event_days: Iterable[dt.date] = (),
           holidays: dict[dt.date, str] | None = None) -> Settlement:
    """``commitment`` (campus instants → kW): what the campus committed; ``event_days``: the
    utility's event dates (never similar days), beside those the history knows."""
    result = window_baseline(history, window, method, event_days, holidays)
    metered = day_loads(history, [window.day], window.calendar).kw[0][window.event_slice]
    minutes = result.minutes_s
    instants = np.array([window.instant(float(m) + 0.5 * INTERVAL_S) for m in minutes])
    committed = None if commitment is None else commitment(instants)
    per = max(1, round(interval_s / INTERVAL_S))
    rows = []
    for k in range(0, len(minutes), per):
        part = slice(k, k + per)
        base = float(result.kw[part].mean())
        meter = float(metered[part].mean())  # NaN if any minute is missing: never a guess
        rows.append(SettlementRow(
            start_s=float(minutes[k]), duration_s=INTERVAL_S * len(minutes[part]),
            baseline_kw=base, metered_kw=meter,
            credited_kw=base - meter,
            commitment_kw=None if committed is None else float(committed[part].mean())))
    return Settlement(baseline=result, interval_s=per * INTERVAL_S, rows=tuple(rows),
                      commitment_source=commitment_source,
                      missing_minutes=int(np.isnan(metered).sum()))


def render(s: Settlement) -> str:
    b = s.baseline
    adjustment = f"ratio {b.adjustment:.3f}" + (f" (capped from {b.uncapped_adjustment:.3f})"
                                                 if b.capped else "") \
        if b.method == "caiso-10in10" else f"{b.adjustment:+.1f} kW"
    lines = [f"event      {b.window.label()}   method {b.method}   day-of adjustment "
             f"{adjustment}",
             f"baseline   from {', '.join(d.isoformat() for d in b.selected)}"]
    lines += [f"excluded   {d.isoformat()}: {why}" for d, why in b.excluded.items()]
    lines.append(f"commitment {s.commitment_source}")
    lines += ["", f"{'interval':<10}{'baseline kW':>12}{'metered kW':>12}{'credited kW':>13}"
                  f"{'commit kW':>11}"]
    for r in s.rows:
        lines.append(f"{format_clock(r.start_s)[:5]:<10}{r.baseline_kw:>12.1f}"
                     f"{_fmt(r.metered_kw):>12}{_fmt(r.credited_kw):>13}"
                     f"{_fmt(r.commitment_kw):>11}")
    t = s.totals()
    lines.append(f"{'total kWh':<10}{_fmt(t['baseline_kwh']):>12}{_fmt(t['metered_kwh']):>12}"
                 f"{_fmt(t['credited_kwh']):>13}{_fmt(t['committed_kwh']):>11}")
    if t["mean_credited_kw"] is not None:
        hours = sum(r.duration_s for r in s.rows) / 3600.0
        lines.append(f"mean credited reduction {t['mean_credited_kw']:.1f} kW over {hours:.3g} h")
    if s.missing_minutes:
        lines.append(f"{s.missing_minutes} minute(s) of the event have no complete meter data "
                     "(their intervals show —)")
    return "\n".join(lines)


def render_baseline(b: Baseline, interval_s: float = 900.0) -> str:
    per = max(1, round(interval_s / INTERVAL_S))
    lines = [f"event      {b.window.label()}   method {b.method}   adjustment "
             f"{b.adjustment:.4g}" + (f" (capped from {b.uncapped_adjustment:.4g})"
                                      if b.capped else ""),
             f"baseline   from {', '.join(d.isoformat() for d in b.selected)}"]
    lines += [f"excluded   {d.isoformat()}: {why}" for d, why in b.excluded.items()]
    lines += ["", f"{'interval':<10}{'unadjusted kW':>14}{'baseline kW':>12}"]
    minutes = b.minutes_s
    for k in range(0, len(minutes), per):
        part = slice(k, k + per)
        lines.append(f"{format_clock(float(minutes[k]))[:5]:<10}"
                     f"{float(b.unadjusted_kw[part].mean()):>14.1f}"
                     f"{float(b.kw[part].mean()):>12.1f}")
    return "\n".join(lines)


def _fmt(value: float | None) -> str:
    return "—" if value is None or not math.isfinite(value) else f"{value:.1f}"
