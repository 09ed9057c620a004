"""``commission``: a building's campus-file row from its BMS trend log (docs/commissioning.md).

    leader-console commission B3 --trends b3.csv                  fit, report, print the row
    leader-console commission B3 --trends b3.csv --out b3.toml --campus-out campus.toml
"""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING

from edge_agent.bms.tuning import setpoint_loop_tuning
from edge_agent.cli.args import add_campus_argument, typed
from edge_agent.cli.exit_codes import EXIT_OK, EXIT_USAGE
from edge_agent.config.campus import ConfigError, load_campus, parse_campus
from edge_agent.config.units import parse_quantity
from edge_agent.core.schedule import parse_duration
from leader_console.cli.args import parse_date, positive
from leader_console.commission.fit import Fit, FitError, fit_building, local_hours
from leader_console.commission.holdout import (
    KICK_MINUTES,
    SETTLED_MINUTES,
    HoldoutReport,
    day_span,
    holdout_report,
    last_whole_day,
)
from leader_console.commission.row import (
    DEFAULT_COP,
    DEFAULT_TOLERANCE_C,
    DEFAULT_UNIT_KW,
    Conventions,
    build_row,
    campus_with_row,
    row_toml,
)
from leader_console.commission.trends import TrendError, read_trends

DEFAULT_DEAD_TIME_S = 100.0  # a minute's mean, read a minute late, and the agent's tick

if TYPE_CHECKING:
    Commands = argparse._SubParsersAction[argparse.ArgumentParser]


def register(commands: Commands) -> None:
    cmd = commands.add_parser(
        "commission", help="fit a building's campus-file row from its BMS trend log",
        description="Fit eq. (1) and the base load of one building to a 1-min BMS trend log "
                    "(columns time_utc, zone_temperature_c, cooling_setpoint_c, "
                    "facility_power_kw, outdoor_air_c; docs/commissioning.md), report the fit "
                    "on a held-out day and write the campus-file row.  A bump test (setpoint "
                    "+1 degC for 30 min) in the log is found and used.",
        epilog="Exit status 0 on success, 2 for bad input or too little data.")
    cmd.add_argument("building", help="the building's id in the campus file, e.g. B3")
    cmd.add_argument("--trends", type=Path, required=True, metavar="FILE",
                     help="the trend log (CSV, one row a minute)")
    add_campus_argument(cmd)
    cmd.add_argument("--out", type=Path, default=None, metavar="FILE",
                     help="write the [[buildings]] row here (default: print it)")
    cmd.add_argument("--campus-out", type=Path, default=None, metavar="FILE",
                     help="write the campus file with the building's row replaced by the "
                          "fitted one (or added)")
    cmd.add_argument("--holdout-day", type=typed(parse_date, "--holdout-day"), default=None,
                     metavar="YYYY-MM-DD", help="local day held out of the fit and predicted "
                                                "(default: the last whole day of the log)")
    cmd.add_argument("--reference-trends", type=Path, default=None, metavar="FILE",
                     help="the same period without the held-out day's bump (a simulation's "
                          "twin run): the observed bump response is measured against it")
    cmd.add_argument("--bump-size", type=positive(
        lambda s: parse_quantity(s, "temperature difference"), "--bump-size"), default=None,
        metavar="DEGC", help="the setpoint rise of your bump tests, e.g. '1 degC': only rises "
                             "of this size are tests (default: the largest rises in the log)")
    cmd.add_argument("--dead-time", type=positive(parse_duration, "--dead-time"),
                     default=DEFAULT_DEAD_TIME_S, metavar="DURATION",
                     help="how far the agent's meter reading lags the building, for the "
                          "local loop's tuning in the report (default "
                          f"'{DEFAULT_DEAD_TIME_S:g} s': a meter read each minute)")
    cmd.add_argument("--cop", type=positive(float, "--cop"), default=DEFAULT_COP,
                     help=f"η, not identifiable (default {DEFAULT_COP:g}, the paper's)")
    cmd.add_argument("--unit-size", type=positive(lambda s: parse_quantity(s, "power"),
                                                  "--unit-size"),
                     default=DEFAULT_UNIT_KW, metavar="POWER",
                     help=f"size of one TCL: tcl_count = capacity / it (default "
                          f"{DEFAULT_UNIT_KW:g}kW, the paper's)".replace("kW", " kW"))
    cmd.add_argument("--tolerance", type=positive(
        lambda s: parse_quantity(s, "temperature difference"), "--tolerance"),
        default=DEFAULT_TOLERANCE_C, metavar="DEGC",
        help=f"comfort tolerance Δθ, the manager's choice (default '{DEFAULT_TOLERANCE_C:g} "
             "degC')")
    cmd.set_defaults(run=run_commission, command_parser=cmd)


def say(text: str) -> None:
    print(f"commission: {text}", file=sys.stderr, flush=True)


def run_commission(args: argparse.Namespace) -> int:
    campus = load_campus(args.campus)
    calendar = campus.calendar
    try:
        trends = read_trends(args.trends)
        reference = read_trends(args.reference_trends) if args.reference_trends else None
    except TrendError as exc:
        print(f"leader-console: {exc}", file=sys.stderr)
        return EXIT_USAGE
    for note in trends.notes:
        say(note)
    say(f"{trends.rows} rows, {int(trends.valid.sum())} valid minutes")
    try:
        day = args.holdout_day or last_whole_day(trends, calendar)
        start, end = day_span(calendar, day)
        training = trends.without(start, end)
        if not training.valid.any():
            raise FitError(f"{trends.source}: nothing left to fit once {day} is held out")
        say(f"fitting on all but {day} (held out) ...")
        started = time.monotonic()
        fit = fit_building(training, calendar,
                           progress=lambda f: say(f"  dynamics: {f:.0%} of the starts"),
                           bump_size_c=args.bump_size)
        say(f"fitted in {time.monotonic() - started:.1f} s")
        report = holdout_report(fit, trends, calendar, day, reference)
    except (FitError, ValueError) as exc:
        print(f"leader-console: {exc}", file=sys.stderr)
        return EXIT_USAGE
    _, hour = local_hours(training, calendar)
    row = build_row(args.building, fit, training,
                    hour, Conventions(args.cop, args.unit_size, args.tolerance))
    text = row_toml(row, fit, training, f"local day {day}")
    print_report(args.building, fit, report, args.dead_time)
    merged = campus_with_row(Path(args.campus).read_text(), args.building, text)
    try:  # the row must load in its campus, or it is of no use
        parse_campus(_loads(merged), f"{args.campus} with the fitted {args.building}")
    except ConfigError as exc:
        print(f"leader-console: the fitted row does not load: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.out is not None:
        args.out.write_text(text)
        say(f"row written to {args.out}")
    else:
        print(text)
    if args.campus_out is not None:
        args.campus_out.write_text(merged)
        say(f"campus file written to {args.campus_out} (loads: yes)")
    return EXIT_OK


def _loads(text: str) -> dict[str, object]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"the campus file with the fitted row is not valid TOML: {exc}"
                          ) from None


def print_report(building: str, fit: Fit, report: HoldoutReport, dead_time_s: float
                 ) -> None:
    d = fit.dynamics
    print(f"# {building}: tau = R*C = {d.time_constant_s / 60:.3g} min, g = cop*R/n = "
          f"{d.gain:.4g} degC/kW (1/g = {1 / d.gain:.4g} kW/degC), capacity "
          f"{d.max_power_kw:.4g} kW; {len(fit.windows)} response windows "
          f"({len(fit.bumps)} bump tests)")
    print(f"# held-out day {report.day} ({report.minutes} valid minutes), predicted from "
          "setpoint and outdoor air alone:")
    print(f"#   zone temperature  RMS {report.temperature.rms:.3f} degC, "
          f"max {report.temperature.max:.3f} degC")
    print(f"#   facility power    RMS {report.power.rms:.2f} kW, max {report.power.max:.2f} kW")
    print(f"#   of which the {report.occupied_minutes} minutes at the occupied setpoint: "
          f"zone temperature RMS {report.occupied_temperature.rms:.3f} degC, "
          f"max {report.occupied_temperature.max:.3f} degC; facility power RMS "
          f"{report.occupied_power.rms:.2f} kW, max {report.occupied_power.max:.2f} kW")
    for r in report.bumps:
        print(f"#   bump +{r.bump.size_c:.2g} degC for {r.bump.duration_s() / 60:g} min: "
              f"energy not drawn, predicted vs observed: over the bump "
              f"{r.predicted_bump_kwh:.2f} vs {r.observed_bump_kwh:.2f} kWh "
              f"({r.bump_error:+.0%}); over the hour {r.predicted_hour_kwh:.2f} vs "
              f"{r.observed_hour_kwh:.2f} kWh ({r.hour_error:+.0%})")
        print(f"#     (observed against {r.reference})")
        if r.observed_kick_kw_per_c > 0:
            tuning = setpoint_loop_tuning(r.observed_kick_kw_per_c, dead_time_s)
            settled = r.observed_settled_kw_per_c
            feedforward = f', feedforward = "{settled:.3g} kW/degC"' if settled > 0 else ""
            print(f"#     shed per degC: {r.observed_kick_kw_per_c:.1f} kW over its first "
                  f"{KICK_MINUTES} min, {settled:.1f} kW from {SETTLED_MINUTES} min on; a "
                  f"setpoint-offset [actuator] for it (edge_agent/bms/tuning.py, "
                  f"{dead_time_s:g} s of dead time): gain = {tuning.gain_c_per_kw:.4g}, "
                  f'integral_time = "{tuning.integral_time_s:.0f} s"{feedforward}')
    if not report.bumps:
        print("#   no bump test on the held-out day")
