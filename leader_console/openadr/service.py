"""``leader-console ven``: the campus's OpenADR 2.0b VEN, a long-running service.

It registers with the utility's VTN (retrying with backoff until it can), offers a
``TELEMETRY_USAGE`` report of the campus main meter (read from the campus's Zenoh key
``dr/<campus>/meter/campus`` like ``status``) and a ``TELEMETRY_STATUS`` report of every
building (online, manual override: :mod:`leader_console.openadr.telemetry_status`), tells the
VTN which buildings are excluded (EiOpt: :mod:`leader_console.openadr.availability`), polls,
and for every event:

1. logs it durably in the VEN store (:mod:`leader_console.openadr.store`), or refuses it with the
   reason (a malformed or unsupported signal: answered ``optOut``, nothing started);
2. previews, waits for the manager or the policy, and tells the manager, as every VEN does
   (:mod:`leader_console.openadr.work`);
3. sends each stored answer as ``oadrCreatedEvent`` as soon as the VTN is reachable.

The plan lives in the leader: losing the VTN changes nothing on the campus; answers and
reports wait in the store and are sent when it returns (a report older than
``--report-max-age`` is marked unsent, with the reason).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import time
from datetime import UTC, datetime, timedelta
from typing import Any

from edge_agent.config.campus import CampusConfig
from leader_console.campus.link import CampusLink, CampusView
from leader_console.decisions.decide import DecisionSettings
from leader_console.openadr.availability import send_availability
from leader_console.openadr.client import CampusVenClient
from leader_console.openadr.outbox import Outbox
from leader_console.openadr.policy import PolicyRules
from leader_console.openadr.signals import (
    EventRefusedError,
    SignalConfig,
    parse_event,
    response_asked,
    response_deadline,
)
from leader_console.openadr.store import VenStore
from leader_console.openadr.telemetry_status import (
    BuildingStatus,
    building_status,
    stale_after_s,
)
from leader_console.openadr.work import Connection, VenWork, meter_is_current

__all__ = ["Connection", "VenService", "meter_reading"]
log = logging.getLogger("leader_console.openadr.service")


def meter_reading(view: CampusView) -> list[tuple[datetime, float]]:
    """The campus main meter now, for the report (none while it is not heard, or incomplete)."""
    power = meter_is_current(view)
    return [] if power is None else [(datetime.now(UTC), power)]


class VenService(VenWork):
    def __init__(self, args: argparse.Namespace, decisions: DecisionSettings,
                 config: CampusConfig, store: VenStore, link: CampusLink,
                 rules: PolicyRules | None, signals: SignalConfig) -> None:
        """``args``: the ``ven`` command's options (the VTN, its certificates, the timing)."""
        super().__init__(args, decisions, config, store, link, rules, signals, "2.0b")
        self.client = CampusVenClient(
            ven_name=args.ven_name, vtn_url=args.vtn_url, ven_id=args.ven_id, cert=args.cert,
            key=args.key, ca_file=args.vtn_ca, vtn_fingerprint=args.vtn_fingerprint,
            show_fingerprint=args.cert is not None, disable_signature=args.cert is None,
            on_events=self.on_events, on_report=self.on_report)
        self.outbox = Outbox(store, self.client, self.note, args.report_max_age)
        self.client.offer_meter_report(config.name, lambda: meter_reading(self.link.view))
        self.status_stale_s = stale_after_s(config.control.step, args.time_scale)
        self.client.offer_status_report(config.name, config.ids, self.building_status)

    def building_status(self, building: str) -> BuildingStatus:
        """``TELEMETRY_STATUS`` of one building, from its newest published state."""
        return building_status(self.link.view, building, self.status_stale_s)

    # received --------------------------------------------------------------------------
    async def on_events(self, events: list[dict[str, Any]], request_id: str | None) -> None:
        for raw in events:
            descriptor = raw.get("event_descriptor") or {}
            event_id = str(descriptor.get("event_id", "?"))
            modification = int(descriptor.get("modification_number", 0) or 0)
            try:
                event = parse_event(raw, self.signals, self.capacity_kw)
            except EventRefusedError as exc:
                self.refused(event_id, modification, str(exc), request_id,
                             answer=response_asked(raw))
                continue
            deadline = response_deadline(event, time.time(), self.args.respond_before)
            self.received(event, deadline, request_id)

    def on_report(self, report: dict[str, Any]) -> None:
        self.store.add_report(str(report["report_request_id"]), report)

    async def send_owed(self, outbox: Any) -> None:
        """Answers, reports, then the availability of excluded buildings (EiOpt)."""
        await super().send_owed(outbox)
        await send_availability(self.store, self.client, self.wall_of(), self.note)

    # the loop --------------------------------------------------------------------------
    async def run(self) -> None:
        await self.register()
        tasks = [asyncio.create_task(self.poll_forever()),
                 asyncio.create_task(self.work_forever())]
        try:
            await asyncio.gather(*tasks)
        finally:
            for task in tasks:
                task.cancel()

    async def register(self) -> None:
        client = self.client
        client.loop = asyncio.get_running_loop()
        client.scheduler.start()  # openleadr schedules the VTN's report requests on it
        while True:
            await client.query_registration()
            if client.last_error is None:
                await client.create_party_registration(ven_id=client.ven_id)
            if client.registration_id:
                break
            await asyncio.sleep(self.connection.failed(client.last_error))
        self.connection.ok()
        log.info("registered with %s as %s (ven id %s), polling every %s", client.vtn_url,
                 client.ven_name, client.ven_id, client.poll_frequency)
        await client.register_reports(client.reports)
        client.report_queue_task = client.loop.create_task(client._report_queue_worker())
        await client.sync_events()

    async def poll_forever(self) -> None:
        while True:
            try:
                await self.client._poll()
            except Exception:  # a message openleadr cannot handle must not stop the VEN
                log.exception("poll failed")
            if self.client.last_error is not None and \
                    self.client.last_error.startswith("unreachable"):
                if self.connection.up:
                    self.note("VTN lost; answers and reports wait in the store")
                await asyncio.sleep(self.connection.failed(self.client.last_error))
                continue
            if self.connection.up is False:
                self.note("VTN reachable again")
            self.connection.ok()
            self.connection.refused(self.client.last_error)
            period = self.client.poll_frequency or timedelta(seconds=10)
            await asyncio.sleep(period.total_seconds())

    async def close(self) -> None:
        """Close openleadr's scheduler and session; let queued notices finish."""
        await self.notifier.drain()
        if self.client.scheduler.running:
            self.client.scheduler.shutdown(wait=False)
        if self.client.client_session is not None:
            await self.client.client_session.close()
