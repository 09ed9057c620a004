"""``leader-console ven``: the campus's OpenADR 2.0b VEN, a long-running service.

It registers with the utility's VTN (retrying with backoff until it can), offers a
``TELEMETRY_USAGE`` report of the campus main meter (read from the campus's Zenoh key
``dr/<campus>/meter/campus`` like ``status``), polls, and for every event:

1. logs it durably in the VEN store (:mod:`leader_console.openadr.store`), or refuses it with the
   reason (a malformed or unsupported signal: answered ``optOut``, nothing started);
2. previews the plan it would make (the same preview as ``plan``) and keeps it for
   ``status`` and ``respond``: the event is ``pending``;
3. waits for the manager (``leader-console respond``), or lets the policy answer on arrival
   or at the response deadline (:mod:`leader_console.openadr.policy`); without a policy, an
   unanswered event is opted out at its deadline;
4. sends each stored answer as ``oadrCreatedEvent`` as soon as the VTN is reachable.

A cancellation becomes ``stop`` (or a revision, if other events still run) at once. The plan
lives in the leader: losing the VTN changes nothing on the campus; answers and reports wait
in the store and are sent when it returns (a report older than ``--report-max-age`` is
marked unsent, with the reason).
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import logging
import time
from datetime import UTC, datetime, timedelta
from typing import Any

from edge_agent.config.campus import CampusConfig
from leader_console.campus.link import CampusLink, CampusView
from leader_console.decisions.decide import DecisionSettings
from leader_console.openadr.answer import answer, cancel
from leader_console.openadr.client import CampusVenClient
from leader_console.openadr.dashboard import VenDashboard
from leader_console.openadr.outbox import Outbox
from leader_console.openadr.plan import CampusTimeMap
from leader_console.openadr.policy import PolicyRules
from leader_console.openadr.policy import answer as policy_answer
from leader_console.openadr.preview import preview_event
from leader_console.openadr.signals import (
    EventRefusedError,
    SignalConfig,
    parse_event,
    response_deadline,
)
from leader_console.openadr.store import EventRow, VenStore
from leader_console.simulation.simulate import Campus

log = logging.getLogger("leader_console.openadr.service")
METER_STALE_S = 10.0  # wall s: an older meter reading is not reported as the current load


def meter_reading(view: CampusView) -> list[tuple[datetime, float]]:
    """The campus main meter now, for the report (none while it is not heard, or incomplete)."""
    meter = view.meter
    if meter is None or not meter.complete or time.time() - meter.wall_time_s > METER_STALE_S:
        return []  # a sum missing buildings is not the campus load
    return [(datetime.now(UTC), float(meter.power_kw))]


class Connection:
    """Up/down state of the VTN link with exponential backoff; logs changes, not tries."""

    def __init__(self, max_backoff_s: float) -> None:
        self.up: bool | None = None
        self.backoff_s = 1.0
        self.max_backoff_s = max_backoff_s
        self.failures = 0
        self.down_since = 0.0
        self.refusal: str | None = None

    def ok(self) -> None:
        if self.up is False:
            log.warning("VTN reachable again after %.0f s (%d failed tries)",
                        time.time() - self.down_since, self.failures)
        elif self.up is None:
            log.info("VTN reachable")
        self.up, self.backoff_s, self.failures = True, 1.0, 0

    def refused(self, error: str | None) -> None:
        """A VTN that answers but refuses our polls: logged when that starts and stops."""
        if error != self.refusal:
            if error is not None:
                log.warning("VTN refuses our polls: %s", error)
            elif self.refusal is not None:
                log.warning("VTN accepts our polls again")
            self.refusal = error

    def failed(self, error: str | None) -> float:
        """Seconds to wait before the next try."""
        if self.up is not False:
            self.down_since = time.time()
            log.warning("VTN %s (%s); retrying with backoff up to %g s",
                        "unreachable" if self.up is None else "lost", error, self.max_backoff_s)
        self.up = False
        self.failures += 1
        wait, self.backoff_s = self.backoff_s, min(self.backoff_s * 2, self.max_backoff_s)
        return wait


class VenService:
    def __init__(self, args: argparse.Namespace, decisions: DecisionSettings,
                 config: CampusConfig, store: VenStore, link: CampusLink,
                 rules: PolicyRules | None, signals: SignalConfig) -> None:
        """``args``: the ``ven`` command's options (the VTN, its certificates, the timing);
        ``decisions``: how its answers are committed (always ``--yes``, never above the
        ceiling)."""
        self.args, self.config, self.store = args, config, store
        self.decisions = dataclasses.replace(decisions, yes=True, override_ceiling=False)
        self.rules, self.signals = rules, signals
        self.campus = Campus.from_config(config)
        self.link = link  # the console's one subscription to the campus (states, meter)
        self.connection = Connection(args.max_backoff)
        self.deciding = asyncio.Lock()
        self.dashboard = VenDashboard(args.recording_id, args.rrd, args.viewer)
        self.client = CampusVenClient(
            ven_name=args.ven_name, vtn_url=args.vtn_url, ven_id=args.ven_id, cert=args.cert,
            key=args.key, ca_file=args.vtn_ca, vtn_fingerprint=args.vtn_fingerprint,
            show_fingerprint=args.cert is not None, disable_signature=args.cert is None,
            on_events=self.on_events, on_report=self.on_report)
        self.outbox = Outbox(store, self.client, self.note, args.report_max_age)
        self.client.offer_meter_report(config.name, lambda: meter_reading(self.link.view))

    # the campus ------------------------------------------------------------------------
    def note(self, text: str) -> None:
        """A text event on the dashboard at the campus time now (if the clock is known)."""
        clock = self.clock()
        self.dashboard.say(None if clock is None else clock.campus(time.time()), text)

    def clock(self) -> CampusTimeMap | None:
        with self.link.view.lock:
            leader = self.link.view.states.get(self.config.leader)
        if leader is None:
            return None
        return CampusTimeMap(leader.campus_time_s, leader.wall_time_s, self.args.time_scale)

    # received --------------------------------------------------------------------------
    async def on_events(self, events: list[dict[str, Any]], request_id: str | None) -> None:
        for raw in events:
            descriptor = raw.get("event_descriptor") or {}
            event_id = str(descriptor.get("event_id", "?"))
            modification = int(descriptor.get("modification_number", 0) or 0)
            try:
                event = parse_event(raw, self.signals)
            except EventRefusedError as exc:
                if self.store.record_event(event_id, modification, event=None,
                                           request_id=request_id, status="refused",
                                           refused_reason=str(exc)):
                    log.warning("event %s mod %d refused: %s", event_id, modification, exc)
                    self.note(f"event {event_id} mod {modification} refused: {exc}")
                    self.store.add_response(event_id, modification, "optOut", who="ven",
                                            automatic=True, reason=f"refused: {exc}")
                continue
            deadline = response_deadline(event, time.time(), self.args.respond_before)
            if not self.store.record_event(event_id, modification, event=event,
                                           request_id=request_id,
                                           status="cancelled-pending" if event.status ==
                                           "cancelled" else "pending", deadline_s=deadline):
                continue
            log.info("received %s; response deadline in %.0f s", event.describe(),
                     deadline - time.time())
            self.note(f"received {event.describe()}")

    def on_report(self, report: dict[str, Any]) -> None:
        self.store.add_report(str(report["report_request_id"]), report)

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

    async def work_forever(self) -> None:
        while True:
            try:
                await self.work_once()
            except Exception:  # one bad event must not stop the VEN; it is logged
                log.exception("VEN step failed")
            await asyncio.sleep(0.25)

    async def work_once(self) -> None:
        for row in self.store.events():
            if row.status == "cancelled-pending":
                await self.decide(cancel, row)
            elif row.status == "pending" and self.store.response(
                    row.event_id, row.modification_number) is None:
                if row.preview is None:
                    await self.prepare(row)
                    row = self.store.event(row.event_id, row.modification_number) or row
                due = row.deadline_s is not None and time.time() >= row.deadline_s
                if row.preview is None and due:  # the campus was never heard: cannot commit
                    self.store.add_response(row.event_id, row.modification_number, "optOut",
                                            who="ven", automatic=True, status="opted-out",
                                            reason="no preview by the deadline (no campus "
                                                   "clock heard): opted out")
                elif row.preview is not None and (due or (
                        self.rules is not None and self.rules.answer == "on-arrival")):
                    await self.automatic(row, at_deadline=due)
        if self.connection.up:
            await self.outbox.send_answers()
            await self.outbox.send_reports()

    # deciding --------------------------------------------------------------------------
    async def prepare(self, row: EventRow) -> None:
        """Map the event to campus time and preview the plan it would make (in a thread)."""
        clock = self.clock()
        if clock is None or row.event is None:
            return
        said = await asyncio.to_thread(preview_event, self.decisions, self.args.ramp,
                                       self.config, self.campus, self.store.path, row, clock)
        log.info("%s: `leader-console respond %s --opt-in|--opt-out`", said, row.event_id)
        self.note(said)

    async def automatic(self, row: EventRow, at_deadline: bool) -> None:
        assert row.preview is not None
        peak, ceiling = float(row.preview["peak_kw"]), float(row.preview["ceiling_kw"])
        said = policy_answer(self.rules, peak, ceiling, at_deadline)
        commit = None
        if said.commit_kw is not None:  # the policy's cap is on the plan; this event's share
            commit = max(0.0, said.commit_kw - (peak - float(row.preview["event_peak_kw"])))
        who = "policy" if self.rules is not None else "ven"
        log.warning("event %s mod %d: %s answers %s (%s)", row.event_id,
                    row.modification_number, who, "optIn" if said.opt_in else "optOut",
                    said.reason)

        def run(settings: DecisionSettings, ramp_s: float, config: CampusConfig,
                store: VenStore, row: EventRow) -> int:
            return answer(settings, ramp_s, config, store, row, said.opt_in, commit, who, True,
                          said.reason)
        code = await self.decide(run, row)
        if code != 0:  # answered all the same, or the deadline would fire again and again
            self.store.add_response(
                row.event_id, row.modification_number, "optOut", who=who, automatic=True,
                status="opted-out", reason=f"{said.reason}; " + (
                    f"the commit failed (exit {code}): opted out" if said.opt_in else
                    f"the plan could not be changed (exit {code}): it runs as before"))

    async def decide(self, how: Any, row: EventRow) -> int:
        """Run an answer through the console's decision path (blocking: in a thread)."""
        def in_thread() -> int:  # its own connection: SQLite transactions are per connection
            store = VenStore(self.store.path)
            try:
                return int(how(self.decisions, self.args.ramp, self.config, store, row))
            finally:
                store.close()
        async with self.deciding:
            return await asyncio.to_thread(in_thread)
