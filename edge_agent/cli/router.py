"""``campus-router``: a Zenoh router as a Python session (no ``zenohd`` is needed).

    campus-router                                            # tcp/127.0.0.1:7447
    campus-router --config /etc/campus-dr/tls/router.json5   # mTLS, access control
    campus-router --listen tcp/0.0.0.0:7447 --insecure       # plain, trusted LAN only

Routes between the campus's clients and peers, on one host or many.  Multicast scouting is off;
peers and clients connect to it explicitly.  SIGTERM/SIGINT close it cleanly.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
from collections.abc import Sequence
from contextlib import ExitStack
from pathlib import Path

import zenoh

from edge_agent.cli.args import add_log_level_argument, add_version_argument
from edge_agent.cli.lifecycle import Notifier, install_stop_handlers, run_service, setup_logging
from edge_agent.net.endpoint_policy import require_secure
from edge_agent.net.session import SessionError, ZenohOptions, close_session, open_session

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"


def router_options(listen: list[str] | None, connect: list[str] | None,
                   config_file: Path | None) -> ZenohOptions:
    """A router listens on ``listen`` (default 127.0.0.1:7447 without a config file) and
    connects to the other routers in ``connect``."""
    if config_file is None:
        listen, connect = listen or [DEFAULT_LISTEN], connect or []
    return ZenohOptions(mode="router", listen=listen, connect=connect, config_file=config_file)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="campus-router", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("-l", "--listen", action="append", metavar="ENDPOINT",
                        help=f"repeatable (default {DEFAULT_LISTEN})")
    parser.add_argument("-e", "--connect", action="append", metavar="ENDPOINT",
                        help="other routers, repeatable (default none)")
    parser.add_argument("-c", "--config", type=Path, metavar="FILE.json5")
    parser.add_argument("--insecure", action="store_true",
                        help="allow plain tcp/udp/ws endpoints off loopback (default: refused; "
                             "use the mTLS profile of `campus-certs`)")
    add_log_level_argument(parser)
    add_version_argument(parser)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    options = router_options(args.listen, args.connect, args.config)
    with contextlib.suppress(zenoh.ZError, ValueError, OSError):  # a bad --config:
        require_secure(options.build(), args.insecure)  # open_session says why, in one line
    log = setup_logging("router", args.log_level)
    stop = install_stop_handlers(threading.Event())

    def body(notifier: Notifier, resources: ExitStack) -> None:
        try:
            session = open_session(options, log, attempts=1)
        except SessionError as exc:
            raise SessionError(f"cannot start the router: {exc}") from None
        resources.callback(close_session, session)
        log.info("router %s listening on %s", session.zid(),
                 args.listen or ("config file" if args.config else [DEFAULT_LISTEN]))
        print(f"READY {session.zid()}", flush=True)  # the ready line of launchers and tests
        notifier.ready(f"router {session.zid()}")
        while not stop.wait(1.0):
            notifier.watchdog()
    return run_service(log, body)


if __name__ == "__main__":
    sys.exit(main())
