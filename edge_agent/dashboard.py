"""Live Rerun dashboard: entity paths, and the non-blocking stream an edge agent logs into.

Entity paths (declared here once; the console's offline recording uses the same ones)::

    campus/<building>/comfort/measured        ε from the measured temperature
    campus/<building>/comfort/estimate        ε as the agent shares it (own state)
    campus/<building>/comfort/true            ε of the true plant (offline simulation only)
    campus/<building>/temperature             °C
    campus/<building>/band/low|high           θset ∓ Δθ, °C
    campus/<building>/power                   kW, metered
    campus/<building>/baseline                kW, counterfactual (day-of baseline)
    campus/<building>/ramp                    kW/s, commanded u
    campus/<building>/consensus/error/comfort|rate      δ (true, NaN when unknown)
    campus/<building>/consensus/estimate/comfort|rate   δ̂ the controller used
    campus/<building>/observer/error/comfort|rate       δ − δ̂ (NaN when unknown)
    campus/<building>/neighbours/<id>/alive   1 live, 0 silent
    campus/<building>/events                  TextLog
    campus/power, campus/baseline, campus/reduction, campus/commitment,
    campus/effective_commitment               kW (console)
    campus/plan/comfort, campus/plan/rate     leader reference (ε_ref, ξ_ref)
    campus/events                             TextLog of plan versions and decisions

All of it on one duration timeline, ``campus_time``: seconds after midnight of the campus day.
All processes of one campus run use the same application id and recording id, so one viewer
(or one merged ``.rrd``) shows the whole campus.

:class:`DashboardStream` never slows the control loop: ``log()`` appends to a bounded queue
(oldest dropped and counted) and returns; one daemon thread per sink owns its own Rerun
``RecordingStream`` (same ids). The gRPC thread probes the viewer's TCP port before connecting
(a gRPC sink made while nothing listens blocks ~5 s and never reconnects), checks the
connection with a bounded ``flush`` about once a second, and after a failure drops that stream
and connects a fresh one when the port answers again. A stuck gRPC stream can never hold up
the file sink: they are separate threads and separate streams.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import socket
import threading
import time
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np
import rerun as rr  # imported here, not first in a worker thread (imports hold the GIL)
from numpy.typing import NDArray

log = logging.getLogger(__name__)

APPLICATION_ID = "campus_dr"
TIMELINE = "campus_time"
ROOT = "campus"

COMFORT_MEASURED = "comfort/measured"
COMFORT_ESTIMATE = "comfort/estimate"
COMFORT_TRUE = "comfort/true"  # offline simulation only: the plant's true ε
TEMPERATURE = "temperature"
BAND_LOW = "band/low"
BAND_HIGH = "band/high"
POWER = "power"
BASELINE = "baseline"
RAMP = "ramp"
COMPONENTS = ("comfort", "rate")  # the two coordinates of δ, δ̂ and the plan: ε and ξ
CONSENSUS_ERROR = tuple(f"consensus/error/{c}" for c in COMPONENTS)
CONSENSUS_ESTIMATE = tuple(f"consensus/estimate/{c}" for c in COMPONENTS)
OBSERVER_ERROR = tuple(f"observer/error/{c}" for c in COMPONENTS)
NEIGHBOURS = "neighbours"
EVENTS = "events"

CAMPUS_POWER = f"{ROOT}/power"
CAMPUS_BASELINE = f"{ROOT}/baseline"
CAMPUS_REDUCTION = f"{ROOT}/reduction"
CAMPUS_COMMITMENT = f"{ROOT}/commitment"
CAMPUS_EFFECTIVE = f"{ROOT}/effective_commitment"  # R* + the campus-meter loop's correction
CAMPUS_PLAN = tuple(f"{ROOT}/plan/{c}" for c in COMPONENTS)
CAMPUS_EVENTS = f"{ROOT}/{EVENTS}"

# campus-level children of ``campus/``: no building may be called so
RESERVED_IDS = frozenset({"power", "baseline", "reduction", "commitment",
                          "effective_commitment", "plan", EVENTS})

NAN2: tuple[float, float] = (math.nan, math.nan)


def building_path(building: str, leaf: str = "") -> str:
    """``campus/<building>[/<leaf>]``."""
    if not building or "/" in building or building in RESERVED_IDS:
        raise ValueError(f"building id {building!r} cannot be an entity path segment here")
    return f"{ROOT}/{building}/{leaf}" if leaf else f"{ROOT}/{building}"


def neighbour_alive_path(building: str, neighbour: str) -> str:
    return building_path(building, f"{NEIGHBOURS}/{neighbour}/alive")


@dataclass(frozen=True, slots=True)
class BuildingSnapshot:
    """What one edge agent shows at one control tick (NaN: unknown)."""

    building: str
    campus_time: float  # s after midnight
    comfort_measured: float
    comfort_estimate: float
    temperature: float  # °C
    band_low: float  # °C
    band_high: float  # °C
    power: float  # kW
    baseline: float  # kW
    ramp: float  # kW/s
    consensus_error: tuple[float, float] = NAN2
    consensus_estimate: tuple[float, float] = NAN2
    observer_error: tuple[float, float] = NAN2
    neighbours_alive: Mapping[str, bool] = field(default_factory=dict)
    events: tuple[str, ...] = ()  # free text, e.g. "isolated: returning to baseline"

    def scalars(self) -> dict[str, float]:
        """Leaf path (under ``campus/<building>/``) → value."""
        out = {COMFORT_MEASURED: self.comfort_measured, COMFORT_ESTIMATE: self.comfort_estimate,
               TEMPERATURE: self.temperature, BAND_LOW: self.band_low, BAND_HIGH: self.band_high,
               POWER: self.power, BASELINE: self.baseline, RAMP: self.ramp}
        for paths, values in ((CONSENSUS_ERROR, self.consensus_error),
                              (CONSENSUS_ESTIMATE, self.consensus_estimate),
                              (OBSERVER_ERROR, self.observer_error)):
            out.update(zip(paths, values, strict=True))
        for neighbour, alive in self.neighbours_alive.items():
            out[f"{NEIGHBOURS}/{neighbour}/alive"] = 1.0 if alive else 0.0
        return {leaf: float(v) for leaf, v in out.items()}

    def entity_scalars(self) -> dict[str, float]:
        return {building_path(self.building, leaf): v for leaf, v in self.scalars().items()}

    @property
    def events_path(self) -> str:
        return building_path(self.building, EVENTS)

    @property
    def style_key(self) -> str:
        return self.building

    def styles(self) -> dict[str, Any]:
        return building_styles(self.building, self.neighbours_alive)


@dataclass(frozen=True, slots=True)
class CampusSnapshot:
    """What the leader console shows at one instant of a live event (NaN: unknown)."""

    campus_time: float  # s after midnight
    power: float  # kW, campus meter
    baseline: float  # kW
    commitment: float  # kW, R*
    effective_commitment: float = math.nan  # kW, R* + campus-loop correction
    plan: tuple[float, float] = NAN2  # (ε_ref, ξ_ref)
    events: tuple[str, ...] = ()  # plan versions, decisions, warnings

    def entity_scalars(self) -> dict[str, float]:
        return {CAMPUS_POWER: self.power, CAMPUS_BASELINE: self.baseline,
                CAMPUS_REDUCTION: self.baseline - self.power,
                CAMPUS_COMMITMENT: self.commitment, CAMPUS_EFFECTIVE: self.effective_commitment,
                CAMPUS_PLAN[0]: self.plan[0], CAMPUS_PLAN[1]: self.plan[1]}

    events_path = CAMPUS_EVENTS
    style_key = ROOT

    def styles(self) -> dict[str, Any]:
        return campus_styles()


Snapshot = BuildingSnapshot | CampusSnapshot


_GREY = (150, 150, 150)


def building_styles(building: str, neighbours: Iterable[str] = ()) -> dict[str, Any]:
    """Static ``SeriesLines`` (legend names, colours) of one building's scalar entities."""
    styles: dict[str, Any] = {
        building_path(building, COMFORT_MEASURED): rr.SeriesLines(names=f"{building} measured"),
        building_path(building, COMFORT_ESTIMATE): rr.SeriesLines(names=building),
        building_path(building, COMFORT_TRUE): rr.SeriesLines(names=building),
        building_path(building, TEMPERATURE): rr.SeriesLines(names="temperature"),
        building_path(building, BAND_LOW): rr.SeriesLines(names="band low", colors=_GREY),
        building_path(building, BAND_HIGH): rr.SeriesLines(names="band high", colors=_GREY),
        building_path(building, POWER): rr.SeriesLines(names="power"),
        building_path(building, BASELINE): rr.SeriesLines(names="baseline", colors=_GREY),
        building_path(building, RAMP): rr.SeriesLines(names="ramp"),
    }
    for paths in (CONSENSUS_ERROR, CONSENSUS_ESTIMATE, OBSERVER_ERROR):
        for path in paths:
            styles[building_path(building, path)] = rr.SeriesLines(names=building)
    for neighbour in neighbours:
        styles[neighbour_alive_path(building, neighbour)] = rr.SeriesLines(names=neighbour)
    return styles


_RED = (220, 50, 50)
_BLUE = (40, 110, 220)
_ORANGE = (240, 150, 30)
_WHITE = (235, 235, 235)


def campus_styles() -> dict[str, Any]:
    """Static ``SeriesLines`` of the console's campus-level entities."""
    return {
        CAMPUS_REDUCTION: rr.SeriesLines(names="reduction", colors=_BLUE, widths=2.0),
        CAMPUS_COMMITMENT: rr.SeriesLines(names="commitment R*", colors=_RED, widths=2.0),
        CAMPUS_EFFECTIVE: rr.SeriesLines(names="effective commitment", colors=_ORANGE),
        CAMPUS_POWER: rr.SeriesLines(names="campus power", colors=_BLUE, widths=2.0),
        CAMPUS_BASELINE: rr.SeriesLines(names="baseline", colors=_GREY, widths=2.0),
        CAMPUS_PLAN[0]: rr.SeriesLines(names="plan ε_ref", colors=_WHITE, widths=1.0),
        CAMPUS_PLAN[1]: rr.SeriesLines(names="plan ξ_ref", colors=_WHITE, widths=1.0),
    }


def log_styles(rec: Any, styles: Mapping[str, Any]) -> None:
    for path, style in styles.items():
        rec.log(path, style, static=True)


def _columns(snapshots: Sequence[Snapshot]) -> dict[str, tuple[list[float], list[float]]]:
    """Entity path → (times, values) over a batch of snapshots."""
    series: dict[str, tuple[list[float], list[float]]] = {}
    for snap in snapshots:
        for path, value in snap.entity_scalars().items():
            times, values = series.setdefault(path, ([], []))
            times.append(snap.campus_time)
            values.append(value)
    return series


Values = Sequence[float] | NDArray[np.float64]


def send_scalar_columns(rec: Any, series: Mapping[str, tuple[Values, Values]]) -> None:
    """One ``send_columns`` per entity path: (campus times, values)."""
    for path, (times, values) in series.items():
        rec.send_columns(path,
                         indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(times, np.float64))],
                         columns=rr.Scalars.columns(scalars=np.asarray(values, np.float64)))


def send_text_events(rec: Any, path: str, times: Sequence[float], texts: Sequence[str],
                     level: str = "INFO") -> None:
    if not texts:
        return
    rec.send_columns(path,
                     indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(times, np.float64))],
                     columns=rr.TextLog.columns(text=list(texts), level=[level] * len(texts)))


SLICE = 32  # snapshots per send: a backlog is sent in slices, yielding the GIL in between


def _log_batch(rec: Any, snapshots: Sequence[Snapshot], styled: set[str]) -> None:
    for start in range(0, len(snapshots), SLICE):
        if start:
            time.sleep(0)  # let the control loop run between slices
        _log_slice(rec, snapshots[start:start + SLICE], styled)


def _log_slice(rec: Any, snapshots: Sequence[Snapshot], styled: set[str]) -> None:
    for snap in snapshots:
        if snap.style_key not in styled:
            styled.add(snap.style_key)
            log_styles(rec, snap.styles())
    send_scalar_columns(rec, _columns(snapshots))
    events: dict[str, tuple[list[float], list[str]]] = {}
    for snap in snapshots:
        for text in snap.events:
            times, texts = events.setdefault(snap.events_path, ([], []))
            times.append(snap.campus_time)
            texts.append(text)
    for path, (times, texts) in events.items():
        send_text_events(rec, path, times, texts)


def _new_recording(application_id: str, recording_id: str) -> Any:
    return rr.RecordingStream(application_id, recording_id=recording_id, default_enabled=True)


def viewer_address(url: str) -> tuple[str, int]:
    """Host and port of a ``rerun+http://host:port/proxy`` url (default port 9876)."""
    parts = urlsplit(url)
    return parts.hostname or "127.0.0.1", parts.port or 9876


def port_open(host: str, port: int, timeout: float = 0.2) -> bool:
    """Whether something accepts TCP connections at host:port (a cheap 'is a viewer there')."""
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


class _Queue:
    """Bounded FIFO: ``put`` drops the oldest when full and counts it; O(1), never blocks long."""

    def __init__(self, capacity: int) -> None:
        self._items: deque[Snapshot] = deque()
        self._capacity = capacity
        self._lock = threading.Lock()
        self.dropped = 0

    def put(self, item: Snapshot) -> None:
        with self._lock:
            if len(self._items) >= self._capacity:
                self._items.popleft()
                self.dropped += 1
            self._items.append(item)

    def put_back(self, items: Sequence[Snapshot]) -> None:
        """Return ``items`` (older than anything queued) to the front; the oldest go first."""
        with self._lock:
            merged = [*items, *self._items]
            excess = max(0, len(merged) - self._capacity)
            self.dropped += excess
            self._items = deque(merged[excess:])

    def take_all(self) -> list[Snapshot]:
        with self._lock:
            items = list(self._items)
            self._items.clear()
        return items

    def __len__(self) -> int:
        return len(self._items)


class _SinkWorker(threading.Thread):
    """A daemon thread that owns one RecordingStream and drains one queue into it."""

    poll_s = 0.2  # batch period: fewer, larger send_columns calls hold the GIL less often

    def __init__(self, name: str, application_id: str, recording_id: str, capacity: int) -> None:
        super().__init__(name=name, daemon=True)
        self.application_id = application_id
        self.recording_id = recording_id
        self.queue = _Queue(capacity)
        self.queue_capacity = capacity
        self.stop_event = threading.Event()
        self.sent = 0  # snapshots handed to rerun
        self.styled: set[str] = set()  # buildings whose static styles this stream has logged
        self.errors = 0

    def run(self) -> None:
        try:
            self._run()
        except Exception:  # never let the dashboard take anything else down
            log.exception("dashboard sink %s stopped", self.name)

    def _run(self) -> None:
        raise NotImplementedError


class _FileWorker(_SinkWorker):
    def __init__(self, path: Path, blueprint: Any, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.path = path
        self.blueprint = blueprint

    def _run(self) -> None:
        rec = _new_recording(self.application_id, self.recording_id)
        # no footer: its per-chunk manifest would grow for the whole life of the agent
        rec.set_sinks(rr.FileSink(self.path, write_footer=False))
        if self.blueprint is not None:
            rec.send_blueprint(self.blueprint)
        while True:
            stopping = self.stop_event.wait(self.poll_s)
            batch = self.queue.take_all()
            if batch:
                _log_batch(rec, batch, self.styled)
                self.sent += len(batch)
            if stopping:
                break
        with contextlib.suppress(Exception):
            rec.flush(timeout_sec=1.0)
        rec.disconnect()


class _GrpcWorker(_SinkWorker):
    """Connects only when the viewer's port answers; reconnects after a lost connection."""

    retry_s = 1.0  # probe period while no viewer
    check_s = 1.0  # connection check period while connected

    def __init__(self, url: str, blueprint: Any, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.url = url
        self.host, self.port = viewer_address(url)
        self.blueprint = blueprint
        self.connected = False
        self.connections = 0  # successful connects, including reconnects
        # sent since the last good check: a viewer that died may not have them; resent on
        # the next connection (bounded like the queue)
        self.unconfirmed: deque[Snapshot] = deque(maxlen=self.queue_capacity)

    def _connect(self) -> Any | None:
        if not port_open(self.host, self.port):
            return None
        rec = _new_recording(self.application_id, self.recording_id)
        rec.set_sinks(rr.GrpcSink(self.url))
        self.styled = set()  # a new stream: a restarted viewer needs the styles again
        if self.blueprint is not None:
            rec.send_blueprint(self.blueprint)
        self.connections += 1
        return rec

    def _healthy(self, rec: Any) -> bool:
        if not port_open(self.host, self.port):
            return False
        try:
            rec.flush(timeout_sec=0.5)
        except Exception as exc:  # rerun raises a plain Exception/RuntimeError
            self.errors += 1
            text = str(exc).lower()
            return not ("severed" in text or "unable to connect" in text)
        return True

    def _run(self) -> None:
        rec: Any | None = None
        next_check = 0.0
        while not self.stop_event.is_set():
            now = time.monotonic()
            if rec is None:
                if now >= next_check:
                    rec = self._connect()
                    self.connected = rec is not None
                    next_check = now + (self.check_s if rec is not None else self.retry_s)
                if rec is None:
                    self.stop_event.wait(self.poll_s)
                    continue
            batch = self.queue.take_all()
            failed = False
            if batch:
                self.unconfirmed.extend(batch)
                try:
                    _log_batch(rec, batch, self.styled)
                    self.sent += len(batch)
                except Exception:  # treated as a lost connection: a fresh stream next time
                    log.exception("dashboard: logging to %s failed", self.url)
                    self.errors += 1
                    failed = True
            if failed or time.monotonic() >= next_check:
                if not failed and self._healthy(rec):
                    self.unconfirmed.clear()
                else:
                    log.info("dashboard: lost the viewer at %s; will reconnect", self.url)
                    self._drop(rec)
                    rec = None
                    self.connected = False
                    self.queue.put_back(list(self.unconfirmed))
                    self.unconfirmed.clear()
                next_check = time.monotonic() + (self.check_s if rec is not None
                                                 else self.retry_s)
            self.stop_event.wait(self.poll_s)
        if rec is not None:
            batch = self.queue.take_all()
            if batch:
                _log_batch(rec, batch, self.styled)
            with contextlib.suppress(Exception):
                rec.flush(timeout_sec=0.5)
            self._drop(rec)

    @staticmethod
    def _drop(rec: Any) -> None:
        # disconnect() can wait up to ~5 s for a final connection attempt: not on this thread
        threading.Thread(target=_quiet_disconnect, args=(rec,), daemon=True).start()


def _quiet_disconnect(rec: Any) -> None:
    with contextlib.suppress(Exception):
        rec.disconnect()


@dataclass(frozen=True)
class DashboardStats:
    queued: int
    dropped: int
    sent: int
    connected: bool
    connections: int


class DashboardStream:
    """Stream snapshots to an ``.rrd`` file and/or a viewer, never blocking.

    Edge agents log a :class:`BuildingSnapshot` per control tick; the console a
    :class:`CampusSnapshot` (the DR side) and may pass the campus blueprint, which is sent on
    every (re)connection.

    ``recording_id`` must be the same for every process of one campus run. ``grpc_url`` is the
    viewer's proxy url, e.g. ``rerun+http://127.0.0.1:9876/proxy``. ``capacity`` bounds each
    sink's queue (snapshots); the oldest are dropped beyond it.
    """

    def __init__(self, application_id: str = APPLICATION_ID, recording_id: str = "campus",
                 file_path: str | os.PathLike[str] | None = None, grpc_url: str | None = None,
                 *, capacity: int = 2048, blueprint: Any = None) -> None:
        self.application_id = application_id
        self.recording_id = recording_id
        common = {"application_id": application_id, "recording_id": recording_id,
                  "capacity": capacity}
        self._workers: list[_SinkWorker] = []
        if file_path is not None:
            self._workers.append(_FileWorker(Path(file_path), blueprint, name="dashboard-file",
                                             **common))
        self._grpc: _GrpcWorker | None = None
        if grpc_url is not None:
            self._grpc = _GrpcWorker(grpc_url, blueprint, name="dashboard-grpc", **common)
            self._workers.append(self._grpc)
        for worker in self._workers:
            worker.start()
        self._closed = False

    def log(self, snapshot: Snapshot) -> None:
        """Queue one snapshot for every sink; returns in microseconds, whatever the sinks do."""
        if self._closed:
            return
        for worker in self._workers:
            worker.queue.put(snapshot)

    def log_many(self, snapshots: Iterable[Snapshot]) -> None:
        for snapshot in snapshots:
            self.log(snapshot)

    @property
    def stats(self) -> DashboardStats:
        grpc = self._grpc
        return DashboardStats(
            queued=sum(len(w.queue) for w in self._workers),
            dropped=sum(w.queue.dropped for w in self._workers),
            sent=sum(w.sent for w in self._workers),
            connected=bool(grpc and grpc.connected), connections=grpc.connections if grpc else 0)

    def close(self, timeout: float = 1.5) -> None:
        """Flush what is queued and stop; waits at most ``timeout`` s (a stuck viewer
        connection is abandoned to its daemon thread)."""
        if self._closed:
            return
        self._closed = True
        for worker in self._workers:
            worker.stop_event.set()
        deadline = time.monotonic() + timeout
        for worker in self._workers:
            worker.join(max(0.0, deadline - time.monotonic()))

    def __enter__(self) -> DashboardStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
