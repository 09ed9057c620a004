"""The manager's decisions against a running campus: start, revise, extend, stop, exclude,
include, resend, history.

Every decision follows the same path (``docs/architecture.md``, "The life of one event"):

1. read the campus clock from the leader's published state and the active plan from the
   durable decision log, after adopting the leader's accepted plan if it is newer
   (``leader_console/decisions/adopt.py``);
2. build the new schedule, preview it with the in-process simulator and check the ceiling
   (an infeasible plan is refused, ``--yes`` or not, unless ``--override-ceiling``);
3. ask for confirmation unless ``--yes``;
4. append the decision to the log (fsync) *before* publishing, publish it as the next plan
   version until the leader reports following it, then log the acknowledgment.

Every plan version carries the exclusions not yet over (edge_agent/core/participation.py);
``exclude``/``include`` change them and republish the active plan (if any) as the next version,
previewed without the buildings excluded on its days.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from edge_agent.cli.exit_codes import (
    EXIT_INFEASIBLE,
    EXIT_NO_ACK,
    EXIT_NO_CAMPUS,
    EXIT_OK,
    EXIT_REFUSED,
    EXIT_USAGE,
)
from edge_agent.clock.calendar import UTC, CampusCalendar
from edge_agent.config.campus import CampusConfig
from edge_agent.core.participation import (
    Exclusion,
    Exclusions,
    days_between,
    excluded_during,
    with_exclusion,
)
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.thermal import AmbientProfile
from edge_agent.core.weather import WeatherSource
from edge_agent.leader import IDLE_SCHEDULE
from edge_agent.net.session import ZenohOptions
from leader_console.campus.link import CampusLink, console_session
from leader_console.campus.publisher import PlanPublisher
from leader_console.decisions.adopt import adopt_leader_plan
from leader_console.decisions.log import (
    Action,
    Decision,
    DecisionLog,
    default_log_path,
    operator_name,
)
from leader_console.planning.preview import fitted, preview, render
from leader_console.settlement.predicted_credit import CreditChoice
from leader_console.simulation.simulate import Campus


class DecisionError(Exception):
    """A decision that cannot be made as asked; the message is one line for the manager."""

    def __init__(self, message: str, code: int = EXIT_REFUSED) -> None:
        super().__init__(message)
        self.code = code


@dataclass(frozen=True)
class DecisionSettings:
    """How the console decides: what the manager's flags say (``leader_console/cli/args.py``)."""

    zenoh: ZenohOptions
    log_path: Path | None = None  # None: the state directory's <campus>-decisions.jsonl
    wait_s: float = 5.0  # for the leader's first state
    ack_timeout_s: float = 10.0  # for the leader to follow the new version
    yes: bool = False  # commit without asking
    override_ceiling: bool = False
    operator: str | None = None  # None: $USER
    credit: CreditChoice | None = None  # the predicted credit beside the preview
    quiet: bool = False  # --json: the preview goes to stderr, the result is one document
    # --weather over the campus file's profile; the buildings' outdoor-air points win over both
    weather: WeatherSource | None = None
    # left out of every plan this console commits, on the plan's days (the OpenADR policy's
    # ``exclude``: leader_console/openadr/policy.py)
    always_excluded: tuple[str, ...] = ()
    # told the exclusions of every accepted decision (and the campus time): the VEN store,
    # for EiOpt availability (leader_console/openadr/availability.py); None: no VEN
    on_exclusions: Callable[[Exclusions, float], None] | None = None

    def log(self, campus: CampusConfig) -> DecisionLog:
        return DecisionLog(self.log_path or default_log_path(campus.name))


@dataclass(frozen=True)
class ChangeRequest:
    """``revise``/``extend``/``stop``: from ``at`` ("HH:MM" or None: now), to ``to`` kW or by
    ``add`` kW more, ending at ``until`` (extend only), ramped over ``ramp_s``."""

    at: str | None = None
    to: float | None = None
    add: float | None = None
    until: str | None = None
    ramp_s: float = 300.0


@dataclass
class Outcome:
    """What a decision command did: its exit code and its result as data (``--json``)."""

    code: int
    result: dict[str, Any] = field(default_factory=dict)


def _time(text: str | None, now: float, what: str, calendar: CampusCalendar) -> float:
    """``now``, or the instant ``text`` names (HH:MM: the next such local time)."""
    if text is None or text == "now":
        return now
    try:
        when = calendar.parse(text, now)
    except ValueError as exc:
        raise DecisionError(f"{what}: {exc}", EXIT_USAGE) from None
    if when < now:
        raise DecisionError(f"{what} {text} is already past (campus time is "
                            f"{calendar.format(now, seconds=True)})")
    return when


def _confirm(settings: DecisionSettings, question: str) -> bool:
    if settings.yes:
        return True
    if not sys.stdin.isatty():
        print("leader-console: not a terminal and no --yes: refusing to commit without "
              "confirmation", file=sys.stderr)
        return False
    return input(f"{question} [y/N] ").strip().lower() in ("y", "yes")


Request = Callable[[float], CommitmentSchedule]  # campus time now → the requested schedule


def new_schedule(action: Action, change: ChangeRequest, active: Decision | None,
                 now: float, requested: Request | None,
                 calendar: CampusCalendar = UTC) -> CommitmentSchedule:
    show = calendar.format
    if action in ("exclude", "include"):  # the same commitment, other participants
        return IDLE_SCHEDULE if active is None else active.schedule
    if action == "start":
        if active is not None:
            raise DecisionError(f"plan v{active.plan_version} is active until "
                                f"{show(active.schedule.end_s)}; use revise, extend or stop")
        assert requested is not None
        schedule = requested(now)
        if schedule.start_s < now:
            raise DecisionError(f"the event would start at {show(schedule.start_s)}, already "
                                f"past (campus time {show(now, seconds=True)})")
        return schedule
    if active is None:
        raise DecisionError("no active plan to change (see `leader-console history`); use "
                            "start")
    if requested is not None:  # an OpenADR answer: the VEN's combined plan (openadr/answer.py)
        return requested(now)
    schedule = active.schedule
    at = _time(change.at, now, "--at", calendar)
    if action == "revise":
        assert change.to is not None
        return schedule.with_change(at, change.to, change.ramp_s)
    if action == "extend":
        return _extended(schedule, change, at, calendar)
    return schedule.with_change(at, 0.0, change.ramp_s)  # stop


def _extended(schedule: CommitmentSchedule, change: ChangeRequest, at: float,
              calendar: CampusCalendar) -> CommitmentSchedule:
    level = float(schedule.level_at(at)) + change.add if change.add is not None else change.to
    if level is None:
        raise DecisionError("extend needs --add or --to")
    ending = [c for c in schedule.changes if c.level_kw == 0 and c.time_s > at]
    end = _time(change.until, at, "--until", calendar) if change.until else \
        (ending[0].time_s if ending else None)
    extended = CommitmentSchedule(changes=tuple(
        c for c in schedule.with_change(at, level, change.ramp_s).changes
        if not (c.level_kw == 0 and c.time_s > at)))
    if end is not None:
        if end <= at:
            raise DecisionError("--until must be after --at")
        extended = extended.with_change(end, 0.0, change.ramp_s)
    return extended


@dataclass(frozen=True)
class Connected:
    """A console session to a running campus, as a decision uses it."""

    publisher: PlanPublisher
    now_s: float  # the campus time the leader last published
    ambient: AmbientProfile  # the best weather there is now (edge_agent/core/weather.py)
    # the schedule the leader follows of its own (--scenario/--schedule, no console plan) if
    # it still runs: what exclude/include keep when the log has no active plan
    leader_own: CommitmentSchedule | None = None
    # buildings with no liveliness token and no state: the preview runs without them
    absent: tuple[str, ...] = ()


@contextmanager
def leader_session(settings: DecisionSettings, config: CampusConfig
                   ) -> Iterator[Connected | None]:
    """A console session's plan publisher, the campus time and weather; None (after saying
    so) if no leader state arrives within ``wait_s``.  The leader's accepted plan, if newer
    than the log's, is adopted into the log first."""
    with console_session(settings.zenoh, config) as link:
        if not link.wait_for_states(settings.wait_s):
            print(f"leader-console: no state from the leader {config.leader} within "
                  f"{settings.wait_s:g} s: is the campus running and reachable?",
                  file=sys.stderr)
            yield None
        else:
            now = link.view.leader_time_s or 0.0
            answer = adopt_leader_plan(link.session, config, link.decoder,
                                       settings.log(config), now).accepted
            own = None if answer is None or answer.plan_version >= 1 or \
                answer.schedule.end_s <= now else answer.schedule
            weather = settings.weather or WeatherSource(AmbientProfile.of_campus(config))
            yield Connected(PlanPublisher(link.session, link), now, link.view.weather(weather),
                            own, absent_buildings(link, config))


ABSENT_GRACE_S = 1.0  # for the other buildings' states after the leader's (liveliness: at once)


def absent_buildings(link: CampusLink, config: CampusConfig) -> tuple[str, ...]:
    """The buildings without a liveliness token and without a state (issue 20 item 5): the
    preview runs without them and says so; the plan itself is not changed."""
    def unheard() -> list[str]:
        with link.view.lock:
            heard = set(link.view.alive) | set(link.view.states)
        return [b for b in config.ids if b not in heard]
    if unheard():  # waits only when some building is not heard yet: a decision's deadline
        link.wait_for_states(ABSENT_GRACE_S, unheard())
    return tuple(unheard())


ChooseAction = Callable[[Decision | None, float], Action]  # by what runs now (OpenADR)
# the log's current exclusions, campus time now → the exclusions the new version carries
Participants = Callable[[Exclusions, float], Exclusions]


def decide(action: Action | ChooseAction, settings: DecisionSettings, config: CampusConfig,
           change: ChangeRequest = ChangeRequest(), requested: Request | None = None,
           event_id: str | None = None, request: str | None = None,
           participants: Participants | None = None) -> Outcome:
    """Preview, check, confirm, log and publish one decision (the steps above);
    ``participants``: how the decision changes the exclusions (exclude/include; default: the
    log's, unchanged)."""
    try:
        return _decide(action, settings, config, change, requested, event_id, request,
                       participants)
    except DecisionError as exc:
        print(f"leader-console: {exc}", file=sys.stderr)
        return Outcome(exc.code, {"outcome": "refused", "reason": str(exc)})


def _always_excluded(exclusions: Exclusions, buildings: tuple[str, ...],
                     schedule: CommitmentSchedule, calendar: CampusCalendar) -> Exclusions:
    """``exclusions`` with ``buildings`` excluded on every day of ``schedule`` they are not
    excluded on already."""
    for day in days_between(schedule.start_s, schedule.end_s, calendar):
        for building in buildings:
            if not any(e.building == building and e.covers(day) for e in exclusions):
                exclusions = with_exclusion(exclusions, Exclusion(
                    building=building, first_day=day, last_day=day,
                    reason="OpenADR policy: never in DR"))
    return exclusions


def excluded_names(exclusions: Exclusions, config: CampusConfig,
                    schedule: CommitmentSchedule) -> tuple[str, ...]:
    mask = excluded_during(exclusions, config.ids, schedule.start_s, schedule.end_s,
                           config.calendar)
    return tuple(b for b, m in zip(config.ids, mask, strict=True) if m)


def _decide(action: Action | ChooseAction, settings: DecisionSettings, config: CampusConfig,
            change: ChangeRequest, requested: Request | None, event_id: str | None,
            request: str | None, participants: Participants | None) -> Outcome:
    log = settings.log(config)
    with leader_session(settings, config) as connected:
        if connected is None:
            return Outcome(EXIT_NO_CAMPUS, {"outcome": "no-campus"})
        publisher, now = connected.publisher, connected.now_s
        active = log.active(config.name, now)
        if callable(action):
            action = action(active, now)
        exclusions = log.exclusions(config.name, config.calendar.day_of(now))
        if participants is not None:
            exclusions = participants(exclusions, now)
        requested_schedule = new_schedule(action, change, active, now, requested,
                                          config.calendar)
        if requested_schedule is IDLE_SCHEDULE and connected.leader_own is not None:
            requested_schedule = connected.leader_own  # exclude/include: the leader's own plan
        if settings.always_excluded and requested_schedule is not IDLE_SCHEDULE:
            exclusions = _always_excluded(exclusions, settings.always_excluded,
                                          requested_schedule, config.calendar)
        excluded = excluded_names(exclusions, config, requested_schedule)
        absent = tuple(b for b in connected.absent if b not in excluded)
        campus = Campus.from_config(config).under(connected.ambient).without(
            (*excluded, *absent))
        shown = sys.stderr if settings.quiet else sys.stdout
        print(f"campus {config.name} at {config.calendar.format(now, seconds=True)} — "
              f"{action}", file=shown)
        if exclusions:
            print("excluded   " + "; ".join(e.describe() for e in exclusions), file=shown)
        if absent:
            print(f"absent     {', '.join(absent)}: no liveliness token and no state; "
                  "previewed without it (not excluded: it takes part again when it returns)",
                  file=shown)
        if requested_schedule is IDLE_SCHEDULE:  # exclude/include without an active plan
            return _commit(action, settings, config, log, publisher, now, IDLE_SCHEDULE,
                           None, exclusions, event_id, request,
                           {"action": action, "campus_time_s": now, "schedule": None,
                            "exclusions": [e.describe() for e in exclusions]})
        # the default rebound cap, fitted to what the campus can draw, is what the leader gets
        schedule = fitted(campus, requested_schedule)
        credit = None if settings.credit is None else settings.credit.function()
        result = preview(campus, schedule, credit=credit)
        print(render(result), file=shown)
        summary: dict[str, Any] = {"action": action, "campus_time_s": now,
                                   "schedule": schedule.describe(config.calendar),
                                   "preview": result.summary()}
        if exclusions:
            summary["exclusions"] = [e.describe() for e in exclusions]
        if absent:
            summary["absent"] = list(absent)
        if not result.feasible:
            if not settings.override_ceiling:
                print(f"leader-console: refused: {schedule.peak_kw:g} kW {result.reason}; "
                      "--yes does not override this, --override-ceiling does", file=sys.stderr)
                return Outcome(EXIT_INFEASIBLE, {"outcome": "infeasible", **summary})
            print("WARNING: committing above the ceiling (--override-ceiling)", file=sys.stderr)
        return _commit(action, settings, config, log, publisher, now, schedule,
                       result.summary(), exclusions, event_id, request, summary)


def _commit(action: Action, settings: DecisionSettings, config: CampusConfig, log: DecisionLog,
            publisher: PlanPublisher, now: float, schedule: CommitmentSchedule,
            previewed: dict[str, Any] | None, exclusions: Exclusions, event_id: str | None,
            request: str | None, summary: dict[str, Any]) -> Outcome:
    """Steps 3 and 4: confirm, log, publish until the leader follows, log its answer."""
    if not _confirm(settings, f"commit this as plan v{log.next_version(config.name)}?"):
        return Outcome(EXIT_REFUSED, {"outcome": "not-confirmed", **summary})
    decision = Decision.versioned(
        campus=config.name, operator=settings.operator or operator_name(), action=action,
        plan_version=log.next_version(config.name), wall_time_s=time.time(),
        campus_time_s=now, schedule=schedule, request=request or " ".join(sys.argv[1:]),
        preview=previewed or {}, override_ceiling=settings.override_ceiling,
        event_id=event_id, exclusions=exclusions)
    log.append(decision)
    acknowledged = publisher.commit(decision.plan_version, schedule, now,
                                    settings.ack_timeout_s, exclusions=exclusions)
    log.append(decision.model_copy(update={"acknowledged": acknowledged}))
    summary |= {"plan_version": decision.plan_version, "accepted": acknowledged}
    if not acknowledged:
        print(f"leader-console: plan v{decision.plan_version} published but the leader "
              f"did not confirm it within {settings.ack_timeout_s:g} s", file=sys.stderr)
        return Outcome(EXIT_NO_ACK, {"outcome": "not-acknowledged", **summary})
    if settings.on_exclusions is not None:
        settings.on_exclusions(exclusions, now)
    if not settings.quiet:
        what = "no active plan" if previewed is None else schedule.describe(config.calendar)
        print(f"plan v{decision.plan_version} accepted by {config.leader}: {what}"
              + ("" if not exclusions else "; excluded " + "; ".join(
                  e.describe() for e in exclusions)))
    return Outcome(EXIT_OK, {"outcome": "accepted", **summary})


def resend(settings: DecisionSettings, config: CampusConfig) -> Outcome:
    """Publish the active plan again, same version: for a leader that restarted mid-event
    (it holds no plan until it hears one; one it already follows is ignored)."""
    log = settings.log(config)
    with leader_session(settings, config) as connected:
        if connected is None:
            return Outcome(EXIT_NO_CAMPUS, {"outcome": "no-campus"})
        publisher, now = connected.publisher, connected.now_s
        active = log.active(config.name, now)
        if active is None:
            print("leader-console: no active plan to resend", file=sys.stderr)
            return Outcome(EXIT_REFUSED, {"outcome": "no-active-plan"})
        result = {"plan_version": active.plan_version,
                  "schedule": active.schedule.describe(config.calendar)}
        if not publisher.commit(active.plan_version, active.schedule, now,
                                settings.ack_timeout_s, exclusions=active.exclusions):
            print(f"leader-console: the leader did not confirm plan v{active.plan_version}",
                  file=sys.stderr)
            return Outcome(EXIT_NO_ACK, {"outcome": "not-acknowledged", **result})
        if not settings.quiet:
            print(f"plan v{active.plan_version} followed by {config.leader}: "
                  f"{active.schedule.describe(config.calendar)}")
        return Outcome(EXIT_OK, {"outcome": "accepted", **result})


def history_lines(decisions: list[Decision], calendar: CampusCalendar = UTC) -> list[str]:
    """The decision log as the manager reads it: one line per decision, campus times local."""
    lines = []
    for d in decisions:
        ack = {None: "sent", True: "accepted", False: "NOT CONFIRMED"}[d.acknowledged]
        who = f"from the leader {d.adopted_from}" if d.action == "adopt" else f"by {d.operator}"
        when = calendar.format(d.wall_time_s, seconds=True)
        plan = "no plan" if d.schedule == IDLE_SCHEDULE else d.schedule.describe(calendar)
        lines.append(f"{when}  campus {calendar.format(d.campus_time_s, seconds=True)}  "
                     f"v{d.plan_version:<3} {d.action:<7} {ack:<13} {who}: {plan}"
                     + ("  [above the ceiling]" if d.override_ceiling else "")
                     + ("" if not d.exclusions else "  excluded: " + "; ".join(
                         e.describe() for e in d.exclusions)))
    return lines
