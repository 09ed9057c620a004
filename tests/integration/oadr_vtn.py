"""A real openleadr VTN on loopback, run in a thread of the test process (its own asyncio loop).

The test plays the utility: it adds, modifies and cancels events, stops and restarts the
VTN (the same server object, so it keeps its state as a utility's VTN with a database would),
and reads what the VEN answered and reported.

openleadr 0.5's VTN reads report values as floats only and leaves EiOpt unimplemented (no
route, no handler): this VTN records ``TELEMETRY_STATUS`` reports (``oadrPayloadResourceStatus``)
before openleadr's report handler sees the rest, and serves EiOpt with openleadr's
``OptService`` whose handlers record each ``oadrCreateOpt``/``oadrCancelOpt`` and acknowledge
it, as a utility's VTN would.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime, timedelta
from functools import partial
from typing import Any

from aiohttp import web
from openleadr import OpenADRServer, objects, utils
from openleadr.service import OptService, handler

VEN_ID = "ven-campus"


class RecordingOpts(OptService):  # type: ignore[misc]
    """EiOpt: every opt (and cancellation) the VEN sends, acknowledged."""

    def __init__(self, vtn_id: str) -> None:
        super().__init__(vtn_id)
        self.received: list[tuple[float, str, dict[str, Any]]] = []  # wall, kind, payload

    @handler("oadrCreateOpt")  # type: ignore[misc]
    async def create_opt(self, payload: dict[str, Any]) -> tuple[str, dict[str, Any]]:
        self.received.append((time.time(), "create", payload))
        return "oadrCreatedOpt", {"opt_id": payload["opt_id"]}

    @handler("oadrCancelOpt")  # type: ignore[misc]
    async def cancel_opt(self, payload: dict[str, Any]) -> tuple[str, dict[str, Any]]:
        self.received.append((time.time(), "cancel", payload))
        return "oadrCanceledOpt", {"opt_id": payload["opt_id"]}


class TestVtn:
    __test__ = False  # a helper, not a test class

    def __init__(self, port: int, poll_s: float = 0.5, status_reports: bool = False) -> None:
        """``status_reports``: request the VEN's TELEMETRY_STATUS too (every second)."""
        self.port = port
        self.status_reports = status_reports
        self.url = f"http://127.0.0.1:{port}/OpenADR2/Simple/2.0b"
        self.answers: list[tuple[float, str, str, str]] = []  # wall, event id, mod, opt
        self.reports: list[tuple[float, float, float]] = []  # arrived, sample time, kW
        self.report_requests = 0
        self.cancelled: dict[str, str] = {}  # event id → the modification number cancelling it
        # TELEMETRY_STATUS: (arrived, r_id, online, manual override)
        self.statuses: list[tuple[float, str, bool, bool]] = []
        self.opts = RecordingOpts("UTILITY-VTN")
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self._thread.start()
        self.server: OpenADRServer = self.call(self._make, poll_s)
        self.running = False

    async def _make(self, poll_s: float) -> OpenADRServer:
        server = OpenADRServer(vtn_id="UTILITY-VTN", http_host="127.0.0.1", http_port=self.port,
                               requested_poll_freq=timedelta(seconds=poll_s),
                               show_fingerprint=False)
        server.add_handler("on_create_party_registration", self._register)
        server.add_handler("on_register_report", self._register_report)
        reports = server.services["report_service"]
        openleadr_update = reports.handlers["oadrUpdateReport"]

        async def update_report(payload: dict[str, Any]) -> Any:
            self._record_statuses(payload)
            others = [r for r in payload.get("reports") or []
                      if r.get("report_name") != "TELEMETRY_STATUS"]
            return await openleadr_update({**payload, "reports": others})
        reports.handlers["oadrUpdateReport"] = update_report
        server.app.add_routes([web.post(f"{server.http_path_prefix}/EiOpt", self.opts.handler)])
        return server

    def _record_statuses(self, payload: dict[str, Any]) -> None:
        for report in payload.get("reports") or []:
            if report.get("report_name") != "TELEMETRY_STATUS":
                continue
            for interval in report.get("intervals") or []:
                value = interval["report_payload"]
                status = value["payload_resource_status"]
                self.statuses.append((time.time(), value["r_id"], status["online"],
                                      status["manual_override"]))

    # the VTN's handlers --------------------------------------------------------------
    async def _register(self, registration_info: dict[str, Any]) -> tuple[str, str]:
        return VEN_ID, "reg-1"

    async def _register_report(self, ven_id: str, resource_id: str, measurement: str,
                               unit: str, scale: str, min_sampling_interval: timedelta,
                               max_sampling_interval: timedelta) -> Any:
        if measurement == "Status" and not self.status_reports:
            return None
        self.report_requests += 1
        return partial(self._report_values), timedelta(seconds=1)

    async def _report_values(self, values: list[tuple[datetime, float]]) -> None:
        for when, value in values:
            self.reports.append((time.time(), when.timestamp(), float(value)))

    def _answered(self, ven_id: str, event_id: str, opt_type: str) -> None:
        event = utils.find_by(self.server.events.get(VEN_ID, []), "event_descriptor.event_id",
                              event_id)
        if event is None:  # a confirmed cancellation is dropped from the VTN's queue first
            mod = self.cancelled.get(event_id, "?")
        else:
            mod = str(event.event_descriptor.modification_number)
        self.answers.append((time.time(), event_id, mod, opt_type))

    # what the test does -------------------------------------------------------------
    def call(self, coroutine: Callable[..., Any], *args: Any) -> Any:
        return asyncio.run_coroutine_threadsafe(coroutine(*args), self.loop).result(20)

    def start(self) -> None:
        self.call(self.server.run)
        self.running = True

    def stop(self) -> None:
        self.call(self.server.stop)
        self.running = False

    def close(self) -> None:
        if self.running:
            self.stop()
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(5)

    def add_event(self, event_id: str, signal_name: str, signal_type: str,
                  pieces: list[tuple[float, float, float]], test_event: bool = False,
                  **extra: Any) -> None:
        """``pieces``: (wall start, wall duration s, payload); ``test_event``: the
        descriptor's testEvent flag; ``extra``: openleadr's (``response_required``...)."""
        intervals = [objects.Interval(dtstart=datetime.fromtimestamp(a, UTC),
                                      duration=timedelta(seconds=d), signal_payload=p)
                     for a, d, p in pieces]

        async def add() -> None:
            self.server.add_event(ven_id=VEN_ID, signal_name=signal_name,
                                  signal_type=signal_type, intervals=intervals,
                                  event_id=event_id, callback=self._answered, **extra)
            if test_event:
                event = utils.find_by(self.server.events[VEN_ID], "event_descriptor.event_id",
                                      event_id)
                event.event_descriptor.test_event = True
        self.call(add)

    def modify_event(self, event_id: str, pieces: list[tuple[float, float, float]]) -> None:
        """The utility changes an event's intervals: a higher modification number."""
        async def modify() -> None:
            event = utils.find_by(self.server.events[VEN_ID], "event_descriptor.event_id",
                                  event_id)
            event.event_signals[0].intervals = [
                objects.Interval(dtstart=datetime.fromtimestamp(a, UTC),
                                 duration=timedelta(seconds=d), signal_payload=p, uid=k)
                for k, (a, d, p) in enumerate(pieces)]
            utils.increment_event_modification_number(event)
            self.server.event_callbacks[event_id] = (event, self._answered)
            self.server.events_updated[VEN_ID] = True
        self.call(modify)

    def cancel_event(self, event_id: str) -> None:
        async def cancel() -> None:
            self.server.cancel_event(VEN_ID, event_id)
            event = utils.find_by(self.server.events[VEN_ID], "event_descriptor.event_id",
                                  event_id)
            self.server.event_callbacks[event_id] = (event, self._answered)
            self.cancelled[event_id] = str(event.event_descriptor.modification_number)
        self.call(cancel)

    def status_of(self, r_id: str, since_wall: float = 0.0) -> tuple[bool, bool] | None:
        """The newest TELEMETRY_STATUS (online, manual override) of ``r_id`` that arrived
        after ``since_wall``."""
        for arrived, rid, online, override in reversed(self.statuses):
            if rid == r_id and arrived > since_wall:
                return online, override
        return None

    def answer_to(self, event_id: str, timeout_s: float = 30.0, mod: str | None = None) -> str:
        deadline = time.time() + timeout_s
        while time.time() < deadline:
            for _, eid, m, opt in self.answers:
                if eid == event_id and (mod is None or m == mod):
                    return opt
            time.sleep(0.05)
        raise AssertionError(f"no answer to {event_id} (mod {mod}) within {timeout_s} s; "
                             f"answers: {self.answers}")
