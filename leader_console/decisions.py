"""The manager's decisions against a running campus: start, revise, extend, stop, resend, history.

Every decision follows the same path:

1. read the campus clock from the leader's published state and the active plan from the
   durable decision log (so a restarted console knows it), after adopting into the log the
   leader's accepted plan if it is newer (so a console started later on another host knows
   it too: ``leader_console/adopt_plan.py``);
2. build the new schedule, preview it with the in-process simulator and check the ceiling
   (an infeasible plan is refused, ``--yes`` or not, unless ``--override-ceiling``);
3. ask for confirmation unless ``--yes``;
4. append the decision to the log (fsync) *before* publishing, publish it as the next plan
   version until the leader reports following it, then log the acknowledgment.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from edge_agent.config import CampusConfig
from edge_agent.net import zenoh_options
from edge_agent.schedule import CommitmentSchedule
from edge_agent.units import format_clock, parse_clock
from leader_console.adopt_plan import adopt_leader_plan
from leader_console.console_session import console_session
from leader_console.decision_log import (
    Action,
    Decision,
    DecisionLog,
    default_log_path,
    operator_name,
)
from leader_console.plan_publisher import PlanPublisher
from leader_console.preview import fitted, preview, render
from leader_console.settlement_cli import add_credit_arguments, credit_from_args
from leader_console.simulate import Campus

EXIT_INFEASIBLE, EXIT_REFUSED, EXIT_NO_CAMPUS, EXIT_NO_ACK = 3, 4, 5, 6


def event_log(args: argparse.Namespace, campus: CampusConfig) -> DecisionLog:
    return DecisionLog(args.log or default_log_path(campus.name))


def _time(text: str | None, now: float, what: str) -> float:
    if text is None or text == "now":
        return now
    when = parse_clock(text)
    if when < now:
        raise SystemExit(f"leader-console: {what} {text} is already past (campus time is "
                         f"{format_clock(now)})")
    return when


def _confirm(args: argparse.Namespace, question: str) -> bool:
    if args.yes:
        return True
    if not sys.stdin.isatty():
        print("leader-console: not a terminal and no --yes: refusing to commit without "
              "confirmation", file=sys.stderr)
        return False
    return input(f"{question} [y/N] ").strip().lower() in ("y", "yes")


Request = Callable[[float], CommitmentSchedule]  # campus time now → the requested schedule


def new_schedule(action: Action, args: argparse.Namespace, active: Decision | None,
                 now: float, requested: Request | None) -> CommitmentSchedule:
    if action == "start":
        if active is not None:
            raise SystemExit(f"leader-console: plan v{active.plan_version} is active until "
                             f"{format_clock(active.schedule.end_s)}; use revise, extend or "
                             "stop")
        assert requested is not None
        schedule = requested(now)
        if schedule.start_s < now:
            raise SystemExit(f"leader-console: the event would start at "
                             f"{format_clock(schedule.start_s)}, already past (campus time "
                             f"{format_clock(now)})")
        return schedule
    if active is None:
        raise SystemExit("leader-console: no active plan to change (see `leader-console "
                         "history`); use start")
    if requested is not None:  # an OpenADR answer: the VEN's combined plan (ven_answer.py)
        return requested(now)
    schedule = active.schedule
    at = _time(args.at, now, "--at")
    if action == "revise":
        return schedule.with_change(at, args.to, args.ramp)
    if action == "extend":
        level = float(schedule.level_at(at)) + args.add if args.add is not None else args.to
        if level is None:
            raise SystemExit("leader-console: extend needs --add or --to")
        ending = [c for c in schedule.changes if c.level_kw == 0 and c.time_s > at]
        end = parse_clock(args.until) if args.until else (ending[0].time_s if ending else None)
        extended = CommitmentSchedule(changes=tuple(
            c for c in schedule.with_change(at, level, args.ramp).changes
            if not (c.level_kw == 0 and c.time_s > at)))
        if end is not None:
            if end <= at:
                raise SystemExit("leader-console: --until must be after --at")
            extended = extended.with_change(end, 0.0, args.ramp)
        return extended
    return schedule.with_change(at, 0.0, args.ramp)  # stop


@contextmanager
def leader_link(args: argparse.Namespace, config: CampusConfig
                ) -> Iterator[tuple[PlanPublisher, float] | None]:
    """A console session's plan publisher and the campus time the leader last published; None
    (after saying so) if no leader state arrives within ``--wait``.  The leader's accepted
    plan, if newer than the log's, is adopted into the log first."""
    with console_session(zenoh_options(args), config) as link:
        if not link.wait_for_states(args.wait):
            print(f"leader-console: no state from the leader {config.leader} within "
                  f"{args.wait:g} s: is the campus running and reachable?", file=sys.stderr)
            yield None
        else:
            now = link.view.leader_time_s or 0.0
            adopt_leader_plan(link.session, config, link.decoder, event_log(args, config), now)
            yield PlanPublisher(link.session, link), now


ChooseAction = Callable[[Decision | None, float], Action]  # by what runs now (OpenADR)


def decide(action: Action | ChooseAction, args: argparse.Namespace, config: CampusConfig,
           requested: Request | None = None, event_id: str | None = None,
           request: str | None = None) -> int:
    log = event_log(args, config)
    with leader_link(args, config) as connected:
        if connected is None:
            return EXIT_NO_CAMPUS
        link, now = connected
        active = log.active(config.name, now)
        if callable(action):
            action = action(active, now)
        campus = Campus.from_config(config)
        # the default rebound cap, fitted to what the campus can draw, is what the leader gets
        schedule = fitted(campus, new_schedule(action, args, active, now, requested))
        result = preview(campus, schedule, credit=credit_from_args(args, config))
        print(f"campus {config.name} at {format_clock(now)} — {action}")
        print(render(result))
        if not result.feasible:
            if not args.override_ceiling:
                print(f"leader-console: refused: {schedule.peak_kw:g} kW {result.reason}; "
                      "--yes does not override this, --override-ceiling does", file=sys.stderr)
                return EXIT_INFEASIBLE
            print("WARNING: committing above the ceiling (--override-ceiling)", file=sys.stderr)
        if not _confirm(args, f"commit this as plan v{log.next_version(config.name)}?"):
            return EXIT_REFUSED
        decision = Decision(
            campus=config.name, operator=args.operator or operator_name(), action=action,
            plan_version=log.next_version(config.name), wall_time_s=time.time(),
            campus_time_s=now, schedule=schedule, request=request or " ".join(sys.argv[1:]),
            preview=result.summary(), override_ceiling=bool(args.override_ceiling),
            event_id=event_id)
        log.append(decision)
        acknowledged = link.commit(decision.plan_version, schedule, now, args.ack_timeout)
        log.append(decision.model_copy(update={"acknowledged": acknowledged}))
        if not acknowledged:
            print(f"leader-console: plan v{decision.plan_version} published but the leader "
                  f"did not confirm it within {args.ack_timeout:g} s", file=sys.stderr)
            return EXIT_NO_ACK
        print(f"plan v{decision.plan_version} accepted by {config.leader}: "
              f"{schedule.describe()}")
        return 0


def resend(args: argparse.Namespace, config: CampusConfig) -> int:
    """Publish the active plan again, same version: for a leader that restarted mid-event
    (it holds no plan until it hears one; one it already follows is ignored)."""
    log = event_log(args, config)
    with leader_link(args, config) as connected:
        if connected is None:
            return EXIT_NO_CAMPUS
        link, now = connected
        active = log.active(config.name, now)
        if active is None:
            print("leader-console: no active plan to resend", file=sys.stderr)
            return EXIT_REFUSED
        if not link.commit(active.plan_version, active.schedule, now, args.ack_timeout):
            print(f"leader-console: the leader did not confirm plan v{active.plan_version}",
                  file=sys.stderr)
            return EXIT_NO_ACK
        print(f"plan v{active.plan_version} followed by {config.leader}: "
              f"{active.schedule.describe()}")
        return 0


def history(args: argparse.Namespace, config: CampusConfig) -> int:
    decisions, problems = event_log(args, config).read()
    for problem in problems:
        print(f"leader-console: {problem}", file=sys.stderr)
    if args.json:
        print(json.dumps([d.model_dump() for d in decisions], indent=2))
        return 0
    if not decisions:
        print(f"no decisions in {event_log(args, config).path}")
    for d in decisions:
        ack = {None: "sent", True: "accepted", False: "NOT CONFIRMED"}[d.acknowledged]
        who = f"from the leader {d.adopted_from}" if d.action == "adopt" else f"by {d.operator}"
        when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(d.wall_time_s))
        print(f"{when}  campus {format_clock(d.campus_time_s)}  v{d.plan_version:<3} "
              f"{d.action:<7} {ack:<13} {who}: {d.schedule.describe()}"
              + ("  [above the ceiling]" if d.override_ceiling else ""))
    return 0


def add_decision_arguments(parser: argparse.ArgumentParser) -> None:
    from edge_agent.net import add_zenoh_arguments
    parser.add_argument("--yes", action="store_true", help="commit without asking")
    parser.add_argument("--override-ceiling", action="store_true",
                        help="commit even above the feasibility ceiling (--yes alone does not)")
    add_console_arguments(parser)
    add_ack_timeout(parser)
    parser.add_argument("--operator", help="who decides (default: $USER)")
    add_credit_arguments(parser)
    add_zenoh_arguments(parser)


def add_console_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--log", type=Path, default=None, metavar="FILE",
                        help="decision log (default: ~/.local/state/campus-dr/"
                             "<campus>-decisions.jsonl, or $CAMPUS_DR_STATE)")
    parser.add_argument("--wait", type=float, default=5.0, metavar="S",
                        help="how long to wait for the buildings' states (default 5 s)")


def add_ack_timeout(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ack-timeout", type=float, default=10.0, metavar="S",
                        help="how long to wait for the leader to confirm (default 10 s)")
