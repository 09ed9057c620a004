"""The OpenADR commands: ``ven`` (the campus's VEN, 2.0b or 3, a long-running service) and
``respond`` (the manager's answer to a pending event).

    leader-console ven --vtn-url https://vtn.example/OpenADR2/Simple/2.0b --ven-name campus ...
    leader-console ven --openadr 3 --vtn-url https://vtn.example/openadr3 --client-id campus \
        --client-secret-file secret.txt ...
    leader-console respond EVT-17 --opt-in --commit 250kW
"""

from __future__ import annotations

import argparse
import asyncio
import ipaddress
import json
import logging
import shlex
import signal
import ssl
import sys
import time
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import urlparse

from edge_agent.cli.args import (
    add_campus_argument,
    add_json_argument,
    add_metrics_argument,
    typed,
    zenoh_options,
)
from edge_agent.cli.exit_codes import EXIT_OK, EXIT_REFUSED, EXIT_RUNTIME, EXIT_USAGE
from edge_agent.cli.lifecycle import serve_metrics
from edge_agent.config.campus import CampusConfig, load_campus
from edge_agent.core.schedule import parse_duration, parse_power
from leader_console.campus.link import console_session
from leader_console.cli.args import add_decision_arguments, decision_settings
from leader_console.cli.progress import ProgressBar
from leader_console.decisions.log import operator_name
from leader_console.openadr.answer import answer
from leader_console.openadr.mail import MailSettings
from leader_console.openadr.notify import NotifySettings
from leader_console.openadr.policy import PolicyError, load_policy
from leader_console.openadr.signals import SignalConfig
from leader_console.openadr.store import EventRow, VenStore, default_store_path

if TYPE_CHECKING:
    Commands = argparse._SubParsersAction[argparse.ArgumentParser]

VEN_LOG = logging.getLogger("leader_console.openadr.service")


def register(commands: Commands) -> None:
    add_ven(commands)
    add_respond(commands)


def add_ven(commands: Commands) -> None:
    duration = typed(parse_duration, "duration")
    ven = commands.add_parser(
        "ven", help="run the campus's OpenADR VEN, 2.0b or 3 (a long-running service)",
        description="Receive the utility's DR events (OpenADR 2.0b: register with the VTN; "
                    "OpenADR 3: OAuth2 client credentials, programs and events), preview each "
                    "one and keep it pending until the manager answers with `respond` (or the "
                    "policy does), tell the manager (--notify, --mail-to), send the answers "
                    "and the campus meter's reports. Plain http is allowed only for a loopback "
                    "VTN unless --insecure.",
        epilog="examples: leader-console ven --vtn-url https://vtn.utility.example/OpenADR2/"
               "Simple/2.0b --ven-name campus --cert ven.pem --key ven.key --vtn-ca ca.pem "
               "--vtn-fingerprint AB:CD:... ; leader-console ven --openadr 3 --vtn-url "
               "https://vtn.utility.example/openadr3/3.1.0 --client-id campus "
               "--client-secret-file secret.txt --program DR-CAMPUS")
    add_campus_argument(ven)
    ven.add_argument("--openadr", choices=("2.0b", "3"), default="2.0b",
                     help="the VTN's OpenADR version (default 2.0b)")
    ven.add_argument("--vtn-url", required=True, metavar="URL",
                     help="2.0b: the simpleHttp base URL; 3: the API's base URL")
    ven.add_argument("--ven-name", default=None, metavar="NAME",
                     help="2.0b: the VEN name the utility registered (required); 3: the "
                          "reports' clientName (default: the campus name)")
    ven.add_argument("--vtn-ca", type=Path, metavar="FILE",
                     help="CA bundle that signed the VTN's certificate (PEM)")
    v2 = ven.add_argument_group("OpenADR 2.0b")
    v2.add_argument("--ven-id", default=None, metavar="ID",
                    help="the venID the utility assigned (default: the VTN assigns one)")
    v2.add_argument("--cert", type=Path, metavar="FILE", help="VEN certificate (PEM)")
    v2.add_argument("--key", type=Path, metavar="FILE", help="VEN private key (PEM)")
    v2.add_argument("--vtn-fingerprint", metavar="F",
                    help="the VTN certificate's fingerprint: its messages' signatures are "
                         "checked against it")
    add_v3_arguments(ven, duration)
    add_notify_arguments(ven, duration)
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
    add_metrics_argument(ven)  # docs/deploy.md, "Metrics": the VTN link, events, backlog
    add_decision_arguments(ven)
    ven.set_defaults(run=run_ven, command_parser=ven)


def add_v3_arguments(ven: argparse.ArgumentParser, duration: Any) -> None:
    v3 = ven.add_argument_group("OpenADR 3 (docs/openadr.md)")
    v3.add_argument("--client-id", metavar="ID", help="the OAuth2 client id the utility gave")
    v3.add_argument("--client-secret-file", type=Path, metavar="FILE",
                    help="file holding the OAuth2 client secret (readable by its owner only)")
    v3.add_argument("--token-url", metavar="URL",
                    help="the OAuth2 token endpoint (default: the VTN's /auth/server, else "
                         "its /auth/token)")
    v3.add_argument("--scope", metavar="SCOPES", help="OAuth2 scopes to ask for, if any")
    v3.add_argument("--program", action="append", default=[], metavar="NAME",
                    help="a program the campus is enrolled in (repeatable; default: every "
                         "program the VTN shows this VEN)")
    v3.add_argument("--poll-interval", type=duration, default=10.0, metavar="DURATION",
                    help="time between reads of the events (default 10s)")
    v3.add_argument("--webhook-listen", metavar="HOST:PORT",
                    help="listen for the VTN's notifications here (a subscription is made)")
    v3.add_argument("--webhook-url", metavar="URL",
                    help="the address the VTN posts notifications to (with --webhook-listen)")


def add_notify_arguments(ven: argparse.ArgumentParser, duration: Any) -> None:
    said = ven.add_argument_group(
        "telling the manager", "when an event arrives, when its deadline is near and it is "
                               "unanswered, when the policy answers (each logged in the store)")
    said.add_argument("--notify", metavar="CMD",
                      help="run CMD (split like a shell line, no shell) with the event as JSON "
                           "on standard input")
    said.add_argument("--notify-timeout", type=duration, default=30.0, metavar="DURATION",
                      help="kill a notify command that runs longer (default 30s)")
    said.add_argument("--remind-before", type=duration, default=1800.0, metavar="DURATION",
                      help="remind this long before an unanswered deadline (default 30min)")
    said.add_argument("--mail-to", action="append", default=[], metavar="ADDRESS",
                      help="mail the notices to ADDRESS (repeatable; needs --smtp)")
    said.add_argument("--smtp", metavar="HOST:PORT", help="the SMTP relay")
    said.add_argument("--mail-from", metavar="ADDRESS", default=None,
                      help="the sender (default: ven@<campus>)")
    said.add_argument("--smtp-starttls", action="store_true",
                      help="STARTTLS (required off loopback unless --insecure)")
    said.add_argument("--smtp-user", metavar="USER", help="log in to the relay as USER")
    said.add_argument("--smtp-password-file", type=Path, metavar="FILE",
                      help="the relay password (with --smtp-user)")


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
    respond.add_argument("--wait-preview", type=typed(parse_duration, "--wait-preview"),
                         default=120.0, metavar="DURATION",
                         help="wait this long for the VEN's preview of a new event (default "
                              "2min)")
    add_decision_arguments(respond)
    add_json_argument(respond, "the answer (the preview goes to stderr)")
    respond.set_defaults(run=run_respond, command_parser=respond)


def store_of(args: argparse.Namespace, config: CampusConfig) -> Path:
    return Path(args.store) if getattr(args, "store", None) else default_store_path(config.name)


def wait_for_preview(store: VenStore, row: EventRow, timeout_s: float) -> EventRow:
    """The event once the VEN has previewed it (a new event cannot be answered before), or as
    it is after ``timeout_s``; progress on stderr."""
    if row.status != "pending" or row.preview is not None:
        return row
    started = time.monotonic()
    bar = ProgressBar(f"waiting for the VEN's preview of {row.event_id}", delay_s=0.0)
    print(f"leader-console: event {row.event_id} is being previewed by the VEN; waiting up to "
          f"{timeout_s:g} s", file=sys.stderr)
    while time.monotonic() - started < timeout_s:
        time.sleep(0.25)
        bar(min((time.monotonic() - started) / timeout_s, 0.999))
        latest = store.event(row.event_id, row.modification_number) or row
        if latest.preview is not None or latest.status != "pending":
            bar(1.0)
            return latest
    return store.event(row.event_id, row.modification_number) or row


def check_answerable(row: EventRow, args: argparse.Namespace) -> str | None:
    """Why ``row`` cannot be answered as asked (None if it can)."""
    if row.event is not None and row.event.test_event:
        return (f"event {row.event_id} is a test event: the VEN acknowledges it itself; "
                "nothing is committed")
    if row.event is None or row.status not in ("pending", "opted-in", "opted-out"):
        return f"event {row.event_id} is {row.status}" + (
            f" ({row.refused_reason})" if row.refused_reason else "")
    if time.time() >= row.event.end_s:
        return f"event {row.event_id} is over"
    if row.preview is None:
        return (f"event {row.event_id} has no preview yet (the VEN previews it once the campus "
                "clock is known); try again, or a longer --wait-preview")
    if args.commit is not None and (args.opt_out or args.commit > row.event.peak_kw + 1e-9
                                    or args.commit <= 0):
        return (f"--commit must be with --opt-in, above 0 and at most the request "
                f"({row.event.peak_kw:g} kW)")
    return None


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
        row = wait_for_preview(store, row, args.wait_preview)
        problem = check_answerable(row, args)
        if problem is not None:
            print(f"leader-console: {problem}", file=sys.stderr)
            return EXIT_REFUSED if "no preview yet" in problem else EXIT_USAGE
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


def _loopback(host: str | None) -> bool:
    try:
        return ipaddress.ip_address(host or "").is_loopback
    except ValueError:
        return host == "localhost"


def _check_transport(args: argparse.Namespace) -> str | None:
    url = urlparse(args.vtn_url)
    if url.scheme not in ("http", "https") or not url.hostname:
        return f"--vtn-url: expected http(s)://host[:port]/path, got {args.vtn_url!r}"
    if url.scheme == "http" and not _loopback(url.hostname) and not args.insecure:
        return (f"--vtn-url: plain http to a non-loopback VTN; OpenADR {args.openadr} requires "
                "TLS (https), or pass --insecure")
    if args.openadr == "3":
        return _check_v3(args)
    if args.ven_name is None:
        return "--ven-name: required for OpenADR 2.0b (the name the utility registered)"
    if (args.cert is None) != (args.key is None):
        return "--cert and --key go together"
    if url.scheme == "https" and args.cert is None and not args.insecure:
        return "https VTN: OpenADR 2.0b requires a client certificate (--cert, --key)"
    for option in ("cert", "key", "vtn_ca"):
        path = getattr(args, option)
        if path is not None and not path.exists():
            return f"--{option.replace('_', '-')}: no such file {path}"
    return None


def _check_v3(args: argparse.Namespace) -> str | None:
    if args.client_id is None or args.client_secret_file is None:
        return "--openadr 3 needs --client-id and --client-secret-file (OAuth2 credentials)"
    if any(getattr(args, o) is not None for o in ("cert", "key", "ven_id", "vtn_fingerprint")):
        return "--cert/--key/--ven-id/--vtn-fingerprint are OpenADR 2.0b's; 3 uses OAuth2"
    if (args.webhook_listen is None) != (args.webhook_url is None):
        return "--webhook-listen and --webhook-url go together"
    if args.webhook_listen is not None:
        host, _, port = args.webhook_listen.rpartition(":")
        if not host or not port.isdigit():
            return f"--webhook-listen: expected HOST:PORT, got {args.webhook_listen!r}"
        if urlparse(args.webhook_url).scheme not in ("http", "https"):
            return f"--webhook-url: expected an http(s) URL, got {args.webhook_url!r}"
    for option in ("client_secret_file", "vtn_ca"):
        path = getattr(args, option)
        if path is not None and not path.exists():
            return f"--{option.replace('_', '-')}: no such file {path}"
    return None


def read_secret(path: Path, option: str) -> str:
    """A secret file's content; refused if others may read it or it is empty."""
    if path.stat().st_mode & 0o077:
        raise ValueError(f"{option}: {path} is readable by others; chmod 600 it")
    secret = path.read_text().strip()
    if not secret:
        raise ValueError(f"{option}: {path} is empty")
    return secret


def notify_settings(args: argparse.Namespace, campus: str) -> NotifySettings:
    """The notice channels from the arguments (ValueError naming the option)."""
    mail = None
    if args.mail_to:
        if args.smtp is None:
            raise ValueError("--mail-to needs --smtp HOST:PORT")
        host, _, port = args.smtp.rpartition(":")
        if not host or not port.isdigit():
            raise ValueError(f"--smtp: expected HOST:PORT, got {args.smtp!r}")
        if not args.smtp_starttls and not _loopback(host) and not args.insecure:
            raise ValueError("--smtp: a relay off loopback needs --smtp-starttls (or --insecure)")
        password = None
        if args.smtp_password_file is not None:
            password = read_secret(args.smtp_password_file, "--smtp-password-file")
        mail = MailSettings(host=host, port=int(port),
                            sender=args.mail_from or f"ven@{campus}", to=tuple(args.mail_to),
                            starttls=args.smtp_starttls, user=args.smtp_user,
                            password=password)
    command = tuple(shlex.split(args.notify)) if args.notify else None
    return NotifySettings(command=command, remind_before_s=args.remind_before,
                          timeout_s=args.notify_timeout, mail=mail)


def run_ven(args: argparse.Namespace) -> int:
    config = load_campus(args.campus)
    problem = _check_transport(args)
    try:
        policy = load_policy(args.policy) if args.policy else None
        unknown = [] if policy is None or policy.policy is None else [
            b for b in policy.policy.exclude if b not in config.ids]
        if unknown or (policy is not None and policy.policy is not None
                       and config.leader in policy.policy.exclude):
            raise PolicyError(f"{args.policy}: policy.exclude: " + (
                f"{', '.join(unknown)} not a building of campus {config.name}" if unknown else
                f"{config.leader} is the leader and cannot be excluded"))
        args.notify_settings = notify_settings(args, config.name)
        secret = read_secret(args.client_secret_file, "--client-secret-file") \
            if problem is None and args.openadr == "3" else ""
    except (PolicyError, ValueError) as exc:
        problem = problem or (f"--policy {exc}" if isinstance(exc, PolicyError) else str(exc))
    if problem:
        print(f"leader-console: {problem}", file=sys.stderr)
        return EXIT_USAGE
    logging.basicConfig(stream=sys.stderr, level=logging.INFO,
                        format="%(asctime)s %(name)s %(levelname)s %(message)s")
    store = VenStore(store_of(args, config))
    args.store = store.path
    try:
        with ExitStack() as resources, console_session(zenoh_options(args), config) as link:
            metrics = serve_metrics(args.metrics, config.name, "ven", resources, VEN_LOG)
            service = make_service(args, config, store, link, policy, secret)
            service.metrics = None if metrics is None else metrics.for_ven()
            # after openleadr's import, which sets its own logger to INFO
            logging.getLogger("openleadr").setLevel(logging.ERROR)
            logging.getLogger("apscheduler").setLevel(logging.WARNING)
            print(f"VEN {args.ven_name or config.name} (OpenADR {args.openadr}) for campus "
                  f"{config.name}: VTN {args.vtn_url}, store {store.path}", flush=True)
            try:
                asyncio.run(serve(service))
            except (asyncio.CancelledError, KeyboardInterrupt):
                pass
            finally:
                service.dashboard.close()
    except RuntimeError as exc:  # --metrics: the port is in use
        print(f"leader-console: {exc}", file=sys.stderr)
        return EXIT_RUNTIME
    finally:
        store.close()
    return EXIT_OK


def make_service(args: argparse.Namespace, config: CampusConfig, store: VenStore, link: Any,
                 policy: Any, secret: str) -> Any:
    rules = None if policy is None else policy.policy
    signals = SignalConfig() if policy is None else policy.signals
    if args.openadr == "3":
        # measured lazy import: aiohttp's client and server, paid only by the VEN
        from leader_console.openadr.v3.service import V3VenService
        context = ssl.create_default_context(cafile=args.vtn_ca) if args.vtn_ca else None
        return V3VenService(args, decision_settings(args, config), config, store, link,
                            rules, signals, secret, context)
    # measured lazy import: openleadr costs ~0.9 s, paid only by the VEN
    from leader_console.openadr.service import VenService
    return VenService(args, decision_settings(args, config), config, store, link, rules,
                      signals)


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
