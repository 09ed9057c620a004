"""A virtual campus main meter: sums the buildings' power readings of each tick.

Run as ``campus-meter`` (``edge_agent/cli/meter.py``).  Subscribes to
``dr/<campus>/building/*/power`` (the meter reads every building; it is not a building and
feeds no observer) and publishes ``dr/<campus>/meter/campus`` for tick k as soon
as every building's reading of tick k is in, or at the deadline with the missing buildings'
newest readings (``complete = false``), with the buildings whose reading says they do not
follow and their power (``not_following``: the leader's trajectory counts on the others), and
for thirty minutes after such a building follows again its power too (``rejoining``: the leader
counts it by its meter until it delivers its share again).

Beyond its readings it watches the buildings' liveliness tokens (issue 20 item 5).  A building
whose token is gone (its agent stopped, crashed, or its host is cut off: the router drops the
token at once, or when the session's lease ends) is *silent*: it is listed as not following
with its last reading held, so the leader's sums leave it out at once rather than counting on a
building nobody controls.  A building never heard (no reading, no token) since the meter's
first ticks is *unheard* (v3 ``unheard``): its controller has not started, so it runs on its
own controls, at its baseline, and the leader counts it as delivering nothing.  The leader
itself is neither: it reads this meter, and a restarted leader's first ticks would list it.
On a real campus the main meter replaces it (and the agents' power readings still say who
follows).
With ``--history FILE`` it also appends one row per completed minute to the campus's meter
history (``edge_agent/meter/history.py``, committed row by row).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import zenoh

from edge_agent.clock.calendar import UTC, CampusCalendar
from edge_agent.clock.campus_clock import CampusClock
from edge_agent.clock.offset import ClockAlarm
from edge_agent.meter.history import IntervalAccumulator, MeterHistory, MeterReading
from edge_agent.net import keys
from edge_agent.net.liveliness import LivelinessTable
from edge_agent.net.wire import CampusMeter, Decoder, PowerReading

if TYPE_CHECKING:
    from edge_agent.net.metrics import MeterMetrics  # only with --metrics

# ticks a building that follows again is listed as rejoining (30 min): one that was back on its
# own setpoint catches up on the others' comfort, overshooting its share for ten minutes and
# more, and the leader sums it again once it has settled at its share (non_following.py);
# listed for 10 min only, B1 was still 36 kW over its share when the list ended and the
# leader's model of its return took over: the campus over-delivered by 49 kW
REJOIN_TICKS = 360
# ticks from the meter's first before a building with no reading and no token is unheard: the
# liveliness history of the tokens already declared arrives within them
UNHEARD_AFTER_TICKS = 3


@dataclass(frozen=True)
class Reading:
    """What the meter keeps of one building's PowerReading."""

    power_kw: float
    following: bool
    quality: str  # measured, held or modelled
    plan: tuple[int | None, float] | None  # the leader's (plan version, R*(t))

    @classmethod
    def of(cls, message: PowerReading) -> Reading:
        plan = None if message.commitment_kw is None else (message.plan_version,
                                                           message.commitment_kw)
        return cls(message.power_kw, message.following, message.quality, plan)


class FollowingWatch:
    """Who does not follow at a tick, and who follows again since fewer than REJOIN_TICKS."""

    def __init__(self) -> None:
        self.following: dict[str, bool] = {}
        self.rejoined_at: dict[str, int] = {}

    def lists(self, k: int, values: dict[str, Reading | None],
              absent: frozenset[str] = frozenset()
              ) -> tuple[dict[str, float], dict[str, float]]:
        """(not following, rejoining): building → its power [kW] at tick k; ``absent``:
        the silent and the unheard, who do not follow whatever their last reading said."""
        values = {b: v if v is None or b not in absent else replace(v, following=False)
                  for b, v in values.items()}
        for b in absent - {b for b, v in values.items() if v is not None}:
            self.following[b] = False  # unheard: its first reading is a rejoin
        for b, v in values.items():
            if v is None:
                continue
            if v.following and self.following.get(b) is False:
                self.rejoined_at[b] = k
            elif not v.following:
                self.rejoined_at.pop(b, None)
            self.following[b] = v.following
        for b in [b for b, k0 in self.rejoined_at.items() if k - k0 >= REJOIN_TICKS]:
            del self.rejoined_at[b]
        out = {b: v.power_kw for b, v in values.items() if v is not None and not v.following}
        back = {b: v.power_kw for b in self.rejoined_at if (v := values.get(b)) is not None}
        return out, back


def silent_and_unheard(ids: list[str], leader: str | None, heard: Collection[str],
                       liveliness: LivelinessTable, ticks_run: int
                       ) -> tuple[frozenset[str], frozenset[str]]:
    """(silent, unheard): the buildings but ``leader`` whose token is gone although they were
    ``heard``, and those neither heard nor holding a token once the meter has run
    UNHEARD_AFTER_TICKS ticks (a token unknown yet is not gone)."""
    others = [b for b in ids if b != leader]
    silent = frozenset(b for b in others if b in heard and liveliness.alive(b) is False)
    if ticks_run < UNHEARD_AFTER_TICKS:
        return silent, frozenset()
    return silent, frozenset(b for b in others if b not in heard and not liveliness.alive(b))


class CampusMeterProcess:
    def __init__(self, campus_name: str, ids: list[str], step_s: float, clock: CampusClock,
                 session: zenoh.Session, wait_fraction: float, log: logging.Logger,
                 campus_digest: str | None = None,
                 on_tick: Callable[[], object] | None = None,
                 metrics: MeterMetrics | None = None, leader: str | None = None,
                 calendar: CampusCalendar = UTC) -> None:
        """``leader``: the building that reads this meter, never listed silent or unheard."""
        self.campus_name, self.ids, self.step_s, self.clock = campus_name, ids, step_s, clock
        self.leader, self.calendar = leader, calendar
        self.session, self.wait_fraction, self.log = session, wait_fraction, log
        self.digest = campus_digest
        self.on_tick = on_tick  # after every published tick: the systemd watchdog
        self.metrics = metrics  # --metrics: Prometheus (edge_agent/net/metrics.py)
        self.decoder = Decoder(log, campus_digest=campus_digest)
        # per tick, per building
        self.readings: dict[int, dict[str, Reading]] = {}
        self.latest: dict[str, Reading] = {}
        self.cond = threading.Condition()
        self.seq = 0
        self.published = 0
        self.incomplete = 0
        self.history: MeterHistory | None = None  # appends 1-min intervals when set
        self.watch = FollowingWatch()
        self.liveliness = LivelinessTable()  # who holds a token (edge_agent/net/liveliness.py)
        self._absent_named: tuple[frozenset[str], frozenset[str]] = (frozenset(), frozenset())
        # its own clock against the buildings': an ERROR while it is off (clock/offset.py)
        self.clock_alarm = ClockAlarm(self.decoder.clock, step_s / clock.time_scale)

    def on_power(self, sample: zenoh.Sample) -> None:
        message = self.decoder.decode_building(sample.payload.to_bytes(), PowerReading,
                                               str(sample.key_expr), self.ids)
        if message is None:
            return
        building, reading = message.sender, Reading.of(message)
        with self.cond:
            self.readings.setdefault(message.tick, {})[building] = reading
            self.latest[building] = reading
            self.cond.notify_all()

    def on_alive(self, sample: zenoh.Sample) -> None:
        with self.cond:
            self.liveliness.apply(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

    def absent(self, ticks_run: int) -> tuple[frozenset[str], frozenset[str]]:
        """(silent, unheard) now (:func:`silent_and_unheard`)."""
        with self.cond:
            return silent_and_unheard(self.ids, self.leader, self.latest.keys(),
                                      self.liveliness, ticks_run)

    def _log_absent(self, t: float, silent: frozenset[str], unheard: frozenset[str]) -> None:
        if (silent, unheard) != self._absent_named:
            self.log.warning("%s: silent (token gone, last reading held, not following): %s; "
                             "unheard (no reading, no token, at baseline): %s",
                             self.calendar.format(t),
                             ", ".join(sorted(silent)) or "none",
                             ", ".join(sorted(unheard)) or "none")
            self._absent_named = (silent, unheard)

    def run(self, stop: threading.Event, duration_s: float | None) -> None:
        self._sub = self.session.declare_subscriber(keys.all_building_power(self.campus_name),
                                                    self.on_power)
        self._alive_sub = self.session.liveliness().declare_subscriber(
            keys.all_building_alive(self.campus_name), self.on_alive, history=True)
        publisher = self.session.declare_publisher(keys.campus_meter(self.campus_name))
        h = self.step_s
        k = self.clock.tick_at(self.clock.campus_time(), h)
        first = k
        end = self.clock.run_end(duration_s)
        minutes = IntervalAccumulator(h)
        while not stop.is_set() and (end is None or self.clock.tick_time(k, h) < end):
            t = self.clock.tick_time(k, h)
            if not self.clock.sleep_until(t, stop):
                break
            lag_s = time.time() - self.clock.wall_time(t)
            deadline = self.clock.wall_time(t) + self.wait_fraction * h / self.clock.time_scale
            tick, values = self._collect(k, deadline, stop)
            present = [v for v in values.values() if v is not None]
            complete = len(tick) == len(self.ids)
            if not complete:
                self.incomplete += 1
            silent, unheard = self.absent(k - first)
            self._log_absent(t, silent, unheard)
            out, back = self.watch.lists(k, values, silent | unheard)
            message = CampusMeter(schema_version=3 if unheard else 2, sender="meter",
                                  seq=self.seq, tick=k, campus_time_s=t,
                                  wall_time_s=time.time(),
                                  power_kw=float(sum(v.power_kw for v in present)),
                                  buildings=len(present), complete=complete,
                                  not_following=out, rejoining=back,
                                  unheard=tuple(sorted(unheard)), campus_digest=self.digest)
            publisher.put(message.encode())
            reading = self._history_reading(t, message, tick, values)
            if self.history is not None:
                done = minutes.add(reading)
                if done is not None:
                    self.history.append(done)
            if self.metrics is not None:
                self._measure(lag_s, reading, tick, values)
            self.seq += 1
            self.published += 1
            if self.on_tick is not None:
                self.on_tick()
            if (alarm := self.clock_alarm.check()) is not None:
                self.log.log(*alarm)
            k += 1
        partial = minutes.flush()  # stopped mid-minute: keep it, marked incomplete
        if self.history is not None and partial is not None:
            self.history.append(partial)
        self.log.info("published %d ticks, %d incomplete, rejected %s", self.published,
                      self.incomplete, self.decoder.counts())

    def _measure(self, lag_s: float, reading: MeterReading, tick: dict[str, Reading],
                 values: dict[str, Reading | None]) -> None:
        """Buildings by quality: measured, held or modelled at this tick, or missing (none of
        this tick: the sum used its newest reading, or nothing before any)."""
        assert self.metrics is not None
        qualities = {"measured": 0, "held": 0, "modelled": 0,
                     "missing": len(values) - len(tick)}
        for v in tick.values():
            qualities[v.quality] += 1
        self.metrics.observe(lag_s, reading.complete, reading.power_kw, qualities,
                             reading.plan_version, self.decoder.counts())

    def _collect(self, k: int, deadline: float, stop: threading.Event
                 ) -> tuple[dict[str, Reading], dict[str, Reading | None]]:
        """The readings of tick k (waiting until ``deadline``), and per building the one the
        sum uses: its reading of tick k, else its newest."""
        with self.cond:
            while len(self.readings.get(k, {})) < len(self.ids) and not stop.is_set():
                remaining = deadline - time.time()
                if remaining <= 0:
                    break
                self.cond.wait(min(remaining, 0.1))
            tick = self.readings.pop(k, {})
            for old in [j for j in self.readings if j < k]:
                del self.readings[old]
            return tick, {b: tick.get(b, self.latest.get(b)) for b in self.ids}

    def _history_reading(self, t: float, message: CampusMeter, tick: dict[str, Reading],
                         values: dict[str, Reading | None]) -> MeterReading:
        """What the history keeps of a tick: a building missing at this tick counts as held
        (the sum used its newest reading), one that said so as held or modelled."""
        held = [b for b, v in values.items() if b not in tick or (v and v.quality == "held")]
        modelled = [b for b, v in values.items() if v is not None and v.quality == "modelled"]
        leader = next((v.plan for v in tick.values() if v.plan is not None), None)
        return MeterReading(time_s=t, power_kw=message.power_kw, complete=message.complete,
                            held=tuple(held), modelled=tuple(modelled),
                            commitment_kw=None if leader is None else leader[1],
                            plan_version=None if leader is None else leader[0])
