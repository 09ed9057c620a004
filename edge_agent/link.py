"""An edge agent's Zenoh side: what it declares, hears and publishes.

Only in-neighbours' exact state keys are subscribed (plus, for the leader, the plan and, in
campus-loop modes, the campus meter); whatever fails validation is counted by the
:class:`~edge_agent.net.wire.Decoder` and never reaches the core.  A neighbour counts as alive while
it holds its liveliness token and its newest message is fresh.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import zenoh

from edge_agent.core.consensus import StepResult
from edge_agent.core.participation import Exclusions
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.inbox import TickInbox
from edge_agent.net import keys
from edge_agent.net.liveliness import LivelinessTable
from edge_agent.net.plan_channel import declare_accepted_queryable, declare_plan_subscriber
from edge_agent.net.wire import (
    AcceptedPlan,
    BuildingState,
    CampusMeter,
    Decoder,
    LeaderPlan,
    Participation,
    PowerReading,
    plan_version_for,
)
from edge_agent.plant.base import Measurement


class AgentLink:
    """Declarations, callbacks, publishing, the neighbour inbox and liveliness of one agent."""

    def __init__(self, session: zenoh.Session, campus: str, building: str,
                 neighbours: Sequence[str], *, leader: bool, campus_loop: bool,
                 latest_plausible_s: Callable[[], float], stale_after_s: float,
                 log: logging.Logger, campus_digest: str | None = None,
                 leader_id: str | None = None) -> None:
        """``neighbours``: one per in-edge, in core order; ``latest_plausible_s``: the newest
        campus time an honest sender can be at now; ``stale_after_s``: wall s without a
        message before a neighbour is dropped; ``leader_id``: the campus leader, whose
        exclusions every agent hears (None: none heard)."""
        self.session, self.campus, self.building = session, campus, building
        self.neighbours = list(neighbours)
        self.leader, self.campus_loop = leader, campus_loop
        self._latest_plausible_s = latest_plausible_s
        self.stale_after_s = stale_after_s
        self.log = log
        self.digest = campus_digest  # carried by every message, checked in every one heard
        self.decoder = Decoder(log, campus_digest=campus_digest)
        self.inbox = TickInbox(sorted(set(self.neighbours)))
        self.meter_inbox = TickInbox(["meter"])
        self.latencies_s: list[float] = []  # neighbour publication → validated in the inbox
        self._pending_plan: LeaderPlan | None = None
        self._taken_version = -1
        self._plan_lock = threading.Lock()
        self._seq = {"state": 0, "power": 0, "accepted": 0, "participation": 0}
        # the leader: (version, schedule, tick, campus time, exclusions) it follows, for its
        # queryable
        self._accepted: tuple[int, CommitmentSchedule, int, float, Exclusions] | None = None
        # the leader's newest exclusions (every agent; None: not heard yet, so nobody is
        # excluded: a plan without exclusions runs as before)
        self.participation: Participation | None = None
        self.leader_id = leader_id
        self._declared: list[Any] = []
        # which in-neighbours hold a liveliness token (edge_agent/net/liveliness.py), written
        # by the callbacks, read by the control thread
        self._liveliness = LivelinessTable()

    # --- callbacks -----------------------------------------------------------------------
    def _on_state(self, expected: str, key: str) -> Any:
        def callback(sample: zenoh.Sample) -> None:
            message = self.decoder.decode(sample.payload.to_bytes(), BuildingState, key,
                                          expected_sender=expected,
                                          not_after_s=self._latest_plausible_s())
            if message is not None:
                # publication → ready for this agent's control update (one host's wall clock,
                # or NTP-synchronised hosts)
                self.latencies_s.append(time.time() - message.wall_time_s)
                self.inbox.put(expected, message)
        return callback

    def _on_meter(self, sample: zenoh.Sample) -> None:
        message = self.decoder.decode(sample.payload.to_bytes(), CampusMeter,
                                      str(sample.key_expr), expected_sender="meter",
                                      not_after_s=self._latest_plausible_s())
        if message is not None:
            self.meter_inbox.put("meter", message)

    def _on_plan(self, sample: zenoh.Sample) -> None:
        message = self.decoder.decode(sample.payload.to_bytes(), LeaderPlan,
                                      str(sample.key_expr), expected_sender="console")
        if message is None:
            return
        with self._plan_lock:
            if message.plan_version > max(self._taken_version, self._pending_plan.plan_version
                                          if self._pending_plan else -1):
                self._pending_plan = message

    def _on_participation(self, sample: zenoh.Sample) -> None:
        message = self.decoder.decode(sample.payload.to_bytes(), Participation,
                                      str(sample.key_expr), expected_sender=self.leader_id,
                                      not_after_s=self._latest_plausible_s())
        if message is not None:
            self.participation = message  # one reference, replaced whole

    @property
    def exclusions(self) -> Exclusions:
        """The leader's exclusions as last heard (none before the first)."""
        heard = self.participation
        return () if heard is None else heard.exclusions

    def publish_participation(self, version: int, exclusions: Exclusions, tick: int,
                              t: float) -> None:
        """The leader: the exclusions of the plan it follows, for every agent."""
        message = Participation(sender=self.building, seq=self._seq["participation"],
                                tick=tick, campus_time_s=t, wall_time_s=time.time(),
                                plan_version=version, exclusions=exclusions,
                                campus_digest=self.digest)
        self._seq["participation"] += 1
        self._participation_pub.put(message.encode())

    def _on_alive(self, source: str) -> Any:
        def callback(sample: zenoh.Sample) -> None:
            change = self._liveliness.apply(str(sample.key_expr),
                                            sample.kind == zenoh.SampleKind.PUT)
            if change is None or change.building != source:
                return
            if (change.was is None or change.was) != change.now:
                self.log.warning("neighbour %s %s", source, "is back" if change.now else
                                 "lost its liveliness token")
        return callback

    def _token_held(self, source: str) -> bool:
        """Any session of ``source`` holds its token; one never heard of yet is assumed to."""
        return self._liveliness.alive(source) is not False

    def _answer_accepted(self) -> bytes | None:
        accepted = self._accepted  # one reference, replaced whole by the control thread
        if accepted is None:
            return None
        version, schedule, tick, t, exclusions = accepted
        with self._plan_lock:
            seq = self._seq["accepted"]
            self._seq["accepted"] += 1
        return AcceptedPlan(schema_version=plan_version_for(exclusions), sender=self.building,
                            seq=seq, tick=tick, campus_time_s=t, wall_time_s=time.time(),
                            plan_version=version, schedule=schedule, exclusions=exclusions,
                            campus_digest=self.digest).encode()

    def set_accepted(self, version: int, schedule: CommitmentSchedule, tick: int,
                     t: float, exclusions: Exclusions = ()) -> None:
        """The plan the leader follows from tick ``tick`` on (what its queryable answers)."""
        self._accepted = (version, schedule, tick, t, exclusions)

    # --- reading -------------------------------------------------------------------------
    def take_plan(self) -> LeaderPlan | None:
        """The newest plan received since the last call (newer than any taken), if any."""
        with self._plan_lock:
            plan, self._pending_plan = self._pending_plan, None
            if plan is not None:
                self._taken_version = plan.plan_version
        return plan

    def neighbours_alive(self, ticks_done: int) -> np.ndarray:
        """Per in-edge: token held and a message within ``stale_after_s``."""
        now = time.perf_counter()
        arrivals = self.inbox.arrivals
        alive = []
        for source in self.neighbours:
            if source not in arrivals:  # nothing yet: assumed settled for the first ticks
                alive.append(ticks_done < 3)
            else:
                alive.append(self._token_held(source)
                             and now - arrivals[source] <= self.stale_after_s)
        return np.array(alive, dtype=bool)

    # --- declaring and publishing --------------------------------------------------------
    def declare(self) -> None:
        campus, session = self.campus, self.session
        self._state_pub = session.declare_publisher(keys.building_state(campus, self.building))
        self._power_pub = session.declare_publisher(keys.building_power(campus, self.building))
        self._declared.append(session.liveliness().declare_token(
            keys.building_alive(campus, self.building, str(session.zid()))))
        if self.leader_id is not None:  # the leader's exclusions (its own, too: one path)
            key = keys.participation(campus, self.leader_id)
            if self.leader:
                self._participation_pub = session.declare_publisher(key)
            self._declared.append(session.declare_subscriber(key, self._on_participation))
        sources = sorted(set(self.neighbours))
        for source in sources:
            key = keys.building_state(campus, source)
            self._declared.append(session.declare_subscriber(key, self._on_state(source, key)))
            self._declared.append(session.liveliness().declare_subscriber(
                keys.building_alive(campus, source), self._on_alive(source), history=True))
        if self.leader:
            # zenoh.ext: the plan cached by a running console also reaches a leader that
            # (re)starts later, and a missed one is recovered (edge_agent/net/plan_channel.py)
            self._declared.append(declare_plan_subscriber(session, keys.leader_plan(campus),
                                                          self._on_plan))
            # a console started later asks for the accepted plan (edge_agent/net/plan_channel.py)
            self._declared.append(declare_accepted_queryable(
                session, keys.leader_accepted(campus), self._answer_accepted))
            if self.campus_loop:
                self._declared.append(session.declare_subscriber(keys.campus_meter(campus),
                                                                 self._on_meter))
        if sources:
            self._wait_for_router(keys.building_alive(campus, sources[0]))
        self.log.info("subscribed to %s%s", ", ".join(
            keys.building_state(campus, s) for s in sources) or "nothing",
            " + plan (answering leader/accepted)" + (" + campus meter" if self.campus_loop else "")
            if self.leader else "")

    def _wait_for_router(self, key: str, timeout_s: float = 1.0) -> None:
        """Until the router has the subscriptions just declared: a liveliness query follows
        them on the same link, so once it is answered the neighbours' next states are routed
        here.  Without it a restarted agent that declares just before a tick boundary misses
        that tick's states and runs its second tick without inputs."""
        try:
            for _ in self.session.liveliness().get(key, timeout=timeout_s):
                pass
        except zenoh.ZError as error:  # no router yet: the first ticks assume settled inputs
            self.log.info("no answer from the router to a liveliness query: %s", error)

    def publish_state(self, tick: int, t: float, shared: Sequence[float], reading: Measurement,
                      ramp: float, measured_comfort: float, result: StepResult | None,
                      stale: list[str], plan_version: int | None,
                      commitment_kw: float | None, fault: str | None = None,
                      excluded: bool = False) -> None:
        message = BuildingState(
            schema_version=3 if excluded else 2, excluded=excluded,  # v2 unless excluded
            sender=self.building, seq=self._seq["state"], tick=tick, campus_time_s=t,
            wall_time_s=time.time(), comfort_index=shared[0], comfort_rate=shared[1],
            input_effect=shared[2], following=shared[3], temperature_c=reading.temperature_c,
            power_kw=reading.power_kw, ramp_kw_per_s=ramp,
            measured_comfort_index=measured_comfort,
            guard=0 if result is None else int(result.guard[0]),
            isolated=False if result is None else bool(result.isolated[0]),
            stale_neighbours=stale, rejected=self.decoder.counts(),
            plan_version=plan_version, commitment_kw=commitment_kw, fault=fault,
            outdoor_air_c=reading.ambient_c if reading.ambient_measured else None,
            campus_digest=self.digest)
        self._seq["state"] += 1
        self._state_pub.put(message.encode())

    def publish_power(self, tick: int, t: float, power: float, following: bool = True,
                      quality: str = "measured", plan: tuple[int, float] | None = None) -> None:
        """``following``: false while the building's own control has the actuator;
        ``quality``: measured, held or modelled; ``plan``: the leader's (version, R*(t))."""
        message = PowerReading(sender=self.building, seq=self._seq["power"], tick=tick,
                               campus_time_s=t, wall_time_s=time.time(), power_kw=max(power, 0.0),
                               following=following, quality=quality,
                               plan_version=None if plan is None else plan[0],
                               commitment_kw=None if plan is None else plan[1],
                               campus_digest=self.digest)
        self._seq["power"] += 1
        self._power_pub.put(message.encode())

    def close(self) -> None:
        self.inbox.wake()
        for entity in reversed(self._declared):
            with contextlib.suppress(Exception):  # closing anyway
                entity.undeclare()
        self._declared.clear()
