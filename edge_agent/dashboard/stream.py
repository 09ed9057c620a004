"""The non-blocking stream an edge agent (or the console) logs dashboard snapshots into.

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
import os
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import rerun as rr  # imported here, not first in a worker thread (imports hold the GIL)

from edge_agent.dashboard.schema import (
    APPLICATION_ID,
    Snapshot,
    log_styles,
    scalar_columns,
    send_scalar_columns,
    send_text_events,
)
from edge_agent.net.session import port_open

log = logging.getLogger(__name__)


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
    send_scalar_columns(rec, scalar_columns(snapshots))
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
