"""The openleadr client (OpenADR 2.0b VEN, simpleHttp pull) adapted to a human decision.

openleadr's own flow answers every ``oadrDistributeEvent`` with an ``oadrCreatedEvent`` as soon
as its ``on_event`` handler returns, and its polling job does not run while that handler
waits: a handler awaiting the manager's decision for minutes would stop the VEN from hearing
a modification, a cancellation or a report request meanwhile. OpenADR 2.0b does not need the
answer in the same exchange: in the pull model ``oadrCreatedEvent`` is a request of its own,
sent by the VEN whenever it has decided (before the event's response deadline). So this client

* hands every received event to the service (``on_events``) and sends nothing itself;
* sends ``oadrCreatedEvent`` later, when an answer is stored (:meth:`send_created_event`);
* keeps every queued report in the durable store instead of sending it once and forgetting
  it when the VTN is down (:meth:`_report_queue_worker`), sent by :meth:`send_report`;
* tells an unreachable VTN (``unreachable: …``) from one that refused a message
  (``refused: …``) in :attr:`last_error`, and logs neither per try (the service logs state
  changes).

It overrides openleadr 0.5's private ``_on_event``, ``_report_queue_worker`` and
``_perform_request``; the dependency is pinned below 0.6 for that reason.
"""

from __future__ import annotations

import asyncio
import logging
import warnings
from collections.abc import Awaitable, Callable
from datetime import datetime, timedelta
from http import HTTPStatus
from typing import Any

import aiohttp

# signxml and openleadr (XML signatures) warn that cryptography deprecates DSA; the
# VEN never uses DSA keys, and the warning would open every `leader-console ven` output
warnings.filterwarnings("ignore", message="DSA is deprecated")
from openleadr import OpenADRClient, enums, objects, utils  # noqa: E402
from openleadr.messaging import (  # noqa: E402
    parse_message,
    validate_xml_schema,
    validate_xml_signature,
)

from leader_console.openadr.store import EventRow, Response  # noqa: E402

log = logging.getLogger("leader_console.openadr.service")

EventsHandler = Callable[[list[dict[str, Any]], str | None], Awaitable[None]]
ReportHandler = Callable[[dict[str, Any]], None]


class CampusVenClient(OpenADRClient):  # type: ignore[misc]
    def __init__(self, *args: Any, on_events: EventsHandler, on_report: ReportHandler,
                 **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.on_events = on_events
        self.on_report = on_report
        self.last_error: str | None = None

    def offer_meter_report(self, campus: str, reading: Callable[[], list[Any]]) -> None:
        """``TELEMETRY_USAGE`` of the campus main meter (kW), sampled 1 s to 1 h as asked."""
        self.add_report(
            callback=reading, resource_id=campus, measurement="RealPower", unit="W", scale="k",
            report_name=enums.REPORT_NAME.TELEMETRY_USAGE,
            report_specifier_id=f"{campus}-meter", r_id=f"{campus}-meter-kw",
            report_duration=timedelta(hours=1),
            sampling_rate=objects.SamplingRate(min_period=timedelta(seconds=1),
                                               max_period=timedelta(hours=1), on_change=False))

    # received -------------------------------------------------------------------------
    async def _on_event(self, message: dict[str, Any]) -> None:
        await self.on_events(list(message.get("events") or []), message.get("request_id"))

    async def _report_queue_worker(self) -> None:
        try:
            while True:
                report = await self.pending_reports.get()
                intervals = [[i.dtstart.isoformat(), i.report_payload.r_id,
                              i.report_payload.value] for i in report.intervals or []]
                if intervals:
                    self.on_report({"report_request_id": report.report_request_id,
                                    "report_specifier_id": report.report_specifier_id,
                                    "report_name": report.report_name,
                                    "intervals": intervals})
        except asyncio.CancelledError:
            return

    # sent -----------------------------------------------------------------------------
    async def send_answer(self, row: EventRow | None, response: Response) -> bool:
        """The stored answer as ``oadrCreatedEvent`` (the outbox's call)."""
        return await self.send_created_event(row.request_id if row else None,
                                             response.event_id, response.modification_number,
                                             response.opt_type)

    async def send_created_event(self, request_id: str | None, event_id: str,
                                 modification_number: int, opt_type: str,
                                 response_code: int = 200) -> bool:
        """``oadrCreatedEvent`` for one event; True if the VTN answered OK."""
        request_id = request_id or utils.generate_id()
        answer = {"response_code": response_code,
                  "response_description": "OK" if response_code == 200 else "ERROR",
                  "request_id": request_id}
        message = self._create_message(
            "oadrCreatedEvent", ven_id=self.ven_id,
            response={"response_code": 200, "response_description": "OK",
                      "request_id": request_id},
            event_responses=[{**answer, "event_id": event_id,
                              "modification_number": modification_number,
                              "opt_type": opt_type}])
        kind, _ = await self._perform_request("EiEvent", message)
        return kind is not None and self.last_error is None

    async def send_report(self, stored: dict[str, Any]) -> bool:
        """``oadrUpdateReport`` of a stored report; True if the VTN answered OK."""
        intervals = [objects.ReportInterval(
            dtstart=datetime.fromisoformat(when),
            report_payload=objects.ReportPayload(r_id=r_id, value=value))
            for when, r_id, value in stored["intervals"]]
        report = objects.Report(report_request_id=stored["report_request_id"],
                                report_specifier_id=stored["report_specifier_id"],
                                report_name=stored["report_name"], intervals=intervals,
                                dtstart=min(i.dtstart for i in intervals))
        message = self._create_message("oadrUpdateReport", ven_id=self.ven_id,
                                       request_id=utils.generate_id(), reports=[report])
        kind, payload = await self._perform_request("EiReport", message)
        if kind is not None and "cancel_report" in payload:
            await self.cancel_report(payload["cancel_report"])
        return kind is not None and self.last_error is None

    async def _perform_request(self, service: str, message: Any
                               ) -> tuple[str | None, dict[str, Any]]:
        await self._ensure_client_session()
        url = f"{self.vtn_url}/{service}"
        try:
            async with self.client_session.post(url, data=message) as reply:
                content = await reply.read()
                if reply.status != HTTPStatus.OK:
                    self.last_error = f"refused: HTTP {reply.status} from {service}"
                    return None, {}
        except (aiohttp.ClientError, TimeoutError, OSError) as exc:
            self.last_error = f"unreachable: {type(exc).__name__}: {exc}"
            return None, {}
        if not content:
            self.last_error = f"refused: empty answer from {service}"
            return None, {}
        try:
            tree = validate_xml_schema(content)
            if self.vtn_fingerprint:
                validate_xml_signature(tree, cert_fingerprint=self.vtn_fingerprint)
            kind, payload = parse_message(content)
        except Exception as exc:  # lxml, signxml and openleadr raise their own types
            self.last_error = f"refused: invalid answer ({type(exc).__name__}: {exc})"
            log.debug("VTN answer to %s rejected: %s", service, self.last_error)
            return None, {}
        self.last_error = None
        code = (payload.get("response") or {}).get("response_code", 200)
        if code != 200:
            self.last_error = (f"refused: OpenADR {code} "
                               f"{payload['response'].get('response_description', '')}")
        return kind, payload
