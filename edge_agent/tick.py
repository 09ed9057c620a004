"""One control tick of one building, as one step of the in-process simulator does it.

1. read the plant (sensor temperature, metered power, ambient) and publish the power reading;
2. take each in-neighbour's state of tick k − 1 (wait until the deadline, then use its newest
   older state; before any has arrived, [own measured ε, 0, 0, 1]);
3. the leader takes its reference (:mod:`edge_agent.leader`);
4. ``core.step`` → ramp, shared row; command the ramp; publish the state of tick k.

A building cut off from every live source (isolated: it returns to its baseline) says so in its
next power reading (``following = false``), so that the campus meter lists it and the leader
counts it out at once, as an overridden one (beyond the paper; before, the leader still summed
it: B1 overridden left B3 without a source and its share uncarried).

On a local day the leader's exclusions name this building (edge_agent/core/participation.py)
it is a declared non-follower: ``following = 0`` in its power reading and state, its core
holds its baseline, and the plant is released instead of commanded, so a BMS plant writes
nothing at its priority (it relinquishes once if it held the slot when the day began, and
never takes it while excluded; its heartbeat keeps running: the agent is alive and says so).

Tick −1 only publishes the initial state (measured ε, 0, 0, 1), as the simulator's initial rows.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

import numpy as np

from edge_agent.checkpoint import ObserverCheckpointFile
from edge_agent.clock.calendar import UTC, CampusCalendar
from edge_agent.core.consensus import (
    SHARED_COLUMNS,
    ConsensusCore,
    PlanReference,
    StepResult,
    initial_row,
)
from edge_agent.core.participation import excluded_at
from edge_agent.core.thermal import BuildingParameters
from edge_agent.leader import LeaderInputs, LeaderReference
from edge_agent.link import AgentLink
from edge_agent.plant.base import Measurement, Plant
from edge_agent.reading_guard import GuardVerdict, ReadingGuard, release_ramp
from edge_agent.tick_record import TickRecord


class ControlTick:
    """The tick of one building over its collaborators; counts the stale inputs it used."""

    def __init__(self, building: str, model: BuildingParameters, core: ConsensusCore,
                 plant: Plant, link: AgentLink, leader: LeaderReference | None,
                 deadline: Callable[[float], float],
                 observer_file: ObserverCheckpointFile | None = None,
                 reading_guard: ReadingGuard | None = None,
                 calendar: CampusCalendar = UTC) -> None:
        """``deadline(t)``: the wall time until which the tick at campus time t waits;
        ``reading_guard``: what judges the plant's readings (edge_agent/reading_guard.py);
        ``calendar``: the campus's local days, which the exclusions name."""
        self.building, self.model, self.core, self.plant = building, model, core, plant
        self.link, self.leader, self.deadline = link, leader, deadline
        self.observer_file = observer_file
        self.neighbours = link.neighbours
        self.stale_inputs = 0
        self._stale: list[str] = []  # neighbours dropped at the last tick
        self.reading_guard = reading_guard or ReadingGuard(float(model.max_power[0]))
        self.fault: str | None = None  # the reading guard's verdict, published in the state
        self._following = True
        self.calendar = calendar
        self.excluded = False  # the leader's exclusions name this building today
        # no live source at the last tick: returning to baseline, so the power reading says
        # it does not follow and the leader counts it out (issue 20 item 5; non_following.py)
        self.isolated = False
        self.log = logging.getLogger(f"edge_agent.{building}")
        # wall seconds of the last plant read and command (a BMS's round trips: the metrics)
        self.plant_round_trip_s = {"read": 0.0, "command": 0.0}

    @property
    def plan_version(self) -> int | None:
        return None if self.leader is None else self.leader.plan_version

    def _comfort(self, temperature_c: float) -> float:
        return float(self.model.comfort_index(np.array([temperature_c]))[0])

    def _publish(self, k: int, t: float, shared: list[float], reading: Measurement,
                 ramp: float, result: StepResult | None, commitment_kw: float | None) -> None:
        self.link.publish_state(k, t, shared, reading, ramp, self._comfort(reading.temperature_c),
                                result, self._stale, self.plan_version, commitment_kw,
                                fault=self.fault, excluded=self.excluded)

    def _guarded(self, raw: Measurement) -> GuardVerdict:
        verdict = self.reading_guard.check(raw)
        if (verdict.fault, verdict.following) != (self.fault, self._following):
            self.log.warning("readings: %s%s", verdict.fault or "good again, following",
                             "" if verdict.fault is None else ", holding the last good one"
                             if verdict.following else ", not following: the building's own "
                             "control has the actuator")
        self.fault, self._following = verdict.fault, verdict.following
        return verdict

    def _excluded_at(self, t: float) -> bool:
        excluded = self.building in excluded_at(self.link.exclusions, t, self.calendar)
        if excluded != self.excluded:
            self.log.warning("%s: %s", self.calendar.format(t),
                             "excluded today: not following, holding the baseline, nothing "
                             "written to the building" if excluded else
                             "no longer excluded: following again")
        self.excluded = excluded
        self.core.excluded[0] = excluded
        return excluded

    def initial(self, k: int, t: float) -> None:
        """Publish the state the simulator starts from; resume the observer if checkpointed."""
        reading = self._guarded(self.plant.read(t)).measurement
        comfort = self._comfort(reading.temperature_c)
        self._publish(k, t, initial_row(comfort), reading, 0.0, None, None)
        if self.observer_file is not None:
            self.observer_file.restore(self.core, comfort, reading.power_kw)

    def _neighbour_rows(self, k: int, measured_comfort: float, deadline: float,
                        stop: threading.Event) -> tuple[np.ndarray, dict[str, int | None]]:
        """One row per in-edge (the newest state of tick ≤ k − 1) and each one's lag."""
        received = self.link.inbox.collect(k - 1, deadline, stop)
        rows = np.empty((len(self.neighbours), len(SHARED_COLUMNS)))
        lags: dict[str, int | None] = {}
        for e, source in enumerate(self.neighbours):
            message = received[source]
            if message is None:
                rows[e] = initial_row(measured_comfort)
                lags[source] = None
            else:
                rows[e] = message.shared_row()
                lags[source] = k - 1 - message.tick
        for message in received.values():
            if message is None or message.tick != k - 1:
                self.stale_inputs += 1
        return rows, lags

    def run(self, k: int, t: float, ticks_done: int, stop: threading.Event, lag_s: float = 0.0
            ) -> TickRecord:
        """Tick k at campus instant t, started ``lag_s`` wall seconds after it."""
        began = time.perf_counter()
        measurement = self.plant.read(t)
        self.plant_round_trip_s["read"] = time.perf_counter() - began
        verdict = self._guarded(measurement)
        reading = verdict.measurement  # never a bad value: the last good one is held
        temperature = np.array([reading.temperature_c])
        # the model's P: the reading, or in cascade the local loop's reference (the meter still
        # goes to the neighbours, the campus meter and the loop itself)
        controlled = self.plant.controlled_power()
        power = np.array([reading.power_kw if controlled is None else controlled])
        following = verdict.following and not self._excluded_at(t)
        self.link.publish_power(k, t, reading.power_kw, following and not self.isolated,
                                verdict.quality,
                                None if self.leader is None else self.leader.followed_at(t))
        measured_comfort = float(self.model.comfort_index(temperature)[0])

        deadline = self.deadline(t)
        rows, lags = self._neighbour_rows(k, measured_comfort, deadline, stop)
        alive = self.link.neighbours_alive(ticks_done)
        leader: LeaderInputs | None = None
        plan = PlanReference()
        if self.leader is not None:
            leader = self.leader.inputs(k, t, reading.ambient_c, deadline, stop,
                                        reading.ambient_measured)
            self.stale_inputs += leader.stale
            plan = leader.plan
        result = self.core.step(temperature, power, reading.ambient_c, rows, plan, alive)
        ramp = float(result.ramp[0])
        began = time.perf_counter()
        if following:
            # the plant's local loop (a BMS's) sees only what the guard accepted
            self.plant.command_ramp(ramp, t, self.core.step_s, accepted_kw=reading.power_kw,
                                    held=verdict.fault is not None)
        else:  # the BMS has the actuator (overridden, or excluded today): following = 0, the
            # neighbours drop this building
            ramp = release_ramp(self.model, result, reading, self.core.step_s)
            self.plant.release(ramp, t, self.core.step_s)
        self.plant_round_trip_s["command"] = time.perf_counter() - began
        self.isolated = bool(result.isolated[0])
        shared = [float(v) for v in result.shared[0]]
        if not following:
            shared[3] = 0.0  # FOLLOWING
        if self.observer_file is not None:
            self.observer_file.save(self.core)
        self._stale = [s for e, s in enumerate(self.neighbours) if not alive[e]]
        commitment = None if leader is None else plan.commitment_kw
        self._publish(k, t, shared, reading, ramp, result, commitment)
        estimate = result.consensus_estimate[0]
        own = result.own_state[0]
        return TickRecord(
            building=self.building, tick=k, time_s=t, temperature_c=reading.temperature_c,
            true_temperature_c=self.plant.true_temperature(), power_kw=reading.power_kw,
            ambient_c=reading.ambient_c,
            counterfactual_kw=float(self.model.counterfactual_power(reading.ambient_c)[0]),
            ramp_kw_per_s=ramp, shared=tuple(shared),
            consensus_estimate=(float(estimate[0]), float(estimate[1])),
            own_state=(float(own[0]), float(own[1])), comfort_index=measured_comfort,
            neighbour_lag=lags,
            neighbour_rows={s: tuple(float(v) for v in rows[e])
                            for e, s in enumerate(self.neighbours)},
            meter_kw=None if leader is None else leader.meter_kw,
            meter_lag=None if leader is None else leader.meter_lag,
            commitment_kw=commitment,
            reference=None if leader is None else (plan.comfort_index, plan.comfort_rate),
            plan_version=self.plan_version,
            alive={s: bool(alive[e]) for e, s in enumerate(self.neighbours)},
            guard=int(result.guard[0]), isolated=bool(result.isolated[0]),
            update_wall_s=time.time(), fault=self.fault, following=shared[3], lag_s=lag_s,
            campus_baseline_kw=None if leader is None else leader.campus_baseline_kw,
            loop_correction_kw=None if leader is None else leader.loop_correction_kw)
