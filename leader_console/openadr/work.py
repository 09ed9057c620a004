"""The VEN's work that does not depend on the OpenADR version: from a stored event to an answer.

Both VENs (2.0b, :mod:`leader_console.openadr.service`; 3, :mod:`leader_console.openadr.v3.service`)
store what they receive through :meth:`VenWork.received` / :meth:`VenWork.refused`; then, every
quarter second, for every stored event:

1. a cancellation becomes ``stop`` (or a revision) at once;
2. an event not yet previewed is previewed once the campus clock is known (``status`` shows it
   ``previewing`` until then, ``pending`` after);
3. the manager is told when it arrives and again before its deadline if still unanswered
   (:mod:`leader_console.openadr.notify`);
4. at its deadline (or on arrival, per the policy) the policy answers, or without a policy the
   VEN opts out, through the console's one decision path, and the manager is told;
5. the outbox sends what the VTN is owed while it is reachable.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import logging
import time
from collections import Counter
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

from edge_agent.config.campus import CampusConfig
from leader_console.campus.link import CampusLink, CampusView
from leader_console.decisions.decide import DecisionSettings
from leader_console.openadr.answer import answer, cancel
from leader_console.openadr.availability import telling
from leader_console.openadr.dashboard import VenDashboard
from leader_console.openadr.notify import Notifier, NotifySettings
from leader_console.openadr.plan import CampusTimeMap
from leader_console.openadr.policy import PolicyRules
from leader_console.openadr.policy import answer as policy_answer
from leader_console.openadr.preview import preview_event
from leader_console.openadr.signals import OadrEvent, SignalConfig
from leader_console.openadr.store import EventRow, Response, VenStore
from leader_console.simulation.simulate import Campus

if TYPE_CHECKING:
    from edge_agent.net.metrics import VenMetrics

log = logging.getLogger("leader_console.openadr.service")
METER_STALE_S = 10.0  # wall s: an older meter reading is not reported as the current load
WORK_PERIOD_S = 0.25
METRICS_PERIOD_S = 1.0  # wall s between two updates of the events' and the backlog's metrics


def meter_is_current(view: CampusView) -> float | None:
    """The campus main meter now [kW]: None while it is not heard, stale or incomplete (a sum
    missing buildings is not the campus load)."""
    meter = view.meter
    if meter is None or not meter.complete or time.time() - meter.wall_time_s > METER_STALE_S:
        return None
    return float(meter.power_kw)


class Connection:
    """Up/down state of the VTN link with exponential backoff; logs changes, not tries;
    ``on_contact(answered)`` hears every try (the metrics)."""

    def __init__(self, max_backoff_s: float,
                 on_contact: Callable[[bool], None] = lambda answered: None) -> None:
        self.on_contact = on_contact
        self.up: bool | None = None
        self.backoff_s = 1.0
        self.max_backoff_s = max_backoff_s
        self.failures = 0
        self.down_since = 0.0
        self.refusal: str | None = None

    def ok(self) -> None:
        self.on_contact(True)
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
        self.on_contact(False)
        if self.up is not False:
            self.down_since = time.time()
            log.warning("VTN %s (%s); retrying with backoff up to %g s",
                        "unreachable" if self.up is None else "lost", error, self.max_backoff_s)
        self.up = False
        self.failures += 1
        wait, self.backoff_s = self.backoff_s, min(self.backoff_s * 2, self.max_backoff_s)
        return wait


class Owed(Protocol):
    """What the VEN owes the VTN, sent while it is reachable (2.0b and 3 outboxes)."""

    async def send_answers(self) -> None: ...

    async def send_reports(self) -> None: ...


class VenWork:
    def __init__(self, args: argparse.Namespace, decisions: DecisionSettings,
                 config: CampusConfig, store: VenStore, link: CampusLink,
                 rules: PolicyRules | None, signals: SignalConfig, protocol: str) -> None:
        """``args``: the ``ven`` command's options; ``decisions``: how its answers are committed
        (always ``--yes``, never above the ceiling)."""
        self.args, self.config, self.store = args, config, store
        # the policy's buildings are left out of every plan the VEN commits, and the VTN is
        # told of every accepted exclusion (EiOpt availability)
        excluded = () if rules is None else rules.exclude
        self.decisions = dataclasses.replace(decisions, yes=True, override_ceiling=False,
                                             always_excluded=excluded,
                                             on_exclusions=telling(store.path, config))
        self.rules, self.signals = rules, signals
        self.campus = Campus.from_config(config).without(excluded)
        # x-loadControlCapacity's capacity: every building's rated power, n·P_rated
        self.capacity_kw = sum(b.max_power_kw for b in config.buildings)
        self.link = link  # the console's one subscription to the campus (states, meter)
        self.metrics: VenMetrics | None = None  # --metrics: set by the ven command
        self._metrics_at = 0.0
        self.connection = Connection(args.max_backoff, self._contact)
        self.deciding = asyncio.Lock()
        self.dashboard = VenDashboard(args.recording_id, args.rrd, args.viewer)
        settings: NotifySettings = getattr(args, "notify_settings", None) or NotifySettings()
        self.notifier = Notifier(settings, store, config.name, protocol)
        self.outbox: Owed | None = None  # the protocol's, set by the subclass

    # the campus ------------------------------------------------------------------------
    def note(self, text: str) -> None:
        """A text event on the dashboard at the campus time now (if the clock is known)."""
        clock = self.clock()
        self.dashboard.say(None if clock is None else clock.campus(time.time()), text)

    def clock(self) -> CampusTimeMap | None:
        """Unix time → campus time: the identity at real time (campus time is UTC, the one
        time law); on an accelerated test campus, through the leader's published clock."""
        with self.link.view.lock:
            leader = self.link.view.states.get(self.config.leader)
        if leader is None:
            return None
        if self.args.time_scale == 1.0:
            return CampusTimeMap(0.0, 0.0)
        return CampusTimeMap(leader.campus_time_s, leader.wall_time_s, self.args.time_scale)

    def wall_of(self) -> Callable[[float], float] | None:
        """Campus instant → unix time: the identity at real time; through the leader's
        clock on an accelerated campus (None until it is heard)."""
        if self.args.time_scale == 1.0:
            return float
        clock = self.clock()
        return None if clock is None else clock.wall

    # received --------------------------------------------------------------------------
    def received(self, event: OadrEvent, deadline_s: float, request_id: str | None = None,
                 source: dict[str, Any] | None = None) -> bool:
        """Store a new modification (False if it was already stored) and tell the manager."""
        status = "cancelled-pending" if event.status == "cancelled" else "pending"
        if not self.store.record_event(event.event_id, event.modification_number, event=event,
                                       request_id=request_id, status=status,
                                       deadline_s=deadline_s, source=source):
            return False
        log.info("received %s; response deadline in %.0f s", event.describe(),
                 deadline_s - time.time())
        self.note(f"received {event.describe()}")
        if status == "pending":
            self._notify_stored("arrived", event.event_id, event.modification_number)
        return True

    def refused(self, event_id: str, modification: int, reason: str,
                request_id: str | None = None, source: dict[str, Any] | None = None,
                answer: bool = True) -> None:
        """An event the VEN cannot honour: stored with the reason, answered optOut (unless
        the VTN asks no answer: ``answer`` False), told."""
        if not self.store.record_event(event_id, modification, event=None,
                                       request_id=request_id, status="refused",
                                       refused_reason=reason, source=source):
            return
        log.warning("event %s mod %d refused: %s", event_id, modification, reason)
        self.note(f"event {event_id} mod {modification} refused: {reason}")
        if answer:
            self.store.add_response(event_id, modification, "optOut", who="ven",
                                    automatic=True, reason=f"refused: {reason}")
        self._notify_stored("arrived", event_id, modification)

    def _notify_stored(self, kind: Any, event_id: str, modification: int,
                       said: Response | None = None) -> None:
        row = self.store.event(event_id, modification)
        if row is not None:
            self.notifier.notify(kind, row, said)

    # the loop --------------------------------------------------------------------------
    async def work_forever(self) -> None:
        while True:
            try:
                await self.work_once()
            except Exception:  # one bad event must not stop the VEN; it is logged
                log.exception("VEN step failed")
            await asyncio.sleep(WORK_PERIOD_S)

    async def work_once(self) -> None:
        rows = self.store.events()
        self.observe(rows)
        for row in rows:
            if row.status == "cancelled-pending":
                await self.decide(cancel, row)
            elif row.status == "pending" and self.store.response(
                    row.event_id, row.modification_number) is None:
                await self.attend(row)
        if self.connection.up and self.outbox is not None:
            await self.send_owed(self.outbox)

    def _contact(self, answered: bool) -> None:
        if self.metrics is not None:
            self.metrics.contact(answered, time.time())

    def observe(self, rows: list[EventRow]) -> None:
        """The events by status and what the VTN is owed, at most once a second."""
        now = time.time()
        if self.metrics is None or now - self._metrics_at < METRICS_PERIOD_S:
            return
        self._metrics_at = now
        self.metrics.events(Counter(row.display_status(now) for row in rows))
        self.metrics.owed(*self.store.owed())

    async def send_owed(self, outbox: Owed) -> None:
        """What the VTN is owed, while it is reachable: answers, then reports."""
        await outbox.send_answers()
        await outbox.send_reports()

    async def attend(self, row: EventRow) -> None:
        """A pending, unanswered event: preview it, remind the manager, answer at the
        deadline (or on arrival under an ``on-arrival`` policy)."""
        if row.preview is None:
            await self.prepare(row)
            row = self.store.event(row.event_id, row.modification_number) or row
        now = time.time()
        due = row.deadline_s is not None and now >= row.deadline_s
        test = row.event is not None and row.event.test_event
        if test and row.preview is not None:
            self.acknowledge_test(row)
            return
        self.remind(row, now)
        if row.preview is None and due:  # the campus was never heard: cannot commit
            self.store.add_response(row.event_id, row.modification_number, "optOut",
                                    who="ven", automatic=True,
                                    status="test" if test else "opted-out",
                                    reason="no preview by the deadline (no campus "
                                           "clock heard): opted out")
            self._notify_answered(row)
        elif row.preview is not None and (due or (
                self.rules is not None and self.rules.answer == "on-arrival")):
            await self.automatic(row, at_deadline=due)

    def acknowledge_test(self, row: EventRow) -> None:
        """A test event (the utility's communications test): previewed, then answered at once
        by the VEN as the campus could answer it (optIn if the preview is feasible, else
        optOut), and never committed: no decision, no plan; status ``test``."""
        assert row.preview is not None
        feasible = bool(row.preview.get("feasible", False))
        opt = "optIn" if feasible else "optOut"
        reason = (f"test event: acknowledged {opt} (the preview is "
                  f"{'feasible' if feasible else 'NOT feasible'}); nothing committed")
        self.store.add_response(row.event_id, row.modification_number, opt, who="ven",
                                automatic=True, status="test", reason=reason)
        log.info("event %s mod %d: %s", row.event_id, row.modification_number, reason)
        self.note(f"TEST event {row.event_id} mod {row.modification_number}: {reason}")
        self._notify_answered(row)

    def remind(self, row: EventRow, now: float) -> None:
        """Once, ``remind_before`` ahead of the deadline, unless it arrived already that close
        (its arrival notice said the deadline)."""
        before = self.notifier.settings.remind_before_s
        if row.deadline_s is None or not (row.deadline_s - before <= now < row.deadline_s):
            return
        if row.received_s >= row.deadline_s - before or self.store.notified(
                row.event_id, row.modification_number, "reminder"):
            return
        self.notifier.notify("reminder", row)

    def _notify_answered(self, row: EventRow) -> None:
        said = self.store.response(row.event_id, row.modification_number)
        self._notify_stored("answered", row.event_id, row.modification_number, said)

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
        self._notify_answered(row)

    async def decide(self, how: Callable[..., int], row: EventRow) -> int:
        """Run an answer through the console's decision path (blocking: in a thread)."""
        def in_thread() -> int:  # its own connection: SQLite transactions are per connection
            store = VenStore(self.store.path)
            try:
                return int(how(self.decisions, self.args.ramp, self.config, store, row))
            finally:
                store.close()
        async with self.deciding:
            return await asyncio.to_thread(in_thread)
