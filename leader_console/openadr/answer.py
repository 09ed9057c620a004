"""Answering an OpenADR event: the manager's ``respond``, the policy's and the VEN's answers.

Every opt-in (and every change an answer makes to what runs) goes through the console's one
decision path, :func:`leader_console.decisions.decide.decide`: preview, ceiling check (refused
above the ceiling unless ``--override-ceiling``), confirmation, the decision log (with the event
id), publish until the leader confirms. The action is what ``start``/``revise``/``extend``/``stop``
would be for the same change: ``start`` if nothing runs, ``extend`` if the new plan asks more or
longer (Scenario C, or a modification upwards), ``stop`` if nothing is asked any more (a
cancellation), else ``revise`` (Scenario B). Only then is the answer stored for the VEN to send
(``oadrCreatedEvent``), so the utility hears "optIn" only for what the leader follows.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Iterable

from edge_agent.cli.exit_codes import EXIT_REFUSED
from edge_agent.config.campus import CampusConfig
from edge_agent.core.schedule import CommitmentSchedule
from leader_console.decisions.decide import DecisionError, DecisionSettings, decide
from leader_console.decisions.log import Action, Decision
from leader_console.openadr.plan import SAME_INSTANT_S, Term, combined, in_force, merged
from leader_console.openadr.store import EventRow, VenStore


def term_of(row: EventRow, commit_kw: float | None) -> Term:
    """The event's request in campus time, as mapped when it was previewed."""
    assert row.preview is not None
    cap = float("inf") if commit_kw is None else commit_kw
    return Term(row.event_id, tuple((a, b, min(kw, cap)) for a, b, kw in row.preview["pieces"]))


def opted_in_terms(store: VenStore, leave_out: str | None = None) -> list[Term]:
    """The accepted modification of every event still opted in (its latest row is not
    opted out, cancelled or refused), except ``leave_out``."""
    terms = []
    for latest in store.events():
        if latest.event_id == leave_out or latest.status in ("opted-out", "cancelled",
                                                             "refused"):
            continue
        accepted = store.accepted(latest.event_id)
        if accepted is not None and accepted[0].preview is not None:
            terms.append(term_of(accepted[0], accepted[1].commit_kw))
    return terms


def choose_action(new: CommitmentSchedule, active: Decision | None, now: float) -> Action:
    """What ``start``/``revise``/``extend``/``stop`` the change from ``active`` to ``new`` is."""
    if active is None:
        return "start"
    future = [c for c in new.changes if c.time_s >= now]
    if all(c.level_kw == 0 for c in future):
        return "stop"
    running = active.schedule
    if new.end_s > running.end_s + SAME_INSTANT_S or any(
            c.level_kw > in_force(running, c.time_s + SAME_INSTANT_S) + 1e-6 for c in future):
        return "extend"
    return "revise"


def commit_terms(settings: DecisionSettings, ramp_s: float, config: CampusConfig,
                 terms: Iterable[Term], event_id: str, request: str) -> tuple[int, int | None]:
    """Make the sum of ``terms`` the plan from now on; (exit status, plan version)."""
    wanted = combined(terms, ramp_s)
    log = settings.log(config)
    new_schedules: list[CommitmentSchedule] = []

    def requested(now: float) -> CommitmentSchedule:
        active = log.active(config.name, now)
        schedule = merged(None if active is None else active.schedule, wanted, now, ramp_s)
        if schedule is None:
            raise DecisionError(f"event {event_id}: nothing left to commit (the event is "
                                "over)")
        new_schedules.append(schedule)
        return schedule

    def action(active: Decision | None, now: float) -> Action:
        return choose_action(requested(now), active, now)

    code = decide(action, settings, config, requested=lambda now: new_schedules[-1],
                  event_id=event_id, request=request).code
    latest = log.latest(config.name)
    return code, (latest.plan_version if code == 0 and latest is not None else None)


def answer(settings: DecisionSettings, ramp_s: float, config: CampusConfig, store: VenStore,
           row: EventRow, opt_in: bool, commit_kw: float | None, who: str, automatic: bool,
           reason: str) -> int:
    """Opt in (committing ``commit_kw``, or the request) or out of ``row``; 0 if done."""
    if row.preview is None:
        print(f"leader-console: event {row.event_id} has no preview yet (the VEN previews it "
              "once the campus clock is known)", file=sys.stderr)
        return EXIT_REFUSED
    was_in = store.accepted(row.event_id) is not None
    others = opted_in_terms(store, leave_out=row.event_id)
    request = f"OpenADR event {row.event_id} mod {row.modification_number}: " + (
        f"opt in{'' if commit_kw is None else f' committing {commit_kw:g} kW'}" if opt_in
        else "opt out") + f" ({who}{', automatic' if automatic else ''}: {reason})"
    version = None
    if opt_in or was_in:
        terms = [*others, term_of(row, commit_kw)] if opt_in else others
        chosen = dataclasses.replace(settings, operator=who)
        code, version = commit_terms(chosen, ramp_s, config, terms, row.event_id, request)
        if code != 0:
            return code
    store.add_response(row.event_id, row.modification_number, "optIn" if opt_in else "optOut",
                       who=who, automatic=automatic, reason=reason, commit_kw=commit_kw,
                       plan_version=version, status="opted-in" if opt_in else "opted-out")
    print(f"event {row.event_id} mod {row.modification_number}: "
          f"{'opted in' if opt_in else 'opted out'}"
          + (f" as plan v{version}" if version is not None else "")
          + "; the VEN tells the VTN")
    return 0


def cancel(settings: DecisionSettings, ramp_s: float, config: CampusConfig, store: VenStore,
           row: EventRow) -> int:
    """The VTN cancelled an event: stop its share of the plan (if it had one), acknowledge."""
    code = 0
    if store.accepted(row.event_id) is not None:
        chosen = dataclasses.replace(settings, operator="ven", yes=True)
        code, _ = commit_terms(chosen, ramp_s, config,
                               opted_in_terms(store, leave_out=row.event_id), row.event_id,
                               f"OpenADR event {row.event_id} cancelled by the VTN")
    store.add_response(row.event_id, row.modification_number, "optIn", who="ven",
                       automatic=True, reason="cancellation acknowledged",
                       status="cancelled")
    return code
