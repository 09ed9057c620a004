"""Secure by default across hosts: no plain (unauthenticated, unencrypted) link off the host.

A plain ``tcp/``, ``udp/`` or ``ws/`` endpoint lets anyone on the network publish a building's
state or the leader's plan.  Every program of the campus (agent, meter, console, router) checks
its session's endpoints, from the command line and from its ``--config`` file, before it opens
the session: a plain endpoint whose host is not loopback is refused (exit 2, one line) unless
the operator says ``--insecure``.  Loopback (127.0.0.0/8, ::1, ``localhost``) stays allowed:
a campus on one host, the tests and ``deploy/launch.py``.  ``tls/`` and ``quic/`` endpoints
(the secure profile of ``deploy/secure/``) are always allowed.
"""

from __future__ import annotations

import ipaddress
import json
import sys
from collections.abc import Iterable

import zenoh

PLAIN_PROTOCOLS = ("tcp", "udp", "ws")
LOOPBACK_NAMES = ("localhost", "localhost.localdomain", "ip6-localhost")


def endpoint_host(endpoint: str) -> tuple[str, str]:
    """(protocol, host) of ``proto/host:port[?config][#metadata]``; host without brackets."""
    protocol, _, rest = endpoint.partition("/")
    address = rest.split("?", 1)[0].split("#", 1)[0]
    if address.startswith("["):  # [::1]:7447
        return protocol.lower(), address[1:].split("]", 1)[0]
    host = address.rsplit(":", 1)[0] if ":" in address else address
    return protocol.lower(), host


def is_loopback(host: str) -> bool:
    if host.lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to anything


def plain_remote(endpoints: Iterable[str]) -> list[str]:
    """The endpoints that would carry campus traffic in the clear off this host."""
    found = []
    for endpoint in endpoints:
        protocol, host = endpoint_host(endpoint)
        if protocol in PLAIN_PROTOCOLS and not is_loopback(host):
            found.append(endpoint)
    return found


def config_endpoints(config: zenoh.Config) -> list[str]:
    """``connect`` and ``listen`` endpoints of a built session configuration."""
    found: list[str] = []
    for key in ("connect/endpoints", "listen/endpoints"):
        try:
            value = json.loads(config.get_json(key))
        except (zenoh.ZError, ValueError):
            continue
        if isinstance(value, list):  # a per-mode map ({router: [...], ...}) is not used here
            found += [str(v) for v in value]
        elif isinstance(value, dict):
            found += [str(v) for vs in value.values() if isinstance(vs, list) for v in vs]
    return found


def refusal(endpoints: list[str]) -> str:
    return (f"error: refusing plain {', '.join(endpoints)}: unauthenticated and "
            "unencrypted off this host; use the mTLS profile (deploy/secure/make_certs.py, "
            "--config DIR/<id>.json5, docs/deploy.md) or pass --insecure on a trusted network")


def require_secure(config: zenoh.Config, insecure: bool) -> None:
    """Exit 2 with one line when ``config`` uses a plain endpoint off the host, unless
    ``insecure``."""
    if insecure:
        return
    bad = plain_remote(config_endpoints(config))
    if bad:
        print(refusal(bad), file=sys.stderr)
        raise SystemExit(2)
