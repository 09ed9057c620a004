"""``campus-meter``: the virtual campus main meter as its own process (``edge_agent/meter/``).

    campus-meter --campus /etc/campus-dr/campus.toml --connect tls/router-a:7447 \\
        --history            # <campus>-meter.sqlite in $CAMPUS_DR_STATE

Sums the buildings' power readings of every tick for the leader's campus loop and, with
``--history``, keeps the campus's 1-min meter history.  SIGTERM or SIGINT stops it cleanly.
"""

from __future__ import annotations

import argparse
import sys
import threading
from collections.abc import Sequence
from contextlib import ExitStack
from pathlib import Path

from edge_agent.cli.args import (
    add_campus_argument,
    add_clock_arguments,
    add_log_level_argument,
    add_metrics_argument,
    add_version_argument,
    add_zenoh_arguments,
    zenoh_options,
)
from edge_agent.cli.exit_codes import EXIT_USAGE
from edge_agent.cli.lifecycle import (
    Notifier,
    install_stop_handlers,
    run_service,
    serve_metrics,
    setup_logging,
)
from edge_agent.clock.campus_clock import CampusClock
from edge_agent.clock.offset import apply_injected_offset
from edge_agent.config.campus import ConfigError, load_campus
from edge_agent.config.digest import campus_digest
from edge_agent.meter.campus_meter import CampusMeterProcess
from edge_agent.meter.history import HistoryError, MeterHistory, default_history_path
from edge_agent.net.session import close_session, open_session

DEFAULT_HISTORY = Path("<state directory>")  # --history without a file


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="campus-meter", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_campus_argument(parser)
    parser.add_argument("--duration", type=float, metavar="S",
                        help="campus seconds to run from --start (default: until stopped)")
    parser.add_argument("--wait-fraction", type=float, default=0.4, metavar="F",
                        help="wait at most F of the period for every building's reading "
                             "(default 0.4)")
    parser.add_argument("--history", type=Path, nargs="?", const=DEFAULT_HISTORY,
                        default=None, metavar="FILE",
                        help="append 1-min intervals to this meter history (SQLite); without "
                             "FILE: <campus>-meter.sqlite in the state directory "
                             "($CAMPUS_DR_STATE), where `leader-console settle` looks")
    add_metrics_argument(parser)
    add_log_level_argument(parser)
    add_clock_arguments(parser)
    add_zenoh_arguments(parser)
    add_version_argument(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    log = setup_logging("meter", args.log_level)
    apply_injected_offset()  # tests only: a host whose clock is off (edge_agent.clock.offset)
    try:
        campus = load_campus(args.campus)
        clock = CampusClock.from_args(args.epoch, args.start, args.time_scale, campus.calendar)
        path = default_history_path(campus.name) if args.history == DEFAULT_HISTORY else \
            args.history
        history = MeterHistory(path) if path is not None else None
    except (ConfigError, ValueError, HistoryError) as exc:
        log.error("%s", exc)
        return EXIT_USAGE
    stop = install_stop_handlers(threading.Event())
    options = zenoh_options(args)  # a plain endpoint off the host: exit 2 here, one line

    def body(notifier: Notifier, resources: ExitStack) -> None:
        if history is not None:
            resources.callback(history.close)
        metrics = serve_metrics(args.metrics, campus.name, "meter", resources, log)
        session = open_session(options, log)
        resources.callback(close_session, session)
        notifier.ready(f"meter: session open, {options.describe()}")
        meter = CampusMeterProcess(campus.name, campus.ids, campus.control.step, clock, session,
                                   args.wait_fraction, log, campus_digest(campus),
                                   on_tick=notifier.watchdog,
                                   metrics=None if metrics is None else metrics.for_meter(),
                                   leader=campus.leader, calendar=campus.calendar)
        meter.history = history
        meter.run(stop, args.duration)
    return run_service(log, body)


if __name__ == "__main__":
    sys.exit(main())
