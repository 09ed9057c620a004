"""A virtual campus main meter: sums the buildings' power readings of each tick.

Run as ``campus-meter`` (``edge_agent/cli/meter.py``).  Subscribes to
``dr/<campus>/building/*/power`` (the meter reads every building; it is not a building and
feeds no observer) and publishes ``dr/<campus>/meter/campus`` for tick k as soon
as every building's reading of tick k is in, or at the deadline with the missing buildings'
newest readings (``complete = false``), with the buildings whose reading says they do not
follow and their power (``not_following``: the leader's trajectory counts on the others), and
for two minutes after such a building follows again its power too (``rejoining``: the leader
counts it by its meter until it delivers its share again).
On a real campus the main meter replaces it (and the agents' power readings still say who
follows).
With ``--history FILE`` it also appends one row per completed minute to the campus's meter
history (``edge_agent/meter/history.py``, committed row by row).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable

import zenoh

from edge_agent.clock.campus_clock import CampusClock
from edge_agent.meter.history import IntervalAccumulator, MeterHistory, calendar_time
from edge_agent.net import keys
from edge_agent.net.wire import CampusMeter, Decoder, PowerReading

REJOIN_TICKS = 24  # ticks a building that follows again is listed as rejoining (2 min)


class FollowingWatch:
    """Who does not follow at a tick, and who follows again since fewer than REJOIN_TICKS."""

    def __init__(self) -> None:
        self.following: dict[str, bool] = {}
        self.rejoined_at: dict[str, int] = {}

    def lists(self, k: int, values: dict[str, tuple[float, bool] | None]
              ) -> tuple[dict[str, float], dict[str, float]]:
        """(not following, rejoining): building → its power [kW] at tick k."""
        for b, v in values.items():
            if v is None:
                continue
            if v[1] and self.following.get(b) is False:
                self.rejoined_at[b] = k
            elif not v[1]:
                self.rejoined_at.pop(b, None)
            self.following[b] = v[1]
        for b in [b for b, k0 in self.rejoined_at.items() if k - k0 >= REJOIN_TICKS]:
            del self.rejoined_at[b]
        out = {b: v[0] for b, v in values.items() if v is not None and not v[1]}
        back = {b: v[0] for b in self.rejoined_at if (v := values.get(b)) is not None}
        return out, back


class CampusMeterProcess:
    def __init__(self, campus_name: str, ids: list[str], step_s: float, clock: CampusClock,
                 session: zenoh.Session, wait_fraction: float, log: logging.Logger,
                 campus_digest: str | None = None,
                 on_tick: Callable[[], object] | None = None) -> None:
        self.campus_name, self.ids, self.step_s, self.clock = campus_name, ids, step_s, clock
        self.session, self.wait_fraction, self.log = session, wait_fraction, log
        self.digest = campus_digest
        self.on_tick = on_tick  # after every published tick: the systemd watchdog
        self.decoder = Decoder(log, campus_digest=campus_digest)
        # per tick, per building: (power kW, following)
        self.readings: dict[int, dict[str, tuple[float, bool]]] = {}
        self.latest: dict[str, tuple[float, bool]] = {}
        self.cond = threading.Condition()
        self.seq = 0
        self.published = 0
        self.incomplete = 0
        self.history: MeterHistory | None = None  # appends 1-min intervals when set
        self.watch = FollowingWatch()

    def on_power(self, sample: zenoh.Sample) -> None:
        message = self.decoder.decode_building(sample.payload.to_bytes(), PowerReading,
                                               str(sample.key_expr), self.ids)
        if message is None:
            return
        building, reading = message.sender, (message.power_kw, message.following)
        with self.cond:
            self.readings.setdefault(message.tick, {})[building] = reading
            self.latest[building] = reading
            self.cond.notify_all()

    def run(self, stop: threading.Event, duration_s: float | None) -> None:
        self._sub = self.session.declare_subscriber(keys.all_building_power(self.campus_name),
                                                    self.on_power)
        publisher = self.session.declare_publisher(keys.campus_meter(self.campus_name))
        h = self.step_s
        k = max(self.clock.tick_at(self.clock.campus_time(), h), 0)
        last = None if duration_s is None else math.ceil(duration_s / h - 1e-9)
        n = len(self.ids)
        minutes = IntervalAccumulator(h)
        while not stop.is_set() and (last is None or k < last):
            t = self.clock.tick_time(k, h)
            if not self.clock.sleep_until(t, stop):
                break
            deadline = self.clock.wall_time(t) + self.wait_fraction * h / self.clock.time_scale
            with self.cond:
                while len(self.readings.get(k, {})) < n and not stop.is_set():
                    remaining = deadline - time.time()
                    if remaining <= 0:
                        break
                    self.cond.wait(min(remaining, 0.1))
                tick = self.readings.pop(k, {})
                for old in [j for j in self.readings if j < k]:
                    del self.readings[old]
                values = {b: tick.get(b, self.latest.get(b)) for b in self.ids}
            present = [v for v in values.values() if v is not None]
            complete = len(tick) == n
            if not complete:
                self.incomplete += 1
            out, back = self.watch.lists(k, values)
            message = CampusMeter(sender="meter", seq=self.seq, tick=k, campus_time_s=t,
                                  wall_time_s=time.time(),
                                  power_kw=float(sum(p for p, _ in present)),
                                  buildings=len(present), complete=complete,
                                  not_following=out, rejoining=back,
                                  campus_digest=self.digest)
            publisher.put(message.encode())
            if self.history is not None:
                done = minutes.add(calendar_time(self.clock.epoch, t), message.power_kw, complete)
                if done is not None:
                    self.history.append(done)
            self.seq += 1
            self.published += 1
            if self.on_tick is not None:
                self.on_tick()
            k += 1
        partial = minutes.flush()  # stopped mid-minute: keep it, marked incomplete
        if self.history is not None and partial is not None:
            self.history.append(partial)
        self.log.info("published %d ticks, %d incomplete, rejected %s", self.published,
                      self.incomplete, self.decoder.counts())
