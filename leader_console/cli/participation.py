"""``exclude`` and ``include``: which buildings take part in the events of which days.

    leader-console exclude B3 --on 2026-07-15 --reason "exams"
    leader-console exclude B3 --from 2026-07-15 --until 2026-07-17 --reason "exams"
    leader-console include B3 --on 2026-07-15

Days are local calendar days of the campus (its time zone); ``today`` and ``tomorrow`` are the
campus's, read from the leader's clock.  An excluded building draws its baseline, sheds nothing
and writes nothing to its BMS on those days; the others carry its share.  The exclusions are
decisions like any plan (``leader_console/decisions/decide.py``): logged, published to the
leader with the active plan as its next version (previewed and checked against the ceiling
without the building), and carried by every later version (beyond the paper).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as dt
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from edge_agent.cli.args import add_campus_argument, add_json_argument
from edge_agent.cli.exit_codes import EXIT_USAGE
from edge_agent.clock.calendar import CampusCalendar
from edge_agent.config.campus import CampusConfig, load_campus
from edge_agent.core.participation import (
    MAX_DAYS,
    Exclusion,
    Exclusions,
    with_exclusion,
    without_days,
)
from leader_console.cli.args import add_decision_arguments, decision_settings
from leader_console.cli.events import finish
from leader_console.decisions.decide import DecisionError, Outcome, decide
from leader_console.openadr.availability import telling
from leader_console.openadr.store import default_store_path

if TYPE_CHECKING:
    Commands = argparse._SubParsersAction[argparse.ArgumentParser]

RELATIVE = {"today": 0, "tomorrow": 1}


def register(commands: Commands) -> None:
    for name, verb in (("exclude", "leave a building out of the DR events of some days"),
                       ("include", "take an excluded building back on some days")):
        sub = commands.add_parser(
            name, help=verb,
            description=(
                "Leave BUILDING out of every DR event on the given local days of the campus: "
                "it draws its baseline, sheds nothing and writes nothing to its BMS; the "
                "others carry its share. Published to the leader with the active plan "
                "(previewed without it, refused above the new ceiling unless "
                "--override-ceiling)." if name == "exclude" else
                "Take BUILDING back into the DR events of the given days (it was excluded). "
                "Published to the leader with the active plan, previewed with it."),
            epilog=f"example: leader-console {name} B3 --on 2026-07-15"
                   + (' --reason "exams"' if name == "exclude" else ""))
        add_campus_argument(sub)
        sub.add_argument("building", metavar="BUILDING", help="a building id of the campus")
        days = sub.add_argument_group("days (local to the campus; YYYY-MM-DD, today, tomorrow)")
        days.add_argument("--on", metavar="DAY", help="one day")
        days.add_argument("--from", dest="first", metavar="DAY", help="first day of a range")
        days.add_argument("--until", metavar="DAY", help="last day of a range (included)")
        if name == "exclude":
            sub.add_argument("--reason", default="", help="why, for the log and the status "
                                                          "(up to 200 characters)")
        sub.add_argument("--store", type=Path, default=None, metavar="FILE",
                         help="the VEN store told the exclusions, which the VEN sends the "
                              "VTN as EiOpt availability (default: <campus>-ven.sqlite in the "
                              "state directory, if it exists)")
        add_decision_arguments(sub)
        add_json_argument(sub, "the decision (the preview goes to stderr)")
        sub.set_defaults(run=run_participation, action=name, command_parser=sub)


def _day(text: str, what: str) -> dt.date | int:
    """A date, or the offset in days of ``today``/``tomorrow`` (the campus's, known later)."""
    if text in RELATIVE:
        return RELATIVE[text]
    try:
        return dt.date.fromisoformat(text)
    except ValueError:
        raise ValueError(f"{what}: expected YYYY-MM-DD, today or tomorrow; got {text!r}"
                         ) from None


def _range(args: argparse.Namespace) -> tuple[dt.date | int, dt.date | int]:
    if args.on is not None:
        if args.first is not None or args.until is not None:
            raise ValueError("--on: give one day, or --from and --until, not both")
        day = _day(args.on, "--on")
        return day, day
    if args.first is None or args.until is None:
        raise ValueError("which days? give --on DAY, or --from DAY --until DAY")
    return _day(args.first, "--from"), _day(args.until, "--until")


def _check_building(config: CampusConfig, building: str) -> None:
    if building not in config.ids:
        raise ValueError(f"unknown building {building!r}: the campus has "
                         f"{', '.join(config.ids)}")
    if building == config.leader:
        raise ValueError(f"{building} is the leader: it carries the plan to the others and "
                         "cannot be excluded")


def days_asked(first: dt.date | int, last: dt.date | int, today: dt.date
               ) -> tuple[dt.date, dt.date]:
    """The day range asked, ``today``/``tomorrow`` resolved against the campus's ``today``,
    checked (a range from the past starts today); DecisionError if it cannot be used."""
    def resolved(day: dt.date | int) -> dt.date:
        return today + dt.timedelta(days=day) if isinstance(day, int) else day
    start, end = resolved(first), resolved(last)
    if end < start:
        raise DecisionError(f"the last day {end} is before the first {start}", EXIT_USAGE)
    if end < today:
        raise DecisionError(f"{end} is already past (the campus's today is {today})")
    if (end - start).days >= MAX_DAYS:
        raise DecisionError(f"at most {MAX_DAYS} days at once", EXIT_USAGE)
    return max(start, today), end


def participants(action: str, building: str, first: dt.date | int, last: dt.date | int,
                 reason: str, calendar: CampusCalendar
                 ) -> Callable[[Exclusions, float], Exclusions]:
    """The decision's change of the log's exclusions (``decide``'s ``participants``)."""
    def changed(exclusions: Exclusions, now: float) -> Exclusions:
        start, end = days_asked(first, last, calendar.day_of(now))
        if action == "exclude":
            return with_exclusion(exclusions, Exclusion(building=building, first_day=start,
                                                        last_day=end, reason=reason))
        if not any(e.building == building and e.first_day <= end and e.last_day >= start
                   for e in exclusions):
            raise DecisionError(f"{building} is not excluded on any day of {start}…{end}")
        return without_days(exclusions, building, start, end)
    return changed


def run_participation(args: argparse.Namespace) -> int:
    config = load_campus(args.campus)
    reason = getattr(args, "reason", "")
    try:
        _check_building(config, args.building)
        first, last = _range(args)
        if len(reason) > 200:
            raise ValueError("--reason: at most 200 characters")
    except ValueError as exc:
        args.command_parser.error(str(exc))
    store = args.store or default_store_path(config.name)
    tell = telling(store, config) if args.store is not None or store.exists() else None
    settings = dataclasses.replace(decision_settings(args, config), on_exclusions=tell)
    outcome: Outcome = decide(args.action, settings, config,
                              participants=participants(args.action, args.building, first,
                                                        last, reason, config.calendar))
    return finish(args, outcome)
