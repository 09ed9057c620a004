"""``leader-console ven --openadr 3``: the campus's OpenADR 3 VEN, a long-running service.

It obtains an OAuth2 token (client credentials, refreshed, :mod:`.auth`), reads the programs it
is enrolled in and their events (polling every ``--poll-interval``, and at once when the VTN's
webhook notification says something changed, :mod:`.webhook`), and for every event:

1. stores each new version of it (the VEN numbers the modifications: 3.x events are updated
   in place), or refuses it with the reason (:mod:`.events`); one the VTN deleted before its
   end is cancelled;
2. previews, waits for the manager or the policy and tells the manager, as every VEN does
   (:mod:`leader_console.openadr.work`);
3. answers with a report on the event, and makes the reports its descriptors ask for from the
   campus meter (:mod:`.reports`); both wait in the store while the VTN is unreachable.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import secrets
import ssl
import time
from typing import Any
from urllib.parse import urlparse

from edge_agent.config.campus import CampusConfig
from leader_console.campus.link import CampusLink
from leader_console.decisions.decide import DecisionSettings
from leader_console.openadr.outbox import Outbox
from leader_console.openadr.policy import PolicyRules
from leader_console.openadr.preview import campus_baseline
from leader_console.openadr.signals import EventRefusedError, SignalConfig, response_deadline
from leader_console.openadr.store import EventRow, VenStore
from leader_console.openadr.v3 import events as v3events
from leader_console.openadr.v3.auth import TokenSource
from leader_console.openadr.v3.client import V3Client
from leader_console.openadr.v3.models import (
    Notification,
    ObjectOperation,
    Program,
    SubscriptionRequest,
)
from leader_console.openadr.v3.reports import DueReport, due_reports, meter_report
from leader_console.openadr.v3.samples import MeterSamples
from leader_console.openadr.v3.webhook import Webhook
from leader_console.openadr.work import VenWork

log = logging.getLogger("leader_console.openadr.service")
REPORT_GRACE_S = 1.0  # wall s after an interval's end before its report is made
DONE = ("refused", "cancelled", "cancelled-pending", "superseded")


class V3VenService(VenWork):
    def __init__(self, args: argparse.Namespace, decisions: DecisionSettings,
                 config: CampusConfig, store: VenStore, link: CampusLink,
                 rules: PolicyRules | None, signals: SignalConfig, client_secret: str,
                 ssl_context: ssl.SSLContext | None = None) -> None:
        super().__init__(args, decisions, config, store, link, rules, signals, "3")
        self.client_name = args.ven_name or config.name
        self.tokens = TokenSource(args.vtn_url, args.client_id, client_secret, args.token_url,
                                  args.scope)
        self.client = V3Client(args.vtn_url, self.tokens, self.client_name, config.name,
                               ssl_context)
        self.outbox = Outbox(store, self.client, self.note, args.report_max_age)
        self.samples = MeterSamples()
        link.on_meter(self.samples.add)
        self.wake = asyncio.Event()
        self.webhook: Webhook | None = None
        self.subscriptions: dict[str, str] = {}  # program id → subscription id
        self.made: set[str] = set()  # reports already stored
        self.said: set[str] = set()  # what was logged once
        if args.webhook_listen:
            host, _, port = args.webhook_listen.rpartition(":")
            self.webhook = Webhook(host, int(port), urlparse(args.webhook_url).path,
                                   secrets.token_urlsafe(24), self.notified)

    # the loop --------------------------------------------------------------------------
    async def run(self) -> None:
        if self.webhook is not None:
            await self.webhook.start()
        tasks = [asyncio.create_task(self.poll_forever()),
                 asyncio.create_task(self.work_forever()),
                 asyncio.create_task(self.report_forever())]
        try:
            await asyncio.gather(*tasks)
        finally:
            for task in tasks:
                task.cancel()

    def notified(self, notification: Notification) -> None:
        log.info("VTN notification: %s %s", notification.object_type, notification.operation)
        self.wake.set()

    async def poll_forever(self) -> None:
        while True:
            self.wake.clear()  # a notification during the poll brings the next one forward
            try:
                await self.poll_once()
            except Exception:  # an answer we cannot handle must not stop the VEN
                log.exception("poll failed")
            error = self.client.last_error
            if error is not None and error.startswith("unreachable"):
                if self.connection.up:
                    self.note("VTN lost; answers and reports wait in the store")
                await asyncio.sleep(self.connection.failed(error))
                continue
            if self.connection.up is False:
                self.note("VTN reachable again")
            self.connection.ok()
            self.connection.refused(error)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.wake.wait(), self.args.poll_interval)

    async def poll_once(self) -> None:
        raw_programs = await self.client.programs()
        if raw_programs is None:
            return
        programs = self.enrolled(raw_programs)
        for raw, program in programs:
            if self.webhook is not None and program.id not in self.subscriptions:
                await self.subscribe(program)
            raw_events = await self.client.events(program.id)
            if raw_events is None:
                return
            self.take(raw, program, raw_events)

    def enrolled(self, raw_programs: list[dict[str, Any]]) -> list[tuple[dict[str, Any],
                                                                         Program]]:
        """The programs to follow: those named by ``--program`` (all the VTN shows if none)."""
        chosen = []
        for raw in raw_programs:
            try:
                program = Program.model_validate(raw)
            except ValueError:
                self.once(f"program {raw.get('id')!r}", "a program the VEN cannot read: "
                          f"{str(raw)[:200]}")
                continue
            if not self.args.program or program.program_name in self.args.program:
                chosen.append((raw, program))
        missing = set(self.args.program or ()) - {p.program_name for _, p in chosen}
        if missing:
            self.once(f"missing {sorted(missing)}", f"the VTN shows no program "
                      f"{', '.join(sorted(missing))} to this VEN")
        return chosen

    async def subscribe(self, program: Program) -> None:
        assert self.webhook is not None
        body = SubscriptionRequest(client_name=self.client_name, program_id=program.id,
                                   object_operations=[ObjectOperation(
                                       objects=["EVENT", "PROGRAM"],
                                       operations=["CREATE", "UPDATE", "DELETE"],
                                       callback_url=self.args.webhook_url,
                                       bearer_token=self.webhook.bearer)]).body()
        made = await self.client.subscribe(body)
        error = self.client.last_error or ""
        if made is None and error.startswith("refused"):  # not offered: poll, never ask again
            self.once(f"subscription {program.id}", f"no webhook subscription to program "
                      f"{program.program_name} ({error}): polling only")
            self.subscriptions[program.id] = ""
            self.client.last_error = None
            return
        if made is None:
            return  # unreachable: the poll fails too, and the next one asks again
        self.subscriptions[program.id] = made
        log.info("subscribed to the events of program %s (subscription %s)",
                 program.program_name, made)

    def once(self, key: str, text: str) -> None:
        if key not in self.said:
            self.said.add(key)
            log.warning("%s", text)

    # received --------------------------------------------------------------------------
    def take(self, raw_program: dict[str, Any], program: Program,
             raw_events: list[dict[str, Any]]) -> None:
        now = time.time()
        seen = set()
        for raw in raw_events:
            seen.add(str(raw.get("id")))
            self.take_one(raw_program, program, raw, now)
        for row in self.store.events():  # deleted by the VTN before their end: cancelled
            if row.event_id in seen or row.status in DONE or row.event is None or \
                    (row.source or {}).get("program", {}).get("id") != program.id or \
                    row.event.end_s <= now:
                continue
            self.received(v3events.cancelled(row.event, row.modification_number + 1),
                          now, source=row.source)

    def take_one(self, raw_program: dict[str, Any], program: Program, raw: dict[str, Any],
                 now: float) -> None:
        event_id = str(raw.get("id") or "?")
        latest = self.store.event(event_id)
        if latest is not None and latest.source is not None and \
                v3events.content(latest.source.get("event") or {}) == v3events.content(raw):
            return  # read again, unchanged
        if latest is not None and latest.status in ("cancelled", "cancelled-pending"):
            return
        source = {"event": raw, "program": raw_program}
        modification = 0 if latest is None else latest.modification_number + 1
        if v3events.is_cancellation(raw):
            if latest is not None and latest.event is not None:
                self.received(v3events.cancelled(latest.event, modification), now,
                              source=source)
            return
        first = self.store.event(event_id, 0)
        try:
            event = v3events.parse_event(raw, program.event_descriptors(),
                                         program.program_name, self.signals, modification,
                                         now if first is None else first.received_s, now)
        except EventRefusedError as exc:
            self.refused(event_id, modification, str(exc), source=source)
            return
        if latest is None and event.end_s <= now:
            return  # over before we saw it: inactive (User Guide 7.3)
        self.received(event, response_deadline(event, now, self.args.respond_before),
                      source=source)

    # reports ---------------------------------------------------------------------------
    async def report_forever(self) -> None:
        while True:
            try:
                self.make_reports(time.time())
            except Exception:  # one bad report must not stop the VEN; it is logged
                log.exception("making reports failed")
            await asyncio.sleep(0.5)

    def make_reports(self, now: float) -> None:
        clock = self.clock()
        mean = None if clock is None else campus_baseline(self.config, clock)
        for row in self.store.events():
            if row.event is None or row.source is None or row.status in DONE:
                continue
            due, refused = due_reports(row, row.event)
            if refused:
                self.once(f"reports {row.event_id}", f"event {row.event_id} asks for reports "
                          f"this VEN does not offer: {', '.join(sorted(set(refused)))}")
            for report in due:
                if report.key in self.made or now < report.due_s + REPORT_GRACE_S:
                    continue
                self.made.add(report.key)
                if now - report.due_s <= self.args.report_max_age:
                    self.make_report(report, row, mean)

    def make_report(self, report: DueReport, row: EventRow, mean: Any) -> None:
        def baseline(start_s: float, end_s: float) -> float | None:
            return None if mean is None else float(mean(start_s, end_s, "setpoint"))
        opted_in = self.store.accepted(row.event_id) is not None
        body = meter_report(report, row, self.samples, baseline, opted_in, self.client_name,
                            self.config.name)
        if self.store.add_report_once(report.key, {"body": body}):
            log.info("report %s made", report.key)

    async def close(self) -> None:
        """Drop the subscriptions (best effort), stop the webhook, let notices finish."""
        for made in (s for s in self.subscriptions.values() if s):
            await self.client.unsubscribe(made)
        if self.webhook is not None:
            await self.webhook.stop()
        await self.notifier.drain()
        await self.client.close()
