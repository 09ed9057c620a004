"""An agent's tick records as dashboard snapshots: the values control used, plus text events
on changes (guard, isolation, plan version, neighbours lost or back)."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from edge_agent.core.thermal import BuildingParameters
from edge_agent.dashboard.schema import BuildingSnapshot
from edge_agent.dashboard.stream import DashboardStream
from edge_agent.tick_record import TickRecord

GUARD_EVENTS = {1: "too warm, DR overridden", -1: "too cold, DR overridden", 0: "released"}


@dataclass
class _Shown:
    """What the last snapshot showed."""

    guard: int = 0
    isolated: bool = False
    plan_version: int = -1
    alive: dict[str, bool] = field(default_factory=dict)
    fault: str | None = None


class DashboardFeed:
    """Queues one :class:`BuildingSnapshot` per tick; any failure turns the dashboard off."""

    def __init__(self, stream: DashboardStream, model: BuildingParameters,
                 log: logging.Logger) -> None:
        self.stream: DashboardStream | None = stream
        self.setpoint, self.tolerance = float(model.setpoint[0]), float(model.tolerance[0])
        self.log = log
        self._shown = _Shown()

    def snapshot(self, record: TickRecord) -> BuildingSnapshot:
        """The dashboard's view of one tick's record: the values control used."""
        return BuildingSnapshot(
            building=record.building, campus_time=record.time_s,
            comfort_measured=record.comfort_index, comfort_estimate=record.own_state[0],
            temperature=record.temperature_c, band_low=self.setpoint - self.tolerance,
            band_high=self.setpoint + self.tolerance, power=record.power_kw,
            baseline=record.counterfactual_kw, ramp=record.ramp_kw_per_s,
            # true δ needs the neighbours' true states: unknown to an agent (NaN), and so
            # is the observer error δ − δ̂
            consensus_estimate=record.consensus_estimate,
            neighbours_alive=record.alive, events=tuple(self._events(record)))

    def _events(self, record: TickRecord) -> list[str]:
        shown, events = self._shown, []
        if record.guard != shown.guard:
            events.append("comfort guard: " + GUARD_EVENTS[record.guard])
        if record.isolated != shown.isolated:
            events.append("isolated: no live source, returning to baseline"
                          if record.isolated else "no longer isolated")
        version = record.plan_version
        if version is not None and version != shown.plan_version:
            events.append(f"plan v{version} applied")
        for source, alive in record.alive.items():
            if alive != shown.alive.get(source, True):
                events.append(f"neighbour {source} {'is back' if alive else 'lost'}")
        if record.fault != shown.fault:
            events.append(f"readings: {record.fault}, " + (
                "holding" if record.following else "not following") if record.fault
                else "readings good, following again")
        self._shown = _Shown(guard=record.guard, isolated=record.isolated,
                             plan_version=-1 if version is None else version,
                             alive=dict(record.alive), fault=record.fault)
        return events

    def show(self, record: TickRecord) -> None:
        if self.stream is None:
            return
        try:
            self.stream.log(self.snapshot(record))
        except Exception:  # the dashboard must never stop the control loop
            self.log.exception("dashboard: logging failed; the dashboard is off for this run")
            self.stream = None
