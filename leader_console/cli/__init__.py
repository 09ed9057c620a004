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
import importlib
import signal
import sys
from collections.abc import Sequence

from edge_agent.cli.args import add_version_argument
from edge_agent.cli.exit_codes import EXIT_NO_CAMPUS, EXIT_USAGE
from edge_agent.config.campus import ConfigError
from edge_agent.net.session import SessionError

# group module (leader_console.cli.<group>) → the commands it registers, in --help's order.
# A command line loads only its command's group: `simulate` never imports the OpenADR VEN,
# the decision log or the commissioning fit (~0.2 s of a one-shot command's start).
# tests/unit/leader_console/cli/test_groups.py holds this table to what each group registers.
GROUPS: dict[str, tuple[str, ...]] = {
    "events": ("plan", "start", "revise", "extend", "stop", "resend", "history"),
    "participation": ("exclude", "include"),
    "status": ("status",),
    "openadr": ("ven", "respond"),
    "settlement": ("baseline", "settle"),
    "simulation": ("simulate", "certify", "merge"),
    "commission": ("commission",),
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The console's parser; with ``command``, only the group that registers it."""
    parser = argparse.ArgumentParser(
        prog="leader-console",
        description="The facility manager's console for campus demand response: plan, "
                    "commit and follow DR events, answer the utility, settle, simulate.")
    add_version_argument(parser)
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    wanted = [g for g, names in GROUPS.items() if command in names] or list(GROUPS)
    for group in wanted:
        importlib.import_module(f"leader_console.cli.{group}").register(commands)
    return parser


def command_of(argv: Sequence[str]) -> str | None:
    """The command word of a command line (its first word that is not an option)."""
    return next((word for word in argv if not word.startswith("-")), None)


def main(argv: Sequence[str] | None = None) -> int:
    # behave like a Unix filter when piped into `head`
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    words = sys.argv[1:] if argv is None else list(argv)
    args = build_parser(command_of(words)).parse_args(words)
    try:
        return int(args.run(args))
    except ConfigError as exc:
        print(f"leader-console: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except SessionError as exc:  # no router, port in use, bad TLS files: one line, no trace
        print(f"leader-console: {exc}", file=sys.stderr)
        return EXIT_NO_CAMPUS
