"""The command-line flags that several programs share, declared once.

Zenoh's session flags follow zenoh-python's examples (``-e/--connect``, ``-l/--listen``,
``-c/--config``), with ``--zenoh-mode`` for their ``-m/--mode`` (``--mode`` is the estimation
mode here); the campus clock's flags; ``--version``; ``--json`` for commands that change
something; and argument types that turn a bad value into one argparse line.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zenoh

from edge_agent import __version__
from edge_agent.config.campus import DEFAULT_CAMPUS, CampusConfig
from edge_agent.config.weather_file import WeatherFileError, read_weather_file
from edge_agent.core.thermal import AmbientProfile
from edge_agent.core.weather import WeatherSource, with_forecast
from edge_agent.net.endpoint_policy import require_secure
from edge_agent.net.session import DEFAULT_ROUTER, ZenohMode, ZenohOptions


def add_version_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--version", action="version",
                        version=f"%(prog)s (campus-dr) {__version__}")


def add_json_argument(parser: argparse.ArgumentParser, what: str = "the result") -> None:
    parser.add_argument("--json", action="store_true", help=f"print {what} as JSON")


def add_campus_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--campus", type=Path, default=DEFAULT_CAMPUS, metavar="FILE",
                        help="campus file (default: the embedded campus of Table 1, "
                             "edge_agent/data/campus.toml)")


def add_log_level_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--log-level", default="info",
                        choices=["debug", "info", "warning", "error"],
                        help="default info")


def typed(convert: Callable[[str], Any], what: str) -> Callable[[str], Any]:
    """An argparse type from ``convert``: its ValueError becomes ``what: reason``."""
    def wrapped(text: str) -> Any:
        try:
            return convert(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(f"{what}: {exc}") from None
    return wrapped


def positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1; got {value}")
    return value


def add_clock_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group(
        "campus clock", "real time by default: campus time is UTC, tick k at k·step; an "
                        "accelerated (test) campus: start + (wall - epoch) · time_scale, "
                        "the same --start and --epoch for every process of the run")
    group.add_argument("--time-scale", type=float, default=1.0, metavar="K",
                       help="run K times faster than the wall clock (default 1: real time; "
                            "other values need --start and --epoch)")
    group.add_argument("--epoch", type=float, metavar="UNIX_S",
                       help="the wall time (unix s) at which the campus clock reads --start")
    group.add_argument("--start", metavar="DATE|HH:MM",
                       help="the campus instant at --epoch: YYYY-MM-DDTHH:MM local, or HH:MM "
                            "(the next such local time after the epoch)")


def add_zenoh_arguments(parser: argparse.ArgumentParser, default_mode: ZenohMode = "client"
                        ) -> None:
    group = parser.add_argument_group(
        "zenoh", "the session (zenoh-python's -m/--mode is --zenoh-mode here: --mode is the "
                 "estimation mode); multicast scouting is always off")
    group.add_argument("--zenoh-mode", choices=["peer", "client", "router"], default=default_mode,
                       help=f"zenoh session mode (default {default_mode})")
    group.add_argument("-e", "--connect", action="append", metavar="ENDPOINT",
                       help=f"endpoint to connect to, repeatable (default for a client: "
                            f"{DEFAULT_ROUTER})")
    group.add_argument("-l", "--listen", action="append", metavar="ENDPOINT",
                       help="endpoint to listen on, repeatable (default: none)")
    group.add_argument("-c", "--config", type=Path, metavar="FILE.json5",
                       help="zenoh configuration file; --connect/--listen override its values")
    group.add_argument("--insecure", action="store_true",
                       help="allow plain tcp/udp/ws endpoints off loopback (unauthenticated; "
                            "default: refused, use the mTLS profile of deploy/secure/)")


def zenoh_options(args: argparse.Namespace) -> ZenohOptions:
    """The session options of a program's command line; a plain endpoint off the host without
    ``--insecure`` ends the program here (exit 2, one line: ``edge_agent.net.endpoint_policy``)."""
    options = ZenohOptions(mode=args.zenoh_mode, connect=args.connect, listen=args.listen,
                           config_file=args.config)
    try:
        config = options.build()
    except (zenoh.ZError, ValueError):  # a bad --config file: opening the session says so
        return options
    require_secure(config, getattr(args, "insecure", False))
    return options


def add_weather_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--weather", type=Path, metavar="FILE",
                        help="a forecast of the outdoor temperature (CSV time,temperature_c or "
                             "EPW) for feasibility and previews; a live outdoor-air point wins "
                             "over it, it wins over the campus file's daily profile")


def weather_source(parser: argparse.ArgumentParser, args: argparse.Namespace,
                   campus: CampusConfig, year: int) -> WeatherSource:
    """The campus's weather: ``--weather`` (a typical-year EPW laid onto ``year``) over its
    daily profile; a bad file is one argparse line."""
    profile = AmbientProfile.of_campus(campus)
    path: Path | None = getattr(args, "weather", None)
    if path is None:
        return WeatherSource(profile)
    try:
        times, temps = read_weather_file(path, campus.calendar, year)
    except WeatherFileError as exc:
        parser.error(f"--weather: {exc}")
    return WeatherSource(profile, with_forecast(profile, times, temps, path.name))


def metrics_endpoint(text: str) -> tuple[str, int]:
    """``PORT`` (loopback only) or ``HOST:PORT`` (``0.0.0.0:9101`` for a remote scraper)."""
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not PORT or HOST:PORT") from None
    if not 0 <= number < 65536:
        raise argparse.ArgumentTypeError(f"port {number} is outside 0 … 65535")
    return host.strip("[]") or "127.0.0.1", number


def add_metrics_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--metrics", type=metrics_endpoint, metavar="[HOST:]PORT",
                        help="serve Prometheus metrics at http://HOST:PORT/metrics (PORT alone: "
                             "loopback only; docs/deploy.md, \"Metrics\")")
