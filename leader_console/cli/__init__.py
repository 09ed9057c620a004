"""``leader-console``: the facility manager's command line.

Each command group registers its sub-commands with their handler (``set_defaults(run=…)``):

    events       plan, start, revise, extend, stop, resend, history   (a running campus)
    participation  exclude, include                                  (who takes part, by day)
    status       status                                              (the live campus)
    openadr      ven, respond                                        (the utility's signals)
    settlement   baseline, settle                                    (the meter history)
    simulation   simulate, certify, merge                            (offline)
    commission   commission                            (a building's row from its trend log)

Exit codes follow one table (``edge_agent/cli/exit_codes.py``, README "Exit codes").
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence

from edge_agent.cli.args import add_version_argument
from edge_agent.cli.exit_codes import EXIT_NO_CAMPUS, EXIT_USAGE
from edge_agent.config.campus import ConfigError
from edge_agent.net.session import SessionError
from leader_console.cli import (
    commission,
    events,
    openadr,
    participation,
    settlement,
    simulation,
    status,
)

GROUPS = (events, participation, status, openadr, settlement, simulation, commission)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="leader-console",
        description="The facility manager's console for campus demand response: plan, "
                    "commit and follow DR events, answer the utility, settle, simulate.")
    add_version_argument(parser)
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for group in GROUPS:
        group.register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    # behave like a Unix filter when piped into `head`
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args))
    except ConfigError as exc:
        print(f"leader-console: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except SessionError as exc:  # no router, port in use, bad TLS files: one line, no trace
        print(f"leader-console: {exc}", file=sys.stderr)
        return EXIT_NO_CAMPUS
