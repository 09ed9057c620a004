"""``leader-console status``: the live campus, from the buildings' published states.

    leader-console status            one snapshot
    leader-console status --watch    refreshed in place until Ctrl-C
    leader-console status --json     one snapshot as JSON
    leader-console status --check    one line per problem; exit 7 if there is any
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from edge_agent.cli.args import (
    add_campus_argument,
    add_weather_argument,
    add_zenoh_arguments,
    zenoh_options,
)
from edge_agent.cli.exit_codes import EXIT_NO_CAMPUS, EXIT_OK, EXIT_PROBLEMS
from edge_agent.config.campus import CampusConfig, load_campus
from edge_agent.core.weather import WeatherSource
from leader_console.campus.link import CampusLink, console_session
from leader_console.campus.status import campus_status, problems, render_status
from leader_console.cli.args import add_console_arguments, campus_weather
from leader_console.decisions.adopt import adopt_leader_plan
from leader_console.decisions.log import DecisionLog, default_log_path
from leader_console.openadr.status import status_section
from leader_console.openadr.store import default_store_path
from leader_console.planning.counterfactual import CampusCounterfactual

if TYPE_CHECKING:
    Commands = argparse._SubParsersAction[argparse.ArgumentParser]


def register(commands: Commands) -> None:
    status = commands.add_parser(
        "status", help="live view of the campus from the buildings' published states",
        description="Each building's power, reduction, temperature, comfort index, liveness "
                    "and rejected messages; campus total against baseline and commitment; the "
                    "active plan; the OpenADR events of the VEN.")
    add_campus_argument(status)
    status.add_argument("--watch", action="store_true", help="refresh in place until Ctrl-C")
    status.add_argument("--interval", type=float, default=1.0, metavar="S",
                        help="seconds between refreshes of --watch (default 1)")
    status.add_argument("--json", action="store_true", help="print one snapshot as JSON")
    status.add_argument("--store", type=Path, default=None, metavar="FILE",
                        help="the VEN store, for the OpenADR events (default: <campus>-ven"
                             ".sqlite in the state directory)")
    status.add_argument("--check", action="store_true",
                        help="for a monitoring system: print one line per problem (a building "
                             "dead, isolated or faulted, the meter missing or incomplete, a "
                             "clock off) and exit 7 if there is any, 0 if none")
    status.add_argument("--stale-after", type=float, default=30.0, metavar="S",
                        help="--check: a building without a state for S s is dead (default 30)")
    add_weather_argument(status)
    add_console_arguments(status)
    add_zenoh_arguments(status)
    status.set_defaults(run=run_status, command_parser=status)


def run_status(args: argparse.Namespace) -> int:
    config = load_campus(args.campus)
    log = DecisionLog(args.log or default_log_path(config.name))
    store = args.store or default_store_path(config.name)
    baseline = CampusCounterfactual.from_config(config)
    weather = campus_weather(args, config)
    try:
        with console_session(zenoh_options(args), config) as link:
            if not link.wait_for_states(args.wait, config.ids if not args.watch else None) \
                    and not link.view.states:
                print(f"leader-console: no building state within {args.wait:g} s: is the "
                      "campus running and reachable?", file=sys.stderr)
                return EXIT_NO_CAMPUS
            if args.check:
                return check(config, link, baseline, weather, args)
            # a console started later learns the active plan from the leader (decisions/adopt)
            adopt_leader_plan(link.session, config, link.decoder, log,
                              link.view.leader_time_s or 0.0)
            while True:
                current = campus_status(config, link.view, baseline, link.decoder, weather)
                active = log.active(config.name, current["campus_time_s"] or 0.0)
                current["active_plan"] = None if active is None else {
                    "plan_version": active.plan_version,
                    "schedule": active.schedule.describe(config.calendar),
                    "operator": active.operator,
                    "acknowledged": active.acknowledged}
                today = config.calendar.day_of(current["campus_time_s"] or time.time())
                current["exclusions"] = [e.describe()
                                         for e in log.exclusions(config.name, today)]
                current["openadr_events"], openadr = status_section(store)
                if args.json:
                    print(json.dumps(current, indent=2))
                    return EXIT_OK
                text = render_status(current, None if active is None else
                                     active.schedule.describe(config.calendar)) + openadr
                if not args.watch:
                    print(text)
                    return EXIT_OK
                sys.stdout.write("\x1b[H\x1b[2J" + text + "\n(Ctrl-C to stop watching)\n")
                sys.stdout.flush()
                time.sleep(args.interval)
    except KeyboardInterrupt:
        return EXIT_OK


def check(config: CampusConfig, link: CampusLink, baseline: CampusCounterfactual,
          weather: WeatherSource, args: argparse.Namespace) -> int:
    """``status --check``: the problems, one line each (exit 7), or one line saying all is well."""
    deadline = time.time() + args.wait
    while link.view.meter is None and time.time() < deadline:  # the meter's first reading
        time.sleep(0.05)
    current = campus_status(config, link.view, baseline, link.decoder, weather)
    found = problems(current, args.stale_after)
    if args.json:
        print(json.dumps({"campus": config.name, "campus_time": current["campus_time"],
                          "problems": found}, indent=2))
    else:
        for line in found:
            print(f"{config.name}: {line}")
        if not found:
            print(f"{config.name}: ok, {len(config.ids)} buildings alive, none isolated or "
                  f"faulted, meter complete, clocks within ±{current['clock_warn_s']:g} s")
    return EXIT_PROBLEMS if found else EXIT_OK
