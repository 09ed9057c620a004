"""What one control tick of one building did: a typed, frozen record.

The same record is the agent's JSONL line (``edge-agent --record``, one :meth:`TickRecord.
to_json` object per line, keys in field order), the source of its dashboard snapshot and, read
back with :meth:`TickRecord.from_json`, the input of the console's KPI assembly.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, asdict, dataclass, fields
from typing import Any

Pair = tuple[float, float]


@dataclass(frozen=True)
class TickRecord:
    building: str
    tick: int
    time_s: float  # campus time of the tick
    temperature_c: float  # as the sensor read it
    true_temperature_c: float | None  # simulated plants only
    power_kw: float  # metered at the start of the tick
    ambient_c: float
    counterfactual_kw: float  # the model's power that holds the setpoint (baseline)
    ramp_kw_per_s: float  # commanded u for the tick
    shared: tuple[float, ...]  # the row published (SHARED_COLUMNS)
    consensus_estimate: Pair  # δ̂ the controller used
    own_state: Pair  # (ε, ξ) as shared
    comfort_index: float  # ε of the measured temperature
    neighbour_lag: Mapping[str, int | None]  # ticks behind k − 1 per in-neighbour (None: none)
    neighbour_rows: Mapping[str, tuple[float, ...]]  # the rows the core used
    meter_kw: float | None  # the campus meter (leader, campus-loop modes)
    meter_lag: int | None
    commitment_kw: float | None  # R*(t) (leader)
    reference: Pair | None  # (ε_ref, ξ_ref) (leader)
    plan_version: int | None  # (leader)
    alive: Mapping[str, bool]  # per in-neighbour: fresh and holding its liveliness token
    guard: int  # +1 too warm, −1 too cold: the comfort guard overrode DR
    isolated: bool  # no live source: returning to baseline
    update_wall_s: float  # wall time the tick's state was published
    fault: str | None = None  # the reading guard's verdict (edge_agent/reading_guard.py)
    following: float = 1.0  # as published: 0 while isolated, guarded or faulted
    lag_s: float = 0.0  # wall s from the tick's instant to its start (hosts agree: docs/keys.md)
    # the leader's campus loop (campus-loop modes): its metered campus baseline (the pre-event
    # anchor, then day-of adjusted; meter_kw − it is the delivery it believes) and correction c
    campus_baseline_kw: float | None = None
    loop_correction_kw: float | None = None

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> TickRecord:
        values = {f.name: data[f.name] for f in fields(cls)  # older records lack defaults
                  if f.name in data or f.default is MISSING}
        for name in ("shared", "consensus_estimate", "own_state"):
            values[name] = tuple(values[name])
        if values["reference"] is not None:
            values["reference"] = tuple(values["reference"])
        values["neighbour_rows"] = {s: tuple(r) for s, r in values["neighbour_rows"].items()}
        return cls(**values)

    @property
    def stale_inputs(self) -> int:
        """In-neighbour inputs (and the campus meter) that were not of the previous tick."""
        count = sum(1 for lag in self.neighbour_lag.values() if lag != 0)
        if self.meter_lag not in (None, 0):
            count += 1
        return count
