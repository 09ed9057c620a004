"""The console side's one subscription to a running campus, over Zenoh.

Any console-side program (status, the decisions, the campus recorder, the launcher's progress)
watches the campus through one :class:`CampusLink`: one subscriber to every building's state,
one to the campus meter, one to the buildings' liveliness; :func:`console_session` opens a
session with one and closes both.  It keeps the newest of each in its
:class:`CampusView` and hands every validated message to the listeners registered with
:meth:`CampusLink.on_state` and :meth:`CampusLink.on_meter` (called on Zenoh's threads).
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import zenoh

from edge_agent.config.campus import CampusConfig
from edge_agent.config.digest import campus_digest
from edge_agent.core.thermal import AmbientProfile
from edge_agent.core.weather import LiveReading, WeatherSource
from edge_agent.net import keys
from edge_agent.net.liveliness import LivelinessTable
from edge_agent.net.session import ZenohOptions, close_session, open_session
from edge_agent.net.wire import BuildingState, CampusMeter, Decoder

log = logging.getLogger("leader_console")
StateListener = Callable[[BuildingState], None]
MeterListener = Callable[[CampusMeter], None]


@dataclass
class CampusView:
    """The newest state of every building, the campus meter and who is alive."""

    states: dict[str, BuildingState] = field(default_factory=dict)
    arrived: dict[str, float] = field(default_factory=dict)  # wall time of the last state
    meter: CampusMeter | None = None
    alive: set[str] = field(default_factory=set)
    lock: threading.Lock = field(default_factory=threading.Lock)

    @property
    def leader_time_s(self) -> float | None:
        """The campus clock as the newest state says it is."""
        with self.lock:
            if not self.states:
                return None
            return max(s.campus_time_s for s in self.states.values())

    def outdoor_air(self) -> list[LiveReading]:
        """The outdoor-air readings the buildings publish (those with an outdoor_air point)."""
        with self.lock:
            return [LiveReading(s.sender, s.campus_time_s, s.outdoor_air_c)
                    for s in self.states.values() if s.outdoor_air_c is not None]

    def weather(self, source: WeatherSource) -> AmbientProfile:
        """``source`` after the newest outdoor-air readings: the best ambient there is now."""
        for reading in self.outdoor_air():
            source.observe(reading)
        now = self.leader_time_s
        if now is not None:
            source.advance(now)
        return source.ambient()


class CampusLink:
    """One session-side subscriber set to a campus's states, meter and liveliness."""

    def __init__(self, session: zenoh.Session, campus: CampusConfig,
                 log: logging.Logger | None = None) -> None:
        """``log``: where rejected messages are reported (None: only counted)."""
        self.session = session
        self.campus = campus
        self.decoder = Decoder(log, campus_digest=campus_digest(campus))
        self.view = CampusView()
        self._state_listeners: list[StateListener] = []
        self._meter_listeners: list[MeterListener] = []
        self._liveliness = LivelinessTable()  # who holds a token (edge_agent/net/liveliness.py)
        name = campus.name
        self._subs: list[Any] = [
            session.declare_subscriber(keys.all_building_state(name), self._on_state),
            session.declare_subscriber(keys.campus_meter(name), self._on_meter),
            session.liveliness().declare_subscriber(keys.all_building_alive(name),
                                                    self._on_alive, history=True)]

    def on_state(self, listener: StateListener) -> None:
        self._state_listeners.append(listener)

    def on_meter(self, listener: MeterListener) -> None:
        self._meter_listeners.append(listener)

    def _on_state(self, sample: zenoh.Sample) -> None:
        message = self.decoder.decode_building(sample.payload.to_bytes(), BuildingState,
                                               str(sample.key_expr), self.campus.ids)
        if message is None:
            return
        with self.view.lock:
            self.view.states[message.sender] = message
            self.view.arrived[message.sender] = time.time()
        for listener in list(self._state_listeners):
            listener(message)

    def _on_meter(self, sample: zenoh.Sample) -> None:
        message = self.decoder.decode(sample.payload.to_bytes(), CampusMeter,
                                      str(sample.key_expr), expected_sender="meter")
        if message is None:
            return
        with self.view.lock:
            self.view.meter = message
        for listener in list(self._meter_listeners):
            listener(message)

    def _on_alive(self, sample: zenoh.Sample) -> None:
        with self.view.lock:
            change = self._liveliness.apply(str(sample.key_expr),
                                            sample.kind == zenoh.SampleKind.PUT)
            if change is None:
                return
            if change.now:
                self.view.alive.add(change.building)
            else:
                self.view.alive.discard(change.building)

    def wait_for_states(self, timeout_s: float, buildings: list[str] | None = None) -> bool:
        """Until a state from each of ``buildings`` (default: the leader) has arrived."""
        wanted = set(buildings or [self.campus.leader])
        deadline = time.time() + timeout_s
        while time.time() < deadline:
            with self.view.lock:
                if wanted <= set(self.view.states):
                    return True
            time.sleep(0.02)
        return False

    def close(self) -> None:
        """Undeclare the subscribers (the session is its owner's to close)."""
        self._listeners_off()
        for sub in reversed(self._subs):
            with contextlib.suppress(Exception):  # closing anyway
                sub.undeclare()
        self._subs.clear()

    def _listeners_off(self) -> None:
        self._state_listeners.clear()
        self._meter_listeners.clear()


@contextmanager
def console_session(options: ZenohOptions, campus: CampusConfig) -> Iterator[CampusLink]:
    """``with console_session(options, campus) as link``: the session is ``link.session``."""
    session = open_session(options, log)
    try:
        link = CampusLink(session, campus, log)
        try:
            yield link
        finally:
            link.close()
    finally:
        close_session(session)
