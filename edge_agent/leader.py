"""The leader's side of a tick: the newest plan, the campus meter, the trajectory's reference.

The leader (B0) runs the :class:`~edge_agent.core.trajectory.TrajectoryGenerator` itself, so the
plan is followed to its end whatever happens to the console.  A newer plan from the console
takes over from the current state; in campus-loop modes the campus meter of the same tick
closes the slow loop, and its list of buildings that do not follow lets the others carry their
share at once (``edge_agent/core/non_following.py``).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from edge_agent.clock.calendar import UTC, CampusCalendar
from edge_agent.core.arrays import BoolArray
from edge_agent.core.consensus import PlanReference
from edge_agent.core.participation import Exclusions, excluded_during
from edge_agent.core.schedule import Change, CommitmentSchedule
from edge_agent.core.trajectory import TrajectoryGenerator
from edge_agent.core.weather import LiveReading, WeatherSource
from edge_agent.leader_checkpoint import LeaderCheckpointFile, capture, resume
from edge_agent.link import AgentLink

MAX_RESUME_GAP_S = 6 * 3600.0  # a checkpoint older than this is of another run, not a restart
IDLE_SCHEDULE = CommitmentSchedule(changes=(Change(time_s=0.0, level_kw=0.0, ramp_s=0.0),))


class ExcludedDuring:
    """``schedule ↦ the buildings excluded from its event`` under the plan the leader follows
    (what its trajectory generator asks of each new plan, with the saturated: saturation.py);
    the leader sets ``exclusions`` before it hands the generator a new schedule."""

    def __init__(self, ids: Sequence[str], calendar: CampusCalendar) -> None:
        self.ids, self.calendar = tuple(ids), calendar
        self.exclusions: Exclusions = ()

    def __call__(self, schedule: CommitmentSchedule) -> BoolArray | None:
        if not self.exclusions:
            return None
        return excluded_during(self.exclusions, self.ids, schedule.start_s, schedule.end_s,
                               self.calendar)

    def names(self, schedule: CommitmentSchedule) -> list[str]:
        mask = self(schedule)
        return [] if mask is None else [b for b, m in zip(self.ids, np.asarray(mask),
                                                          strict=True) if m]


@dataclass(frozen=True)
class LeaderInputs:
    """What the leader used at one tick."""

    plan: PlanReference
    meter_kw: float | None  # the campus meter (campus-loop modes)
    meter_lag: int | None  # ticks the meter's reading was behind
    stale: int  # 1 if the campus loop's meter reading was missing, late or incomplete
    campus_baseline_kw: float | None = None  # the campus loop's: meter − it is R̂_delivered
    loop_correction_kw: float | None = None  # the campus loop's c (R_eff = R* + c)


class LeaderReference:
    """The plan version the leader follows and its reference at each tick."""

    def __init__(self, generator: TrajectoryGenerator, link: AgentLink, campus_loop: bool,
                 log: logging.Logger, checkpoint: LeaderCheckpointFile | None = None,
                 calendar: CampusCalendar = UTC, weather: WeatherSource | None = None,
                 excluded: ExcludedDuring | None = None) -> None:
        """``checkpoint``: the accepted plan and the trajectory's state, saved every tick and
        resumed at the first (a restarted leader needs no console to resend its plan);
        ``weather``: what the feasibility of a new plan evaluates (fed the leader's own
        outdoor-air readings)."""
        self.generator = generator
        self.weather = weather
        self._weather_named = ""
        self.calendar = calendar  # how its log lines show times
        self.link = link
        self.campus_loop = campus_loop
        self.log = log
        self.plan_version = -1
        self.checkpoint = checkpoint
        self._resumed = checkpoint is None
        self._index = {b: i for i, b in enumerate(generator.model_ids)}
        self._outside: frozenset[str] = frozenset()  # left out of the trajectory's sums
        self._dropped: tuple[tuple[str, ...], tuple[str, ...]] = ((), ())  # live count
        self.excluded = excluded or ExcludedDuring(generator.model_ids, calendar)

    @property
    def exclusions(self) -> Exclusions:
        """The exclusions of the plan it follows."""
        return self.excluded.exclusions

    def followed_at(self, t: float) -> tuple[int, float]:
        """(plan version, R*(t)) of the plan followed so far: what the campus meter records."""
        return self.plan_version, float(self.generator.schedule.level_at(t))

    def _resume(self, t: float) -> None:
        self._resumed = True
        assert self.checkpoint is not None
        saved = self.checkpoint.load()
        if saved is None:
            return
        show = self.calendar.format
        if not 0.0 < t - saved.campus_time_s <= MAX_RESUME_GAP_S:
            self.log.warning("leader state of %s not resumed at %s (a checkpoint from another "
                             "run)", show(saved.campus_time_s), show(t))
            return
        self.excluded.exclusions = saved.exclusions  # before: the generator asks for them
        missed = resume(self.generator, saved, t, self.generator.step_s)
        self.plan_version = saved.plan_version
        self.log.warning("leader state resumed: plan v%d (%s), ε_ref %.4f at %s, advanced over "
                         "%d missed ticks", saved.plan_version,
                         saved.schedule.describe(self.calendar), saved.comfort_index,
                         show(saved.campus_time_s), missed)

    def _apply_newest_plan(self) -> None:
        plan = self.link.take_plan()
        # not newer than the resumed one: the same plan again (a console's cache)
        if plan is not None and plan.plan_version > self.plan_version:
            self.excluded.exclusions = plan.exclusions  # before: the generator asks for them
            self.generator.replace_schedule(plan.schedule)
            self.plan_version = plan.plan_version
            self.log.info("plan v%d from %s: %s%s", plan.plan_version, plan.sender,
                          "no event" if plan.schedule == IDLE_SCHEDULE else
                          plan.schedule.describe(self.calendar),
                          "" if not plan.exclusions else "; excluded " + ", ".join(
                              e.describe() for e in plan.exclusions))

    def _log_outside(self, t: float) -> None:
        ids = self.generator.model_ids
        outside = frozenset(ids[j] for j in self.generator.outside.reductions)
        if outside != self._outside:
            self.log.warning("%s: the trajectory counts on %s; not following, counted by "
                             "their meter: %s",
                             self.calendar.format(t), ", ".join(b for b in ids if b not in outside),
                             ", ".join(sorted(outside)) or "none")
            self._outside = outside

    def _log_participation(self, t: float, ambient: float) -> None:
        """Once per change: who the live count leaves out (saturated, cut off behind them)."""
        who = self.generator.participation
        if who is None:
            return
        ids = self.generator.model_ids
        saturated, cut_off = (tuple(ids[j] for j in mask.nonzero()[0])
                              for mask in (who.saturated, who.cut_off))
        if (saturated, cut_off) != self._dropped:
            self.log.warning("%s: at %.1f °C saturated: %s; cut off behind them: %s "
                             "(the trajectory's sums count the others)", self.calendar.format(t),
                             ambient, ", ".join(saturated) or "none", ", ".join(cut_off) or "none")
            self._dropped = (saturated, cut_off)

    def _observe_weather(self, t: float, ambient: float, measured: bool) -> None:
        if self.weather is None:
            return
        self.weather.advance(t)
        if measured:
            self.weather.observe(LiveReading(self.link.building, t, ambient))
        source = self.weather.ambient().source.split(" (")[0]
        if source != self._weather_named:
            self.log.info("%s: feasibility weather: %s", self.calendar.format(t), source)
            self._weather_named = source

    def inputs(self, k: int, t: float, ambient: float, deadline: float, stop: threading.Event,
               outdoor_air_measured: bool = False) -> LeaderInputs:
        if not self._resumed:
            self._resume(t)
        self._observe_weather(t, ambient, outdoor_air_measured)
        self._apply_newest_plan()
        self.link.set_accepted(self.plan_version, self.generator.schedule, k, t,
                               self.exclusions)
        self.link.publish_participation(self.plan_version, self.exclusions, k, t)
        meter_kw: float | None = None
        meter_lag: int | None = None
        not_following: dict[int, float] | None = None
        rejoining: dict[int, float] | None = None
        unheard: list[int] = []
        buildings: int | None = None
        stale = 0
        if self.campus_loop:
            meter = self.link.meter_inbox.collect(k, deadline, stop)["meter"]
            if meter is not None:
                meter_kw, meter_lag, buildings = meter.power_kw, k - meter.tick, meter.buildings
                not_following, rejoining = (
                    {self._index[b]: p for b, p in listed.items() if b in self._index}
                    for listed in (meter.not_following, meter.rejoining))
                unheard = [self._index[b] for b in meter.unheard if b in self._index]
                if meter_lag != 0 or not meter.complete:
                    stale += 1
            else:
                stale += 1
        plan = self.generator.reference(t, campus_meter_kw=meter_kw, ambient=ambient,
                                        not_following=not_following, rejoining=rejoining,
                                        unheard=unheard, meter_buildings=buildings)
        self._log_outside(t)
        self._log_participation(t, ambient)
        if self.checkpoint is not None:
            self.checkpoint.save(capture(self.generator, self.plan_version, t,
                                         self.checkpoint.digest, self.exclusions))
        loop = self.generator.loop if self.campus_loop else None
        return LeaderInputs(plan=plan, meter_kw=meter_kw, meter_lag=meter_lag, stale=stale,
                            campus_baseline_kw=None if loop is None else loop.baseline_kw,
                            loop_correction_kw=None if loop is None else loop.correction_kw)
