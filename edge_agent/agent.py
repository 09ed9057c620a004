"""One building's edge agent: its plant, its :class:`ConsensusCore`, its Zenoh session.

Tick k of the campus clock (campus time start + k·h) does what one step of
``leader_console.simulation.simulate.simulate`` does for this building (:mod:`edge_agent.tick`), so
that a distributed campus is the in-process simulation when every message arrives in time.  The
agent is the fixed-rate loop over its collaborators: the Zenoh link (:mod:`edge_agent.link`), the
tick, the leader's reference (:mod:`edge_agent.leader`, B0 only), the JSONL record
(:class:`~edge_agent.tick_record.TickRecord` per line) and, with a
:class:`~edge_agent.dashboard.stream.DashboardStream`, the dashboard feed (non-blocking; never
stops the loop).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING

import zenoh

from edge_agent.checkpoint import ObserverCheckpointFile
from edge_agent.clock.campus_clock import CampusClock
from edge_agent.clock.offset import ClockAlarm
from edge_agent.config.campus import CampusConfig
from edge_agent.config.digest import campus_digest
from edge_agent.core import saturation
from edge_agent.core.consensus import ConsensusCore
from edge_agent.core.graph import CommunicationGraph
from edge_agent.core.modes import get_mode
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.thermal import AmbientProfile, BuildingParameters
from edge_agent.core.trajectory import TrajectoryGenerator
from edge_agent.core.weather import WeatherSource
from edge_agent.leader import IDLE_SCHEDULE, ExcludedDuring, LeaderReference
from edge_agent.leader_checkpoint import LeaderCheckpointFile
from edge_agent.link import AgentLink
from edge_agent.net.wire import Decoder
from edge_agent.plant.base import Plant
from edge_agent.reading_guard import GuardSettings, ReadingGuard, nominal_reading
from edge_agent.tick import ControlTick
from edge_agent.tick_record import TickRecord

if TYPE_CHECKING:  # only with --rrd/--viewer, imported where used
    from edge_agent.dashboard.stream import DashboardStream
    from edge_agent.dashboard_feed import DashboardFeed
    from edge_agent.net.metrics import AgentMetrics  # only with --metrics

@dataclass(frozen=True)
class AgentSettings:
    mode: str
    clock: CampusClock
    duration_s: float | None = None  # campus s from --start (else from now); None: until stopped
    wait_fraction: float = 0.4  # of the period, for neighbours' and the meter's messages
    record: Path | None = None
    schedule: CommitmentSchedule | None = None  # the leader's plan until one arrives
    progress_every_s: float = 600.0  # campus seconds between progress log lines
    stale_after_s: float = 1.0  # wall s without a neighbour's message before it is dropped
    # meter modes: the own-meter observer's checkpoint (edge_agent.checkpoint)
    observer_state: Path | None = None
    # readings the agent cannot trust: held, then the building stops following
    # (edge_agent/reading_guard.py)
    reading_guard: GuardSettings = field(default_factory=GuardSettings)
    on_tick: Callable[[], object] | None = None  # after every tick: the systemd watchdog
    # the leader: its accepted plan and trajectory state (edge_agent.leader_checkpoint)
    leader_state: Path | None = None
    # the leader: the ambient its feasibility uses (its own outdoor-air point, --weather, or
    # the campus file's profile: edge_agent/core/weather.py)
    weather: WeatherSource | None = None
    metrics: AgentMetrics | None = None  # --metrics: Prometheus (edge_agent/net/metrics.py)


class EdgeAgent:
    def __init__(self, campus: CampusConfig, building: str, plant: Plant,
                 session: zenoh.Session, settings: AgentSettings,
                 logger: logging.Logger | None = None,
                 dashboard: DashboardStream | None = None) -> None:
        self.campus, self.building, self.settings = campus, building, settings
        self.log = logger or logging.getLogger(f"edge_agent.{building}")
        self.mode = get_mode(settings.mode)
        graph = CommunicationGraph.from_config(campus)
        index = campus.ids.index(building)
        self.is_leader = building == campus.leader
        params = BuildingParameters.from_config(campus.buildings)
        self.model = params.subset([index])
        edges = graph.in_edges([index])
        self.step_s = campus.control.step
        self.core = ConsensusCore(
            self.model, edges, self.mode, campus.control,
            source_ramp_limit=params.ramp_limit[graph.source_index([index])],
            campus_size=len(params), sensor_quantization=campus.sensors.temperature_quantization)
        # a neighbour is stale without a message for this long (wall s), or when its
        # liveliness token goes (milliseconds after a crash; the lease for a frozen host)
        self.link = AgentLink(
            session, campus.name, building, list(edges.sources), leader=self.is_leader,
            campus_loop=self.mode.campus_loop, latest_plausible_s=self._latest_plausible_s,
            stale_after_s=max(settings.stale_after_s,
                              3.0 * self.step_s / settings.clock.time_scale), log=self.log,
            campus_digest=campus_digest(campus), leader_id=campus.leader)
        leader = None
        if self.is_leader:
            weather = settings.weather or WeatherSource(AmbientProfile.of_campus(campus))
            excluded = ExcludedDuring(campus.ids, campus.calendar)
            leader = LeaderReference(TrajectoryGenerator(
                settings.schedule or IDLE_SCHEDULE, params, graph.leader, self.step_s,
                campus_loop=self.mode.campus_loop,
                loop_time_constant=campus.control.campus_loop_time_constant,
                loop_authority=campus.control.campus_loop_authority,
                # who the sums count: live, as the buildings saturate at the ambient this
                # leader reads each tick, without the plan's excluded; the paper's mode keeps
                # its fixed count per plan
                following_for=saturation.for_campus(campus, weather.ambient, excluded)
                if self.mode.from_paper else None,
                participation=None if self.mode.from_paper
                else saturation.Participation.of_campus(campus, excluded_for=excluded)),
                self.link, self.mode.campus_loop, self.log,
                None if settings.leader_state is None else LeaderCheckpointFile(
                    settings.leader_state, campus_digest(campus), self.log),
                campus.calendar, weather, excluded)
        observer_file = None
        if settings.observer_state is not None and self.mode.estimator == "meter":
            observer_file = ObserverCheckpointFile(settings.observer_state, self.log)
        model = self.model
        self.reading_guard = ReadingGuard(float(model.max_power[0]), settings.reading_guard,
                                          nominal=lambda ambient: nominal_reading(model, ambient))
        self.tick = ControlTick(building, self.model, self.core, plant, self.link, leader,
                                self._deadline, observer_file, self.reading_guard,
                                campus.calendar)
        self.dashboard: DashboardFeed | None = None
        if dashboard is not None:
            # measured lazy import: rerun costs every agent ~67 MB and ~0.7 s
            from edge_agent.dashboard_feed import DashboardFeed
            self.dashboard = DashboardFeed(dashboard, self.model, self.log)
        self.ticks_done = 0
        # its own clock against its neighbours': an ERROR while it is off (clock/offset.py)
        self.clock_alarm = ClockAlarm(self.decoder.clock, self.step_s / settings.clock.time_scale)

    @property
    def decoder(self) -> Decoder:
        return self.link.decoder

    @property
    def latencies_s(self) -> list[float]:
        """Neighbour publication → validated in the inbox, per message [wall s]."""
        return self.link.latencies_s

    @property
    def stale_inputs(self) -> int:
        return self.tick.stale_inputs

    def _latest_plausible_s(self) -> float:
        """No honest sender is ahead of this campus clock by more than two periods (plus one
        wall second of clock skew between hosts)."""
        clock = self.settings.clock
        return clock.campus_time() + 2.0 * self.step_s + clock.time_scale

    def _deadline(self, t: float) -> float:
        return self.settings.clock.wall_time(t) + self.settings.wait_fraction * self.step_s / \
            self.settings.clock.time_scale

    def declare(self) -> None:
        self.link.declare()

    def _first_tick(self) -> int:
        """The tick whose initial state the agent publishes first.  Early for a run with a
        start (``--start``/``--epoch``: the launcher, the tests): the tick before it, on time,
        as the in-process simulation's initial rows.  Otherwise (production, or late): the tick
        in progress now, at once, so a restarted agent is on its neighbours' ticks again from
        its first state."""
        clock, h = self.settings.clock, self.step_s
        before_start = clock.tick_at(clock.origin_s, h) - 1
        now = clock.tick_of(clock.campus_time(), h)
        if not clock.real_time and now <= before_start:
            return before_start
        if not clock.real_time:
            self.log.warning("started after the run's start: joining at tick %d (a late start "
                             "is not bit-identical to the in-process simulation)", now + 1)
        return now

    def run(self, stop: threading.Event) -> int:
        """The fixed-rate loop; returns the number of control ticks done."""
        clock, h = self.settings.clock, self.step_s
        end = clock.run_end(self.settings.duration_s)
        record: IO[str] | None = self.settings.record.open("w") if self.settings.record else None
        try:
            # initial state (the simulator's initial rows): published one period before `first`
            k = self._first_tick()
            t = clock.tick_time(k, h)
            if not clock.sleep_until(t, stop):
                return 0
            self.tick.initial(k, t)
            k += 1
            next_progress = clock.tick_time(k, h)
            while not stop.is_set() and (end is None or clock.tick_time(k, h) < end):
                t = clock.tick_time(k, h)
                if not clock.sleep_until(t, stop):
                    break
                lag_s = time.time() - clock.wall_time(t)
                stale_before = self.tick.stale_inputs
                row = self.tick.run(k, t, self.ticks_done, stop, lag_s)
                self._keep(row, record)
                self._measure(row, self.tick.stale_inputs - stale_before)
                if (alarm := self.clock_alarm.check()) is not None:
                    self.log.log(*alarm)
                if t >= next_progress:
                    self._progress(row)
                    next_progress = t + self.settings.progress_every_s
                k += 1
        finally:
            if record is not None:
                record.close()
        return self.ticks_done

    def _keep(self, row: TickRecord, record: IO[str] | None) -> None:
        if record is not None:
            record.write(json.dumps(row.to_json()) + "\n")
        if self.dashboard is not None:
            self.dashboard.show(row)
        self.ticks_done += 1
        if self.settings.on_tick is not None:
            self.settings.on_tick()

    def _measure(self, row: TickRecord, stale: int) -> None:
        metrics = self.settings.metrics
        if metrics is None:
            return
        leader = self.tick.leader
        metrics.observe(row.lag_s, stale, row.following, row.isolated, row.guard, row.fault,
                        row.power_kw, row.temperature_c, self.tick.plant_round_trip_s,
                        None if leader is None else leader.followed_at(row.time_s),
                        self.decoder.counts())

    def _progress(self, row: TickRecord) -> None:
        self.log.info("t=%s P=%.1f kW u=%+.3f kW/s stale=%d rejected=%s",
                      self.campus.calendar.format(row.time_s, seconds=True), row.power_kw,
                      row.ramp_kw_per_s,
                      self.stale_inputs, self.decoder.counts())

    def close(self) -> None:
        try:  # hand the building back whatever happened
            self.tick.plant.close()
        except Exception:
            self.log.exception("closing the plant failed")
        self.link.close()
