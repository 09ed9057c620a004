"""The console's shared command-line arguments, and the typed settings built from them.

The domain modules never see argparse: each command builds what they take here
(:class:`~leader_console.decisions.decide.DecisionSettings`, a
:class:`~edge_agent.core.schedule.CommitmentSchedule`, a
:class:`~leader_console.settlement.predicted_credit.CreditChoice`).
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from edge_agent.cli.args import (
    add_campus_argument,
    add_weather_argument,
    add_zenoh_arguments,
    typed,
    weather_source,
    zenoh_options,
)
from edge_agent.clock.calendar import CampusCalendar
from edge_agent.config.campus import CampusConfig
from edge_agent.core.recovery import DEFAULT_CAP_FRACTION, RecoveryChoice
from edge_agent.core.schedule import (
    SCENARIOS,
    CommitmentSchedule,
    parse_change,
    parse_duration,
    parse_power,
)
from edge_agent.core.weather import WeatherSource
from edge_agent.meter.history import default_history_path
from leader_console.settlement.baseline import DEFAULT_METHOD, METHODS

if TYPE_CHECKING:  # the decision and credit modules load with the commands that build them
    from leader_console.decisions.decide import ChangeRequest, DecisionSettings
    from leader_console.settlement.predicted_credit import CreditChoice

__all__ = ["add_campus_argument", "add_zenoh_arguments", "typed"]


def non_negative(text: str) -> float:
    value = float(text)
    if value < 0 or value != value:
        raise ValueError(f"must be a number >= 0, got {text!r}")
    return value


MAX_SCALE = 10.0


def scale_factor(text: str) -> float:
    value = float(text)
    if not 0.0 < value <= MAX_SCALE:  # NaN fails too
        raise ValueError(f"must be above 0 and at most {MAX_SCALE:g}, got {text!r}")
    return value


def fraction(text: str) -> float:
    value = non_negative(text)
    if value >= 1:
        raise ValueError(f"must be below 1, got {text!r}")
    return value


def positive(convert: Any, what: str) -> Any:
    """An argparse type: ``convert``, and the value must be above 0."""
    def wrapped(text: str) -> Any:
        value = typed(convert, what)(text)
        if not value > 0:
            raise argparse.ArgumentTypeError(f"{what}: must be positive, got {text!r}")
        return value
    return wrapped


def parse_date(text: str) -> dt.date:
    try:
        return dt.date.fromisoformat(text)
    except ValueError:
        raise ValueError(f"expected a date YYYY-MM-DD; got {text!r}") from None


# --- the commitment ------------------------------------------------------------------------

def add_schedule_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group(
        "commitment", "one of the paper's scenarios, or a request of your own")
    group.add_argument("--scenario", choices=sorted(SCENARIOS), default=None,
                       help="A: 300 kW for 1 h; B: 300 kW revised to 100 kW after 120 s; "
                            "C: 300 kW, then 500 kW from 17:00 to 18:00 (default: A)")
    group.add_argument("--scale", type=typed(scale_factor, "--scale"), default=None,
                       metavar="F", help="the scenario's levels × F, its times as they are: "
                                         "a campus smaller than the paper's, e.g. 0.6 for "
                                         "Scenario A at 180 kW")
    group.add_argument("--reduce", type=typed(parse_power, "--reduce"),
                       metavar="POWER", help="commit to shed POWER, e.g. 300kW")
    group.add_argument("--start", default=None, metavar="HH:MM|DATE",
                       help="start of the event: HH:MM (the next such local time) or "
                            "YYYY-MM-DDTHH:MM (local); default: now (a running campus) or the "
                            "next 16:00")
    group.add_argument("--date", type=typed(parse_date, "--date"), default=None,
                       metavar="YYYY-MM-DD", help="the day of the event: of --scenario, and "
                                                  "of --start HH:MM (default: today)")
    group.add_argument("--for", dest="duration", type=typed(parse_duration, "--for"),
                       default=3600.0, metavar="DURATION", help="length, e.g. 1h (default 1h)")
    group.add_argument("--ramp", type=typed(parse_duration, "--ramp"), default=300.0,
                       metavar="DURATION", help="ramp of each change (default 5min)")
    group.add_argument("--change", action="append", default=[], metavar="HH:MM=POWER",
                       help="revise or add a stage, e.g. 16:02=100kW (repeatable)")
    add_recovery_arguments(group)


def add_recovery_arguments(group: argparse._ArgumentGroup) -> None:
    """The manager's recovery choice (beyond the paper): a rebound cap, a recover-by time, or
    off.  One of ``--rebound-cap`` and ``--recover-within`` is enough, the other follows;
    without either the leader holds the default cap (edge_agent/core/recovery.py)."""
    group.add_argument("--rebound-cap", type=positive(parse_power, "--rebound-cap"),
                       metavar="POWER",
                       help="after the event, bring comfort back drawing at most POWER above "
                            f"baseline (default {DEFAULT_CAP_FRACTION:.0%} of the peak "
                            "commitment)".replace("%", "%%"))
    group.add_argument("--recover-within", type=positive(parse_duration, "--recover-within"),
                       metavar="DURATION",
                       help="be back within tolerance of pre-event comfort this long after the "
                            "event, e.g. 2h; the rebound cap follows")
    group.add_argument("--no-recovery", action="store_true",
                       help="return to baseline power at the end (comfort drifts back over R·C)")


def recovery_choice(parser: argparse.ArgumentParser, args: argparse.Namespace
                    ) -> RecoveryChoice:
    cap, within = args.rebound_cap, args.recover_within
    if args.no_recovery:
        if cap is not None or within is not None:
            parser.error("--no-recovery excludes --rebound-cap and --recover-within")
        return RecoveryChoice(enabled=False)
    return RecoveryChoice(cap_kw=cap, within_s=within)


def schedule_from_args(parser: argparse.ArgumentParser, args: argparse.Namespace,
                       calendar: CampusCalendar, now: float | None = None
                       ) -> tuple[str, str, CommitmentSchedule]:
    """(label, description, schedule) from the commitment arguments, in the campus's local
    time.  ``now``: the running campus's clock (the default start of a custom request); None
    offline (the wall clock, or the start of ``--date``; the next 16:00)."""
    if args.reduce is not None and args.scenario is not None:
        parser.error("give either --scenario or --reduce, not both")
    scale = getattr(args, "scale", None)
    if scale is not None and args.reduce is not None:
        parser.error("--scale is for --scenario; --reduce says its own level")
    day = args.date or getattr(args, "event_date", None)
    clock_now = now if now is not None else \
        calendar.midnight(day) if day is not None else time.time()
    if args.reduce is None:
        if args.change and args.scenario is None:
            parser.error("--change needs --reduce or --scenario to change")
        if args.start is not None:
            parser.error("--start is for --reduce; --scenario starts at its own time "
                         "(--date: its day)")
        label = args.scenario or "A"
        scenario = SCENARIOS[label]
        if scale is not None:
            scenario, label = scenario.scaled(scale), f"{label}×{scale:g}"
        try:
            schedule = scenario.on(calendar, calendar.day_of(clock_now) if day is None else day)
        except ValueError as exc:
            parser.error(f"--scenario {label}: {exc}")
        description = scenario.description
    else:
        if args.reduce <= 0:
            parser.error("--reduce must be positive")
        try:
            start = calendar.parse(args.start, clock_now) if args.start is not None else \
                calendar.parse("16:00", clock_now) if now is None else \
                float(math.ceil(now / 60.0) * 60.0)
        except ValueError as exc:
            parser.error(f"--start: {exc}")
        schedule = CommitmentSchedule.request(args.reduce, start, args.duration, args.ramp)
        label, description = "custom", f"shed {args.reduce:g} kW from " \
            f"{calendar.format(start)} for {args.duration / 3600:g} h"
    for text in args.change:
        try:
            change = parse_change(text, args.ramp, calendar, schedule.start_s - 1.0)
        except ValueError as exc:
            parser.error(f"--change: {exc}")
        schedule = schedule.with_change(change.time_s, change.level_kw, change.ramp_s)
        description += f"; {text}"
    recovery = recovery_choice(parser, args)
    return label, description, schedule.model_copy(update={"recovery": recovery})


def add_change_arguments(parser: argparse.ArgumentParser) -> None:
    """``--at`` and ``--ramp`` of ``revise``, ``extend`` and ``stop``."""
    parser.add_argument("--at", metavar="HH:MM|now", default=None,
                        help="when the change starts: HH:MM (the next such local time), "
                             "YYYY-MM-DDTHH:MM, or now (default)")
    parser.add_argument("--ramp", type=typed(parse_duration, "--ramp"), default=300.0,
                        metavar="DURATION", help="ramp of the change (default 5min)")


def change_request(args: argparse.Namespace) -> ChangeRequest:
    # lazy import: loaded by the commands that decide or credit, not by `simulate`
    from leader_console.decisions.decide import ChangeRequest

    return ChangeRequest(at=args.at, to=getattr(args, "to", None), add=getattr(args, "add", None),
                         until=getattr(args, "until", None), ramp_s=args.ramp)


# --- the meter history and the predicted credit -------------------------------------------

def add_history_option(parser: Any) -> None:
    """``--history FILE`` on a parser or an argument group."""
    parser.add_argument("--history", type=Path, default=None, metavar="FILE",
                        help="campus meter history (default: <campus>-meter.sqlite in the "
                             "state directory, $CAMPUS_DR_STATE or ~/.local/state/campus-dr)")


def history_path(args: argparse.Namespace, campus: CampusConfig) -> Path:
    return Path(args.history) if args.history is not None else default_history_path(campus.name)


def add_method_option(parser: Any, help_prefix: str = "settlement baseline: ") -> None:
    parser.add_argument("--method", choices=list(METHODS), default=DEFAULT_METHOD,
                        help=help_prefix + "; ".join(
                            f"{m.name}: {m.summary}" for m in METHODS.values()).replace("%", "%%")
                        + f" (default {DEFAULT_METHOD})")


def add_credit_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group(
        "predicted credit", "the settlement method on the meter history, beside the model's "
                            "reduction (shown only when the history file exists)")
    add_history_option(group)
    group.add_argument("--method", choices=list(METHODS), default=DEFAULT_METHOD,
                       help=f"settlement baseline (default {DEFAULT_METHOD})")


def credit_choice(args: argparse.Namespace, campus: CampusConfig) -> CreditChoice:
    # lazy import: loaded by the commands that decide or credit, not by `simulate`
    from leader_console.settlement.predicted_credit import CreditChoice

    return CreditChoice(history=history_path(args, campus), method=args.method)


# --- the decision path --------------------------------------------------------------------

def add_log_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--log", type=Path, default=None, metavar="FILE",
                        help="decision log (default: <campus>-decisions.jsonl in the state "
                             "directory, $CAMPUS_DR_STATE or ~/.local/state/campus-dr)")


def add_console_arguments(parser: argparse.ArgumentParser) -> None:
    add_log_option(parser)
    parser.add_argument("--wait", type=float, default=5.0, metavar="S",
                        help="how long to wait for the buildings' states (default 5 s)")


def add_ack_timeout(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ack-timeout", type=float, default=10.0, metavar="S",
                        help="how long to wait for the leader to confirm (default 10 s)")


def add_decision_arguments(parser: argparse.ArgumentParser) -> None:
    """What every command that commits a plan takes (start, revise, extend, stop, respond,
    ven)."""
    parser.add_argument("--yes", action="store_true", help="commit without asking")
    parser.add_argument("--override-ceiling", action="store_true",
                        help="commit even above the feasibility ceiling (--yes alone does not)")
    add_console_arguments(parser)
    add_ack_timeout(parser)
    parser.add_argument("--operator", help="who decides (default: $USER)")
    add_credit_arguments(parser)
    add_weather_argument(parser)
    add_zenoh_arguments(parser)


def campus_weather(args: argparse.Namespace, campus: CampusConfig) -> WeatherSource:
    """``--weather`` over the campus file's profile (a typical-year EPW on this year)."""
    return weather_source(args.command_parser, args, campus,
                          campus.calendar.day_of(time.time()).year)


def decision_settings(args: argparse.Namespace, campus: CampusConfig) -> DecisionSettings:
    # lazy import: loaded by the commands that decide or credit, not by `simulate`
    from leader_console.decisions.decide import DecisionSettings

    return DecisionSettings(
        zenoh=zenoh_options(args), log_path=args.log, wait_s=args.wait,
        ack_timeout_s=getattr(args, "ack_timeout", 10.0), yes=getattr(args, "yes", False),
        override_ceiling=getattr(args, "override_ceiling", False),
        operator=getattr(args, "operator", None),
        credit=credit_choice(args, campus) if hasattr(args, "method") else None,
        quiet=getattr(args, "json", False),
        weather=campus_weather(args, campus) if hasattr(args, "weather") else None)
