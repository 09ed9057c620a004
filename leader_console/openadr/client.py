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
  it when the VTN is down (:meth:`_report_queue_worker`), sent by :meth:`send_report`
  (``TELEMETRY_STATUS`` in its own payload: :mod:`leader_console.openadr.telemetry_status`);
* sends the availability opts of excluded buildings (:meth:`send_create_opt`,
  :meth:`send_cancel_opt`: :mod:`leader_console.openadr.availability`);
* tells an unreachable VTN (``unreachable: …``) from one that refused a message
  (``refused: …``) in :attr:`last_error`, and logs neither per try (the service logs state
  changes).

It overrides openleadr 0.5's private ``_on_event``, ``_report_queue_worker`` and
``_perform_request``; the dependency is pinned below 0.6 for that reason. It also corrects
openleadr 0.5.36's ``create_report``, which gives every report request of one
``oadrCreateReport`` one shared list of r_ids: with two reports offered (usage and status)
each request would name the other's data points too, and log an error for each, every sample
(:meth:`update_report` keeps a request's own).
"""

from __future__ import annotations

import asyncio
import logging
import warnings
from collections.abc import Awaitable, Callable
from dataclasses import asdict
from datetime import UTC, datetime, timedelta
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
from leader_console.openadr.telemetry_status import (  # noqa: E402
    STATUS_TEMPLATE_NAME,
    BuildingStatus,
    is_status,
    register_template,
    status_r_id,
)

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

    def offer_status_report(self, campus: str, buildings: list[str],
                            status_of: Callable[[str], BuildingStatus]) -> None:
        """``TELEMETRY_STATUS``: one resource per building (online, manual override)."""
        register_template()
        for building in buildings:
            def reading(building: str = building) -> list[tuple[datetime, dict[str, bool]]]:
                return [(datetime.now(UTC), status_of(building).as_payload())]
            self.add_report(
                callback=reading, resource_id=building,
                report_name=enums.REPORT_NAME.TELEMETRY_STATUS,
                report_type=enums.REPORT_TYPE.X_RESOURCE_STATUS,
                report_specifier_id=f"{campus}-status", r_id=status_r_id(campus, building),
                report_duration=timedelta(hours=1),
                sampling_rate=objects.SamplingRate(min_period=timedelta(seconds=1),
                                                   max_period=timedelta(hours=1),
                                                   on_change=False))

    # received -------------------------------------------------------------------------
    async def update_report(self, report_request_id: str) -> None:
        """openleadr's, on the r_ids of this request's own report only."""
        request = utils.find_by(self.report_requests, "report_request_id", report_request_id)
        if request is not None:
            report = utils.find_by(self.reports, "report_specifier_id",
                                   request["report_specifier_id"])
            own = {d.r_id for d in report.report_descriptions} if report else set()
            request["r_ids"] = [r_id for r_id in request["r_ids"] if r_id in own]
        await super().update_report(report_request_id)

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
        if stored["intervals"] and all(is_status(value) for _, _, value in stored["intervals"]):
            message = self._status_message(stored)
            kind, payload = await self._perform_request("EiReport", message)
            return kind is not None and self.last_error is None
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

    def _status_message(self, stored: dict[str, Any]) -> Any:
        """The ``TELEMETRY_STATUS`` report as ``oadrPayloadResourceStatus`` payloads."""
        intervals = [{"dtstart": datetime.fromisoformat(when), "r_id": r_id, **value}
                     for when, r_id, value in stored["intervals"]]
        return self._create_message(
            STATUS_TEMPLATE_NAME.removesuffix(".xml"), ven_id=self.ven_id,
            request_id=utils.generate_id(), report_id=utils.generate_id(),
            report_request_id=stored["report_request_id"],
            report_specifier_id=stored["report_specifier_id"], intervals=intervals,
            dtstart=min(i["dtstart"] for i in intervals), created=datetime.now(UTC))

    async def send_create_opt(self, opt_id: str, resource_id: str, start_s: float,
                              duration_s: float) -> bool:
        """``oadrCreateOpt``: ``resource_id`` is not available over the interval (optOut,
        notParticipating); True if the VTN answered OK."""
        opt = objects.Opt(
            opt_type=enums.OPT.OPT_OUT, opt_reason=enums.OPT_REASON.NOT_PARTICIPATING,
            opt_id=opt_id, created_date_time=datetime.now(UTC),
            targets=[objects.Target(resource_id=resource_id)],
            vavailability=objects.Vavailability(components=[objects.VavailabilityComponent(
                dtstart=datetime.fromtimestamp(start_s, UTC),
                duration=timedelta(seconds=round(duration_s)))]))
        message = self._create_message("oadrCreateOpt", ven_id=self.ven_id,
                                       request_id=utils.generate_id(), **asdict(opt))
        kind, _ = await self._perform_request("EiOpt", message)
        return kind is not None and self.last_error is None

    async def send_cancel_opt(self, opt_id: str) -> bool:
        """``oadrCancelOpt`` of an opt sent before; True if the VTN answered OK."""
        message = self._create_message("oadrCancelOpt", ven_id=self.ven_id, opt_id=opt_id,
                                       request_id=utils.generate_id())
        kind, _ = await self._perform_request("EiOpt", message)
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
