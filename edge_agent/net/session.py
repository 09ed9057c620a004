"""Zenoh sessions for the agents, the campus meter and the router, configured explicitly.

A default Zenoh session listens on every interface and scouts by multicast; ours never rely on
defaults: ``mode``, ``listen/endpoints``, ``connect/endpoints`` and multicast scouting (off) are
always set, from the command line or from a JSON5 file whose values the command line overrides.
"""

from __future__ import annotations

import json
import logging
import re
import socket
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import zenoh

from edge_agent.net.router_watch import watch_routers

ZenohMode = Literal["peer", "client", "router"]
DEFAULT_ROUTER = "tcp/127.0.0.1:7447"


@dataclass(frozen=True)
class ZenohOptions:
    mode: ZenohMode = "client"
    connect: list[str] | None = None  # None: the config file's, else [DEFAULT_ROUTER] (client)
    listen: list[str] | None = None  # None: the config file's, else none
    config_file: Path | None = None
    extra: dict[str, object] = field(default_factory=dict)

    def build(self) -> zenoh.Config:
        config = zenoh.Config.from_file(str(self.config_file)) if self.config_file \
            else zenoh.Config()
        config.insert_json5("mode", json.dumps(self.mode))
        connect, listen = self.connect, self.listen
        if self.config_file is None:
            if connect is None:
                connect = [DEFAULT_ROUTER] if self.mode == "client" else []
            if listen is None:
                listen = []
        if connect is not None:
            config.insert_json5("connect/endpoints", json.dumps(connect))
        if listen is not None:
            config.insert_json5("listen/endpoints", json.dumps(listen))
        config.insert_json5("scouting/multicast/enabled", "false")
        # zenoh.ext's plan cache orders samples by timestamp (edge_agent/net/plan_channel.py)
        config.insert_json5("timestamping/enabled", "true")
        for key, value in self.extra.items():
            config.insert_json5(key, json.dumps(value))
        return config

    def describe(self) -> str:
        return (f"zenoh {self.mode}, connect {self.connect or '-'}, listen {self.listen or '-'}"
                + (f", config {self.config_file}" if self.config_file else ""))


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nothing listens on right now (for local campuses and tests)."""
    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def close_session(session: zenoh.Session) -> None:
    """Close a session (undeclares everything on it; callback subscribers would otherwise
    keep the interpreter alive)."""
    session.close()  # type: ignore[no-untyped-call]


class SessionError(RuntimeError):
    """A Zenoh session that cannot be opened; the message is one line a user can act on."""


_RUST_LOCATION = re.compile(r"\s+at \S+\.rs:\d+\.?")


def zenoh_error_text(exc: BaseException) -> str:
    """Zenoh's error message without the Rust source location it ends with."""
    return _RUST_LOCATION.sub("", str(exc).strip().splitlines()[0] if str(exc).strip() else "")


TLS_FILES = ("root_ca_certificate", "listen_private_key", "listen_certificate",
             "connect_private_key", "connect_certificate")


def _endpoints(config: zenoh.Config, kind: str) -> list[str]:
    value = json.loads(config.get_json(f"{kind}/endpoints"))
    if isinstance(value, dict):  # per-mode endpoints {"router": [...], ...}
        value = [e for endpoints in value.values() for e in endpoints]
    return [str(e) for e in value or []]


def missing_tls_files(config: zenoh.Config) -> list[str]:
    """The TLS files a configuration names that do not exist (``key=path``)."""
    tls = json.loads(config.get_json("transport/link/tls")) or {}
    return [f"{key}={tls[key]}" for key in TLS_FILES
            if tls.get(key) and not Path(str(tls[key])).is_file()]


def explain_session_error(options: ZenohOptions, exc: BaseException) -> str:
    """One line: what failed, the endpoints tried and the flag that changes them."""
    text = zenoh_error_text(exc)
    lowered = text.lower()
    built = options.build()
    connect, listen = _endpoints(built, "connect"), _endpoints(built, "listen")
    where = f" (config {options.config_file})" if options.config_file else ""
    tried = ", ".join(connect) or "the configured endpoints"
    listening = ", ".join(listen) or "the configured endpoints"
    if "unable to connect" in lowered:
        return (f"cannot reach a Zenoh router at {tried}{where}: nothing answers there; "
                "start the router, or point --connect at it")
    if any(word in lowered for word in ("certificate", "tls", "pem", "private key")):
        return f"cannot set up TLS{where}: {text}; check the certificate paths in --config"
    if "address already in use" in lowered:
        return (f"cannot listen on {listening}{where}: the port is already in use; stop what "
                "holds it or choose another with --listen")
    if "can not create a new" in lowered or "listener" in lowered:
        return f"cannot listen on {listening}{where}: {text}; choose another with --listen"
    return f"cannot open the Zenoh session ({options.describe()}): {text}"


def open_session(options: ZenohOptions, logger: logging.Logger, attempts: int = 20,
                 delay_s: float = 0.25) -> zenoh.Session:
    """Open a session; a client retries while its router is not yet up.  Raises
    :class:`SessionError` with a one-line explanation when it cannot."""
    try:
        config = options.build()
    except (zenoh.ZError, ValueError, OSError) as exc:
        source = f" {options.config_file}" if options.config_file else ""
        raise SessionError(f"invalid Zenoh configuration{source}: {zenoh_error_text(exc)}"
                           ) from None
    missing = missing_tls_files(config)
    if missing:
        raise SessionError(f"missing TLS file(s) {', '.join(missing)} named by "
                           f"{options.config_file or 'the Zenoh configuration'}; make them with "
                           "deploy/secure/make_certs.py or fix the paths")
    last: Exception | None = None
    for attempt in range(attempts):
        try:
            session = zenoh.open(config)
            if options.mode == "client":
                watch_routers(session, logger)
            return session
        except zenoh.ZError as exc:
            last = exc
            if "unable to connect" not in str(exc).lower():
                break  # not a router that is still starting: retrying will not help
            if attempt == 0:
                logger.info("zenoh: %s; retrying", zenoh_error_text(exc))
            time.sleep(delay_s)
    assert last is not None
    raise SessionError(explain_session_error(options, last))


def port_open(host: str, port: int, timeout: float = 0.2) -> bool:
    """Whether something accepts TCP connections at host:port (a cheap 'is a viewer there')."""
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False
