"""The console's side of the live dashboard: the campus DR series.

:class:`CampusRecorder` listens, through a :class:`~leader_console.campus.link.CampusLink`, to
the buildings' published states (the same messages the launcher's progress lines come from)
and the campus meter, and logs one
:class:`~edge_agent.dashboard.schema.CampusSnapshot` per campus tick: campus power (the sum of every
building's metered power of that tick, else the campus meter's complete reading of that tick,
else NaN: a gap, never a guess, when messages were lost on the way), the campus baseline
(the buildings' model baselines at the campus ambient, as the agents show theirs), the
commitment the leader follows, and as text events the plan versions the leader reports and the
commitment's changes. It logs through a :class:`~edge_agent.dashboard.stream.DashboardStream` that
carries the campus blueprint, so a viewer gets the layout on every (re)connection and the
console's ``.rrd`` carries it into the merged recording.
"""

from __future__ import annotations

import math
import threading

from edge_agent.config.campus import CampusConfig
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.dashboard.schema import CampusSnapshot
from edge_agent.dashboard.stream import DashboardStream
from edge_agent.net.wire import BuildingState, CampusMeter
from leader_console.campus.health import HostHealth
from leader_console.campus.link import CampusLink
from leader_console.planning.counterfactual import CampusCounterfactual

LATE_TICKS = 8  # a tick still missing buildings this many ticks later is shown as it is
LATE_REPORT_S = 300.0  # campus s between text events about lost or late states
MAX_GAP_TICKS = 720  # ticks logged at most as gaps between two states (an hour at 5 s)


class CampusRecorder:
    """Campus-level DR series from the buildings' states, logged into ``stream``."""

    def __init__(self, campus: CampusConfig, stream: DashboardStream,
                 schedule: CommitmentSchedule | None = None, label: str = "") -> None:
        self.campus = campus
        self.ids = list(campus.ids)
        self.stream = stream
        self.schedule = schedule
        self.label = label
        self.baseline = CampusCounterfactual.from_config(campus)
        self._ticks: dict[int, dict[str, BuildingState]] = {}
        self._meter: dict[int, CampusMeter] = {}  # complete readings of ticks not yet logged
        self._latest: dict[str, BuildingState] = {}
        self._lock = threading.Lock()
        self._shown_tick = -2  # newest tick logged
        self._last_point: tuple[int, float] | None = None  # (tick, campus time) last logged
        self._plan_version: int | None = None
        self._started = False  # the first snapshot carries the run's description
        self._next_change = 0  # index of the schedule's next change to announce
        self._late_ticks = 0  # ticks with missing states since the last such event
        self._late_reported_s = -math.inf
        self._hosts: HostHealth | None = None
        self.logged = 0

    def attach(self, link: CampusLink) -> None:
        """Receive the campus's states and meter readings through ``link``."""
        link.on_state(self.on_state)
        link.on_meter(self.on_meter)
        self._hosts = HostHealth(link.decoder)  # clocks off, other campus files: events

    def on_meter(self, message: CampusMeter) -> None:
        with self._lock:
            if message.complete and message.tick > self._shown_tick:
                self._meter[message.tick] = message

    def on_state(self, message: BuildingState) -> None:
        """Collect a state; log every tick that is complete (or late) and newer than the last."""
        ready: list[tuple[int, dict[str, BuildingState]]] = []
        with self._lock:
            if message.tick <= self._shown_tick:
                return
            self._ticks.setdefault(message.tick, {})[message.sender] = message
            newest = max(self._ticks)
            due = [tick for tick, states in self._ticks.items()
                   if len(states) == len(self.ids) or tick <= newest - LATE_TICKS]
            if due:
                ready = self._take_through(max(due))
            snapshots = [self._snapshot(tick, states) for tick, states in ready]
        for snapshot in snapshots:
            if snapshot is not None:
                self.stream.log(snapshot)
                self.logged += 1

    def _take_through(self, last: int) -> list[tuple[int, dict[str, BuildingState]]]:
        """Every tick up to ``last`` not yet logged, in order.  A tick none of whose states
        arrived (all lost on the way, or all later than ``LATE_TICKS``) comes out empty, so it is
        logged as a gap rather than left out of the series."""
        first = min(self._ticks) if self._shown_tick == -2 else self._shown_tick + 1
        if last - first < MAX_GAP_TICKS:
            ticks: list[int] = list(range(first, last + 1))
        else:  # a console back after a long silence, or a bogus tick: no gap that long
            ticks = sorted(t for t in self._ticks if t <= last)
        ready = [(tick, self._ticks.pop(tick, {})) for tick in ticks]
        for tick in [t for t in self._meter if t < first]:
            del self._meter[tick]
        self._shown_tick = last
        return ready

    def _snapshot(self, tick: int, states: dict[str, BuildingState]) -> CampusSnapshot | None:
        if states:
            t = max(s.campus_time_s for s in states.values())
        elif self._last_point is not None:  # a tick nobody's state reached: h after the last
            last_tick, last_t = self._last_point
            t = last_t + (tick - last_tick) * self.campus.control.step
        else:
            return None
        self._last_point = (tick, t)
        self._latest.update(states)
        meter = self._meter.pop(tick, None)
        if len(states) == len(self.ids):
            power = sum(s.power_kw for s in states.values())
        elif meter is not None and meter.buildings == len(self.ids):
            power = meter.power_kw
        else:
            power = math.nan
        baseline = self.baseline.total_kw(t)
        events: list[str] = []
        leader = self._latest.get(self.campus.leader)
        commitment = math.nan
        if leader is not None:
            if leader.commitment_kw is not None:
                commitment = leader.commitment_kw
            version = leader.plan_version
            if version is not None and version != self._plan_version:
                if version >= 0:
                    events.append(f"plan v{version} followed by the leader {leader.sender} "
                                  f"at {self.campus.calendar.format(t, seconds=True)}")
                elif self._plan_version is None:
                    events.append(f"leader {leader.sender} follows its local schedule "
                                  f"(no console plan yet)")
                self._plan_version = version
        if not self._started:
            self._started = True
            plan = "" if self.schedule is None else \
                f"; scenario plan {self.schedule.describe(self.campus.calendar)}"
            events.insert(0, f"{self.label}{len(self.ids)} buildings{plan}")
        if self.schedule is not None:
            changes = self.schedule.changes
            previous = changes[self._next_change - 1].level_kw if self._next_change else 0.0
            while self._next_change < len(changes) and changes[self._next_change].time_s <= t:
                change = changes[self._next_change]
                verb = ("request" if self._next_change == 0 else
                        "end of event" if change.level_kw == 0 else "revision")
                events.append(f"commitment ({verb}) at "
                              f"{self.campus.calendar.format(change.time_s)}: "
                              f"{previous:g} → {change.level_kw:g} kW over {change.ramp_s:g} s")
                previous = change.level_kw
                self._next_change += 1
        if self._hosts is not None:
            events += self._hosts.events()
        late = sorted(set(self.ids) - set(states))
        if late and tick >= 0:
            self._late_ticks += 1
            if t - self._late_reported_s >= LATE_REPORT_S:  # at most one such event per 5 min
                events.append(f"{self._late_ticks} tick(s) with lost or late states (latest: "
                              f"{', '.join(late)}); campus power from the campus meter, else a "
                              f"gap")
                self._late_reported_s, self._late_ticks = t, 0
        return CampusSnapshot(campus_time=t, power=power, baseline=baseline,
                              commitment=commitment, events=tuple(events))

    def close(self, timeout: float = 1.5) -> None:
        """Flush the stream (the link's owner undeclares the subscribers)."""
        self.stream.close(timeout)
