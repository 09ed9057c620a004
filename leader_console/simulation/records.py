"""Per-tick records of edge agents (``edge-agent --record``, one
:class:`~edge_agent.tick_record.TickRecord` per line), assembled into campus arrays and KPIs."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from edge_agent.core.arrays import FloatArray
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.tick_record import TickRecord
from leader_console.simulation.kpi import CommitmentKPIs, commitment_tracking, day_of_baseline


@dataclass(frozen=True)
class CampusRecord:
    ids: tuple[str, ...]
    time: FloatArray  # (T,) ticks present in every building's record
    power: FloatArray  # (T, n)
    counterfactual: FloatArray  # (T, n)
    comfort_index: FloatArray  # (T, n) measured
    shared_comfort: FloatArray  # (T, n) ε each building published (ε̂ in meter modes)
    stale: FloatArray  # (T, n) in-neighbour inputs (and the meter) not of the previous tick
    rows: dict[str, list[dict[str, Any]]]

    def reduction(self, event_start_s: float) -> FloatArray:
        baseline = day_of_baseline(self.time, self.power, self.counterfactual, event_start_s)
        return np.asarray((baseline - self.power).sum(axis=1), dtype=np.float64)

    def kpis(self, schedule: CommitmentSchedule) -> CommitmentKPIs:
        return commitment_tracking(self.time, self.reduction(schedule.start_s), schedule)


def read_record(path: Path) -> list[dict[str, Any]]:
    rows = []
    with path.open() as handle:
        for line in handle:
            if line.strip():
                rows.append(json.loads(line))
    return rows


def assemble(paths: dict[str, Path]) -> CampusRecord:
    """Campus arrays over the ticks every building recorded."""
    ids = tuple(paths)
    rows = {b: read_record(p) for b, p in paths.items()}
    by_tick = {b: {r.tick: r for r in map(TickRecord.from_json, rs)} for b, rs in rows.items()}
    ticks = sorted(set.intersection(*(set(t) for t in by_tick.values()))) if ids else []

    def column(value: Callable[[TickRecord], float]) -> FloatArray:
        return np.array([[value(by_tick[b][k]) for b in ids] for k in ticks], dtype=np.float64)

    return CampusRecord(
        ids=ids,
        time=np.array([by_tick[ids[0]][k].time_s for k in ticks], dtype=np.float64),
        power=column(lambda r: r.power_kw), counterfactual=column(lambda r: r.counterfactual_kw),
        comfort_index=column(lambda r: r.comfort_index),
        shared_comfort=column(lambda r: r.shared[0]),
        stale=column(lambda r: r.stale_inputs),
        rows=rows)
