"""The OpenADR commands: ``ven`` (the campus's VEN, a long-running service) and ``respond``
(the manager's answer to a pending event).

    leader-console ven --vtn-url https://vtn.example/OpenADR2/Simple/2.0b --ven-name campus ...
    leader-console respond EVT-17 --opt-in --commit 250kW
"""

from __future__ import annotations

import argparse
import asyncio
import ipaddress
import json
import logging
import signal
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import urlparse

from edge_agent.cli.args import add_campus_argument, add_json_argument, typed, zenoh_options
from edge_agent.cli.exit_codes import EXIT_OK, EXIT_USAGE
from edge_agent.config.campus import CampusConfig, load_campus
from edge_agent.core.schedule import parse_duration, parse_power
from leader_console.campus.link import console_session
from leader_console.cli.args import add_decision_arguments, decision_settings
from leader_console.decisions.log import operator_name
from leader_console.openadr.answer import answer
from leader_console.openadr.policy import PolicyError, load_policy
from leader_console.openadr.signals import SignalConfig
from leader_console.openadr.store import VenStore, default_store_path

if TYPE_CHECKING:
    Commands = argparse._SubParsersAction[argparse.ArgumentParser]


def register(commands: Commands) -> None:
    add_ven(commands)
    add_respond(commands)


def add_ven(commands: Commands) -> None:
    duration = typed(parse_duration, "duration")
    ven = commands.add_parser(
        "ven", help="run the campus's OpenADR 2.0b VEN (a long-running service)",
        description="Register with the utility's VTN, receive DR events, preview each one and "
                    "keep it pending until the manager answers with `respond` (or the policy "
                    "does), send the answers and the campus meter's TELEMETRY_USAGE reports. "
                    "Plain http is allowed only for a loopback VTN unless --insecure.",
        epilog="example: leader-console ven --vtn-url https://vtn.utility.example/OpenADR2/"
               "Simple/2.0b --ven-name campus --cert ven.pem --key ven.key --vtn-ca ca.pem "
               "--vtn-fingerprint AB:CD:...")
    add_campus_argument(ven)
    ven.add_argument("--vtn-url", required=True, metavar="URL")
    ven.add_argument("--ven-name", required=True, metavar="NAME")
    ven.add_argument("--ven-id", default=None, metavar="ID",
                     help="the venID the utility assigned (default: the VTN assigns one)")
    ven.add_argument("--cert", type=Path, metavar="FILE", help="VEN certificate (PEM)")
    ven.add_argument("--key", type=Path, metavar="FILE", help="VEN private key (PEM)")
    ven.add_argument("--vtn-ca", type=Path, metavar="FILE",
                     help="CA bundle that signed the VTN's certificate (PEM)")
    ven.add_argument("--vtn-fingerprint", metavar="F",
                     help="the VTN certificate's fingerprint: its messages' signatures are "
                          "checked against it")
    # --insecure comes with the Zenoh arguments: for the VEN it also allows plain http, or no
    # client certificate, towards a VTN off loopback (one flag for every unauthenticated link)
    ven.add_argument("--policy", type=Path, metavar="FILE",
                     help="TOML policy that answers unattended (see docs/openadr.md)")
    ven.add_argument("--store", type=Path, metavar="FILE",
                     help="VEN store (default: <campus>-ven.sqlite beside the decision log)")
    ven.add_argument("--ramp", type=duration, default=300.0, metavar="DURATION",
                     help="ramp of each change of the plan (default 5min)")
    ven.add_argument("--respond-before", type=duration, default=0.0, metavar="DURATION",
                     help="answer this long before an event starts (default: by its start)")
    ven.add_argument("--time-scale", type=float, default=1.0, metavar="K",
                     help="the campus clock runs K times the wall clock (test campuses)")
    ven.add_argument("--max-backoff", type=duration, default=60.0, metavar="DURATION",
                     help="longest wait between tries while the VTN is unreachable")
    ven.add_argument("--report-max-age", type=duration, default=3600.0, metavar="DURATION",
                     help="a report not sent within this is marked unsent (default 1h)")
    dash = ven.add_argument_group("dashboard (Rerun): text events on the campus events entity")
    dash.add_argument("--rrd", type=Path, metavar="FILE.rrd", help="write them to a file")
    dash.add_argument("--viewer", metavar="URL",
                      help="stream them to a viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    dash.add_argument("--recording-id", default="campus", metavar="ID",
                      help="the campus run's recording id (default: campus)")
    add_decision_arguments(ven)
    ven.set_defaults(run=run_ven, command_parser=ven)


def add_respond(commands: Commands) -> None:
    respond = commands.add_parser(
        "respond", help="answer a pending OpenADR event: opt in (commit) or opt out",
        description="Opt in to an event received by the VEN (it becomes `start`, or "
                    "`revise`/`extend` for a modification or a second event, with the same "
                    "preview and ceiling check) or opt out; the VEN tells the VTN.",
        epilog="example: leader-console respond EVT-42 --opt-in --commit 250kW --yes")
    add_campus_argument(respond)
    respond.add_argument("event", metavar="EVENT", help="the event id (see `status`)")
    choice = respond.add_mutually_exclusive_group(required=True)
    choice.add_argument("--opt-in", action="store_true")
    choice.add_argument("--opt-out", action="store_true")
    respond.add_argument("--commit", type=typed(parse_power, "--commit"), default=None,
                         metavar="POWER", help="commit less than requested, e.g. 250kW "
                                               "(never more)")
    respond.add_argument("--ramp", type=typed(parse_duration, "--ramp"), default=300.0,
                         metavar="DURATION", help="ramp of each change (default 5min)")
    respond.add_argument("--store", type=Path, metavar="FILE",
                         help="the VEN store (default: <campus>-ven.sqlite in the state "
                              "directory)")
    add_decision_arguments(respond)
    add_json_argument(respond, "the answer (the preview goes to stderr)")
    respond.set_defaults(run=run_respond, command_parser=respond)


def store_of(args: argparse.Namespace, config: CampusConfig) -> Path:
    return Path(args.store) if getattr(args, "store", None) else default_store_path(config.name)


def run_respond(args: argparse.Namespace) -> int:
    config = load_campus(args.campus)
    path = store_of(args, config)
    if not path.exists():
        print(f"leader-console: no VEN store at {path}: is `leader-console ven` running?",
              file=sys.stderr)
        return EXIT_USAGE
    store = VenStore(path)
    try:
        row = store.event(args.event)
        if row is None:
            known = ", ".join(r.event_id for r in store.events()) or "none"
            print(f"leader-console: no event {args.event!r} to answer (events: {known})",
                  file=sys.stderr)
            return EXIT_USAGE
        if row.event is None or row.status not in ("pending", "opted-in", "opted-out"):
            print(f"leader-console: event {row.event_id} is {row.status}"
                  + (f" ({row.refused_reason})" if row.refused_reason else ""), file=sys.stderr)
            return EXIT_USAGE
        assert row.event is not None
        if time.time() >= row.event.end_s:
            print(f"leader-console: event {row.event_id} is over", file=sys.stderr)
            return EXIT_USAGE
        if args.commit is not None and (args.opt_out or args.commit > row.event.peak_kw
                                        or args.commit <= 0):
            print(f"leader-console: --commit must be with --opt-in, above 0 and at most the "
                  f"request ({row.event.peak_kw:g} kW)", file=sys.stderr)
            return EXIT_USAGE
        who = args.operator or operator_name()
        code = answer(decision_settings(args, config), args.ramp, config, store, row,
                      bool(args.opt_in), args.commit, who, False, "the manager's answer")
        if args.json:
            said = store.response(row.event_id, row.modification_number)
            print(json.dumps({"event_id": row.event_id,
                              "modification_number": row.modification_number,
                              "exit_code": code, "answer": None if said is None else {
                                  "opt_type": said.opt_type, "commit_kw": said.commit_kw,
                                  "plan_version": said.plan_version, "who": said.who}},
                             indent=2))
        return code
    finally:
        store.close()


def _check_transport(args: argparse.Namespace) -> str | None:
    url = urlparse(args.vtn_url)
    if url.scheme not in ("http", "https") or not url.hostname:
        return f"--vtn-url: expected http(s)://host[:port]/path, got {args.vtn_url!r}"
    try:
        loopback = ipaddress.ip_address(url.hostname).is_loopback
    except ValueError:
        loopback = url.hostname == "localhost"
    if url.scheme == "http" and not loopback and not args.insecure:
        return ("--vtn-url: plain http to a non-loopback VTN; OpenADR 2.0b requires TLS "
                "(https with --cert/--key/--vtn-ca), or pass --insecure")
    if (args.cert is None) != (args.key is None):
        return "--cert and --key go together"
    if url.scheme == "https" and args.cert is None and not args.insecure:
        return "https VTN: OpenADR 2.0b requires a client certificate (--cert, --key)"
    for option in ("cert", "key", "vtn_ca"):
        path = getattr(args, option)
        if path is not None and not path.exists():
            return f"--{option.replace('_', '-')}: no such file {path}"
    return None


def run_ven(args: argparse.Namespace) -> int:
    config = load_campus(args.campus)
    problem = _check_transport(args)
    if problem:
        print(f"leader-console: {problem}", file=sys.stderr)
        return EXIT_USAGE
    # measured lazy import: openleadr costs ~0.9 s, paid only by the VEN
    from leader_console.openadr.service import VenService
    try:
        policy = load_policy(args.policy) if args.policy else None
    except PolicyError as exc:
        print(f"leader-console: --policy {exc}", file=sys.stderr)
        return EXIT_USAGE
    logging.basicConfig(stream=sys.stderr, level=logging.INFO,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("openleadr").setLevel(logging.ERROR)
    logging.getLogger("apscheduler").setLevel(logging.WARNING)
    store = VenStore(store_of(args, config))
    args.store = store.path
    try:
        with console_session(zenoh_options(args), config) as link:
            service = VenService(args, decision_settings(args, config), config, store, link,
                                 None if policy is None else policy.policy,
                                 SignalConfig() if policy is None else policy.signals)
            print(f"VEN {args.ven_name} for campus {config.name}: VTN {args.vtn_url}, store "
                  f"{store.path}", flush=True)
            try:
                asyncio.run(serve(service))
            except (asyncio.CancelledError, KeyboardInterrupt):
                pass
            finally:
                service.dashboard.close()
    finally:
        store.close()
    return EXIT_OK


async def serve(service: Any) -> None:
    """Run the VEN until SIGTERM or SIGINT, then close its sessions."""
    task = asyncio.current_task()
    assert task is not None
    loop = asyncio.get_running_loop()
    for signum in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(signum, task.cancel)
    try:
        await service.run()
    finally:
        await service.close()
