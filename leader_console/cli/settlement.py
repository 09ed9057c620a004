"""The console's meter-history commands: ``simulate --history-days``, ``baseline``, ``settle``.

    leader-console simulate --history-days 11 --scenario A       write an 11-day history
    leader-console baseline --event 2026-07-15 16:00-17:00 --method pjm-high4of5
    leader-console settle 2026-07-15 16:00-17:00 --json
    leader-console settle EVENT-ID                                an OpenADR event of the VEN
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import re
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from edge_agent.cli.args import add_campus_argument, typed
from edge_agent.cli.exit_codes import EXIT_OK, EXIT_USAGE
from edge_agent.clock.calendar import CampusCalendar
from edge_agent.config.campus import CampusConfig, load_campus
from edge_agent.config.units import parse_clock
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.meter.history import HistoryError, MeterHistory
from leader_console.cli.args import (
    add_history_option,
    add_log_option,
    add_method_option,
    history_path,
    parse_date,
)
from leader_console.cli.progress import ProgressBar
from leader_console.decisions.log import (
    DecisionLog,
    default_log_path,
    logged_commitment,
    logged_event_days,
)
from leader_console.planning.feasibility import feasibility
from leader_console.settlement.baseline import BaselineError, EventWindow, lookback, window_baseline
from leader_console.settlement.history_sim import (
    HistoryOptions,
    SimulatedHistory,
    simulate_history,
    write_history,
)
from leader_console.settlement.holidays import campus_holidays
from leader_console.settlement.settle import followed_commitment, render, render_baseline, settle
from leader_console.simulation.simulate import Campus

if TYPE_CHECKING:
    Commands = argparse._SubParsersAction[argparse.ArgumentParser]

_DATE = re.compile(r"^\d{4}-\d{2}-\d{2}$")


def parse_window(day: str, hours: str, calendar: CampusCalendar) -> EventWindow:
    """``2026-07-15``, ``16:00-17:00`` (local) → the event window (raises ValueError or
    BaselineError)."""
    start, sep, end = hours.partition("-")
    if not sep:
        raise ValueError(f"expected the event hours as HH:MM-HH:MM; got {hours!r}")
    return EventWindow(parse_date(day), parse_clock(start), parse_clock(end), calendar)


def known_event_days(args: argparse.Namespace, campus: CampusConfig, store: Path
                     ) -> set[dt.date]:
    """Days never similar days, beside those the meter history knows the leader followed a
    plan on: the utility's event dates (the VEN's store) and the decision log's plans."""
    log = DecisionLog(args.log or default_log_path(campus.name))
    # lazy import: the VEN's store (sqlite) only for the commands that read it
    from leader_console.openadr.settlement import ven_event_days

    return ven_event_days(store, campus.calendar) | logged_event_days(log, campus.name,
                                                                       campus.calendar)


def holidays_around(campus: CampusConfig, window: EventWindow) -> dict[dt.date, str]:
    return campus_holidays(campus.holidays, [*lookback(window), window.day])


def add_simulated_history_arguments(sim: argparse.ArgumentParser) -> None:
    group = sim.add_argument_group(
        "meter history", "write a multi-day 1-min campus meter history ending with the event "
                         "day instead of printing the event's KPIs")
    group.add_argument("--history-days", type=int, default=None, metavar="N",
                       help="days of history, the last one the event day (weekdays only "
                            "unless --weekends)")
    group.add_argument("--event-date", type=typed(parse_date, "--event-date"), default=None,
                       metavar="YYYY-MM-DD", help="the event day, as --date (default: today)")
    group.add_argument("--hotter-event", type=float, default=0.0, metavar="DEGC",
                       help="the event day's peak ambient this much above the profile's "
                            "(default 0: a day like its neighbours)")
    group.add_argument("--weekends", action="store_true",
                       help="include Saturdays and Sundays (N calendar days)")
    add_history_option(group)


def register(commands: Commands) -> None:
    add_baseline(commands)
    add_settle(commands)


def add_baseline(commands: Commands) -> None:
    base = commands.add_parser(
        "baseline", help="the settlement baseline of an event from the meter history",
        description="Compute a program's settlement baseline for an event window from the "
                    "campus meter history: the similar days used and excluded, the day-of "
                    "adjustment, the baseline per interval.",
        epilog="example: leader-console baseline --event 2026-07-15 16:00-17:00 "
               "--method caiso-10in10")
    add_campus_argument(base)
    base.add_argument("--event", nargs=2, required=True, metavar=("DATE", "HH:MM-HH:MM"))
    add_method_option(base)
    add_history_option(base)
    base.add_argument("--interval", type=float, default=15.0, metavar="MIN",
                      help="minutes per printed interval (default 15)")
    base.add_argument("--json", action="store_true",
                      help="print the 1-min baseline and the days as JSON")
    add_log_option(base)
    base.set_defaults(run=run_baseline, command_parser=base)


def add_settle(commands: Commands) -> None:
    settle = commands.add_parser(
        "settle", help="what an event is credited: baseline, metered, credited, committed",
        description="Per settlement interval of an event: the program's baseline, the metered "
                    "campus load, the credited reduction (baseline − metered) and the "
                    "commitment, with totals. EVENT is an OpenADR event id of the VEN's store "
                    "or DATE HH:MM-HH:MM (the commitment then comes from the decision log).",
        epilog="examples: leader-console settle 2026-07-15 16:00-17:00; "
               "leader-console settle evt-42 --method pjm-high4of5 --json")
    add_campus_argument(settle)
    settle.add_argument("event", nargs="+", metavar="EVENT",
                        help="an OpenADR event id, or DATE HH:MM-HH:MM (e.g. 2026-07-15 "
                             "16:00-17:00)")
    add_method_option(settle)
    add_history_option(settle)
    settle.add_argument("--interval", type=float, default=15.0, metavar="MIN",
                        help="minutes per settlement interval (default 15)")
    settle.add_argument("--ven-store", type=Path, default=None, metavar="FILE",
                        help="the VEN's event store (default <campus>-ven.sqlite next to "
                             "the history)")
    settle.add_argument("--json", action="store_true", help="print the settlement as JSON")
    add_log_option(settle)
    settle.set_defaults(run=run_settle, command_parser=settle)


def _fail(message: str) -> int:
    print(f"leader-console: {message}", file=sys.stderr)
    return EXIT_USAGE


def _open(path: Path) -> MeterHistory:
    if not path.exists():
        raise HistoryError(f"no meter history at {path} (write one with `leader-console "
                           "simulate --history-days 11`, or run the campus meter with "
                           "--history)")
    return MeterHistory(path, readonly=True)


def run_baseline(args: argparse.Namespace) -> int:
    campus = load_campus(args.campus)
    try:
        window = parse_window(args.event[0], args.event[1], campus.calendar)
        path = history_path(args, campus)
        events = known_event_days(args, campus, path.with_name(f"{campus.name}-ven.sqlite"))
        with _open(path) as history:
            result = window_baseline(history, window, args.method, events,
                                     holidays_around(campus, window))
    except (ValueError, BaselineError, HistoryError) as exc:
        return _fail(str(exc))
    if args.json:
        print(json.dumps({"event": window.label(), "method": result.method,
                          "adjustment": result.adjustment,
                          "uncapped_adjustment": result.uncapped_adjustment,
                          "selected_days": [d.isoformat() for d in result.selected],
                          "excluded_days": {d.isoformat(): w for d, w in result.excluded.items()},
                          "minutes_s": result.minutes_s.tolist(),
                          "baseline_kw": result.kw.tolist(),
                          "unadjusted_kw": result.unadjusted_kw.tolist()}, indent=2))
    else:
        print(render_baseline(result, 60.0 * args.interval))
    return EXIT_OK


def run_settle(args: argparse.Namespace) -> int:
    campus = load_campus(args.campus)
    try:
        path = history_path(args, campus)
        store = args.ven_store or path.with_name(f"{campus.name}-ven.sqlite")
        with _open(path) as history:
            if len(args.event) == 2 and _DATE.match(args.event[0]):
                window = parse_window(args.event[0], args.event[1], campus.calendar)
                commitment, source = followed_commitment(history, window)
                if commitment is None:  # a history that did not record it: the log's plan
                    log = DecisionLog(args.log or default_log_path(campus.name))
                    schedule, source = logged_commitment(log, campus.name, window)
                    commitment = None if schedule is None else schedule.level
            elif len(args.event) == 1 and not _DATE.match(args.event[0]):
                # lazy import: the VEN's store (sqlite) only for an OpenADR event id
                from leader_console.openadr.settlement import ven_event

                window, commitment, source = ven_event(store, args.event[0], campus.calendar)
            else:
                return _fail("EVENT is an OpenADR event id or DATE HH:MM-HH:MM (e.g. "
                             "2026-07-15 16:00-17:00)")
            result = settle(history, window, args.method, commitment, source,
                            60.0 * args.interval, known_event_days(args, campus, store),
                            holidays_around(campus, window))
    except (ValueError, BaselineError, HistoryError) as exc:
        return _fail(str(exc))
    print(json.dumps(result.as_json(), indent=2) if args.json else render(result))
    return EXIT_OK


def run_simulate_history(args: argparse.Namespace, campus_config: CampusConfig,
                         schedule: CommitmentSchedule) -> int:
    if args.history_days < 1:
        return _fail("--history-days must be at least 1")
    if args.synthetic is not None:
        return _fail("--history-days simulates the campus file's buildings; drop --synthetic")
    event_day = campus_config.calendar.day_of(schedule.start_s)
    if not args.weekends and event_day.weekday() >= 5:
        return _fail(f"the event day {event_day} is a weekend day; pass --weekends or "
                     "another --event-date")
    path = history_path(args, campus_config)
    started = time.perf_counter()
    options = HistoryOptions(days=args.history_days, event_day=event_day,
                             weekends=args.weekends, event_peak_offset_c=args.hotter_event,
                             seed=args.seed, mode=args.mode)
    campus = Campus.from_config(campus_config)
    check = feasibility(schedule, campus.params, campus.leader, campus.ambient)
    if not check.feasible and not args.allow_infeasible:
        return _fail(f"infeasible commitment: {schedule.peak_kw:g} kW exceeds the ceiling of "
                     f"{check.ceiling_kw:.1f} kW ({check.binding_building} binds); lower it or "
                     "pass --allow-infeasible")
    try:
        with MeterHistory(path) as history:
            if history.count():
                return _fail(f"{path} already holds {history.count()} intervals; give a new "
                             "--history FILE or remove it")
            bar = ProgressBar(f"simulating {args.history_days} days")
            sim = simulate_history(campus, schedule, options, lambda f: bar(0.5 * f))
            written = write_history(history, sim, campus.control.step, campus,
                                    lambda f: bar(0.5 + 0.5 * f))
    except HistoryError as exc:
        return _fail(str(exc))
    _print_history(args, path, sim, written, schedule, time.perf_counter() - started,
                   campus.calendar)
    return EXIT_OK


def _print_history(args: argparse.Namespace, path: Path, sim: SimulatedHistory, written: int,
                   schedule: CommitmentSchedule, elapsed_s: float,
                   calendar: CampusCalendar) -> None:
    """The summary of a written history (``--json``: one object)."""
    if args.json:
        print(json.dumps({"history": str(path), "intervals": written,
                          "first_day": sim.days[0].isoformat(),
                          "event_day": sim.event_day.isoformat(),
                          "schedule": schedule.describe(calendar),
                          "peak_ambient_c": {d.isoformat(): p for d, p in sim.peak_c.items()},
                          "wall_time_s": elapsed_s}, indent=2))
        return
    values = list(sim.peak_c.values())
    peaks = ", ".join(f"{d.strftime('%a %d')} {p:.1f}" for d, p in sim.peak_c.items()) \
        if len(values) <= 15 else f"min {min(values):.1f}, mean {sum(values) / len(values):.1f}" \
        f", max {max(values):.1f}; event day {sim.peak_c[sim.event_day]:.1f}"
    print(f"meter history {path}: {written} intervals of 1 min, {sim.days[0]} to "
          f"{sim.days[-1]} (event day {sim.event_day}: {schedule.describe(calendar)})")
    print(f"  daily peak ambient °C: {peaks}")
    print(f"  true no-event load of the event day in table simulated_counterfactual; "
          f"written in {elapsed_s:.2f} s")


