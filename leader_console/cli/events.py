"""The DR event commands against a running campus: plan, start, revise, extend, stop, resend,
history.

    leader-console plan --reduce 300kW --for 1h --start 16:00 --ramp 5min   # preview, ceiling
    leader-console start --reduce 300kW --for 1h --start 16:00              # asks, then commits
    leader-console revise --to 100kW --at 16:02                            # Scenario B
    leader-console extend --add 200kW --at 17:00 --until 18:00             # Scenario C
    leader-console stop                                                     # end early

Every command that changes the plan goes through :func:`leader_console.decisions.decide.
decide`; with ``--json`` its result is one JSON document on stdout (the preview on stderr).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

from edge_agent.cli.args import (
    add_campus_argument,
    add_json_argument,
    add_weather_argument,
    add_zenoh_arguments,
    typed,
    zenoh_options,
)
from edge_agent.cli.exit_codes import EXIT_INFEASIBLE, EXIT_NO_CAMPUS, EXIT_OK
from edge_agent.config.campus import load_campus
from edge_agent.core.schedule import parse_power
from leader_console.campus.link import console_session
from leader_console.cli.args import (
    add_ack_timeout,
    add_change_arguments,
    add_console_arguments,
    add_credit_arguments,
    add_decision_arguments,
    add_schedule_arguments,
    campus_weather,
    change_request,
    credit_choice,
    decision_settings,
    schedule_from_args,
)
from leader_console.decisions.decide import Outcome, decide, history_lines, resend
from leader_console.decisions.log import DecisionLog, default_log_path
from leader_console.planning.preview import preview, render
from leader_console.simulation.simulate import Campus

if TYPE_CHECKING:
    Commands = argparse._SubParsersAction[argparse.ArgumentParser]


def register(commands: Commands) -> None:
    add_plan(commands)
    add_start(commands)
    add_changes(commands)
    add_resend(commands)
    add_history(commands)


def add_plan(commands: Commands) -> None:
    """``plan``: preview a request."""
    plan = commands.add_parser(
        "plan", help="preview a DR request before committing to it",
        description="Show what a request would do before committing: the leader's comfort "
                    "trajectory, each building's share in kW, its temperature at the end of "
                    "the event against its band, campus power against baseline, and whether "
                    "the request is feasible (the ceiling and the building that binds). "
                    "Exit status 0 if feasible, 3 if not.",
        epilog="example: leader-console plan --reduce 300kW --for 1h --start 16:00 --ramp 5min")
    add_campus_argument(plan)
    add_schedule_arguments(plan)
    add_json_argument(plan, "the preview")
    add_credit_arguments(plan)
    add_weather_argument(plan)
    plan.add_argument("--live", action="store_true",
                      help="listen to the running campus (up to --wait s) for its buildings' "
                           "outdoor-air points and the campus time")
    plan.add_argument("--wait", type=float, default=5.0, metavar="S",
                      help="with --live: how long to wait for the buildings' states (default 5 s)")
    add_zenoh_arguments(plan)
    plan.set_defaults(run=run_plan, command_parser=plan)


def add_start(commands: Commands) -> None:
    """``start``: commit a DR event."""
    start = commands.add_parser(
        "start", help="commit a DR event on the running campus",
        description="Preview a request, ask for confirmation and publish it to the leader as "
                    "a new plan version; the leader follows it to its end even if the console "
                    "exits. Refused above the feasibility ceiling unless --override-ceiling.",
        epilog="example: leader-console start --reduce 300kW --for 1h --start 16:00 --yes")
    add_campus_argument(start)
    add_schedule_arguments(start)
    add_decision_arguments(start)
    add_json_argument(start, "the decision (the preview goes to stderr)")
    start.set_defaults(run=run_start, command_parser=start)


def add_changes(commands: Commands) -> None:
    """``revise``, ``extend``, ``stop``: change the active event."""
    revise = commands.add_parser(
        "revise", help="change the level of the active event (e.g. 300 → 100 kW)",
        description="Revise the active plan to a new level from --at (default now).")
    add_campus_argument(revise)
    revise.add_argument("--to", type=typed(parse_power, "--to"), required=True,
                        metavar="POWER", help="new commitment, e.g. 100kW")
    extend = commands.add_parser(
        "extend", help="add a stage to the active event (e.g. 300 → 500 kW)",
        description="Add a stage from --at (default now): --add POWER on top of the current "
                    "level, or --to POWER; optionally move the end with --until.")
    add_campus_argument(extend)
    level = extend.add_mutually_exclusive_group(required=True)
    level.add_argument("--add", type=typed(parse_power, "--add"), metavar="POWER")
    level.add_argument("--to", type=typed(parse_power, "--to"), metavar="POWER")
    extend.add_argument("--until", metavar="HH:MM", help="new end of the event")
    stop = commands.add_parser("stop", help="end the active event early",
                               description="Ramp the commitment to 0 from --at (default now).")
    add_campus_argument(stop)
    for name, sub_parser in (("revise", revise), ("extend", extend), ("stop", stop)):
        add_change_arguments(sub_parser)
        add_decision_arguments(sub_parser)
        add_json_argument(sub_parser, "the decision (the preview goes to stderr)")
        sub_parser.set_defaults(run=run_change, action=name, command_parser=sub_parser)


def add_resend(commands: Commands) -> None:
    """``resend``: the active plan again."""
    again = commands.add_parser(
        "resend", help="publish the active plan again (a tool; no procedure needs it)",
        description="Publish the active plan of the decision log again, same version, until "
                    "the leader confirms it.  A restarted leader resumes its plan from its "
                    "checkpoint (--plant-state FILE.leader) and gets a running console's plan "
                    "from its cache by itself; this is for a leader that lost both.")
    add_campus_argument(again)
    add_console_arguments(again)
    add_ack_timeout(again)
    add_zenoh_arguments(again)
    add_json_argument(again)
    again.set_defaults(run=run_resend, command_parser=again)


def add_history(commands: Commands) -> None:
    """``history``: the decision log."""
    hist = commands.add_parser("history", help="print the decision log",
                               description="Every decision: who, when, what, which version, "
                                           "and whether the leader confirmed it.")
    add_campus_argument(hist)
    add_json_argument(hist, "every decision")
    add_console_arguments(hist)
    hist.set_defaults(run=run_history, command_parser=hist)


def finish(args: argparse.Namespace, outcome: Outcome) -> int:
    """The exit code of a decision command, with its result on stdout under ``--json``."""
    if args.json:
        print(json.dumps(outcome.result, indent=2))
    return outcome.code


def run_plan(args: argparse.Namespace) -> int:
    config = load_campus(args.campus)
    weather = campus_weather(args, config)
    now: float | None = None
    ambient = weather.ambient()
    if args.live:
        with console_session(zenoh_options(args), config) as link:
            # every building's state if it comes in time, at least one
            if not link.wait_for_states(args.wait, config.ids) and not link.view.states:
                print(f"leader-console: no building's state within {args.wait:g} s: is the "
                      "campus running and reachable?", file=sys.stderr)
                return EXIT_NO_CAMPUS
            ambient, now = link.view.weather(weather), link.view.leader_time_s
    _, _, schedule = schedule_from_args(args.command_parser, args, config.calendar, now)
    credit = credit_choice(args, config).function()
    result = preview(Campus.from_config(config).under(ambient), schedule, credit=credit)
    print(result.model_dump_json(indent=2) if args.json else render(result))
    return EXIT_OK if result.feasible else EXIT_INFEASIBLE


def run_start(args: argparse.Namespace) -> int:
    config = load_campus(args.campus)
    return finish(args, decide("start", decision_settings(args, config), config,
                               requested=lambda now: schedule_from_args(
                                   args.command_parser, args, config.calendar, now)[2]))


def run_change(args: argparse.Namespace) -> int:
    config = load_campus(args.campus)
    return finish(args, decide(args.action, decision_settings(args, config), config,
                               change_request(args)))


def run_resend(args: argparse.Namespace) -> int:
    config = load_campus(args.campus)
    return finish(args, resend(decision_settings(args, config), config))


def run_history(args: argparse.Namespace) -> int:
    config = load_campus(args.campus)
    log = DecisionLog(args.log or default_log_path(config.name))
    decisions, problems = log.read()
    for problem in problems:
        print(f"leader-console: {problem}", file=sys.stderr)
    if args.json:
        print(json.dumps([d.model_dump() for d in decisions], indent=2))
    elif not decisions:
        print(f"no decisions in {log.path}")
    else:
        print("\n".join(history_lines(decisions, config.calendar)))
    return EXIT_OK
