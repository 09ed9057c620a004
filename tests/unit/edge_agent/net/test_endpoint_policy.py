"""Secure by default: which endpoints are refused without --insecure."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from edge_agent.cli.args import add_zenoh_arguments, zenoh_options
from edge_agent.net.endpoint_policy import endpoint_host, plain_remote

ROOT = Path(__file__).resolve().parents[4]


@pytest.mark.parametrize(("endpoint", "expected"), [
    ("tcp/127.0.0.1:7447", ("tcp", "127.0.0.1")),
    ("tcp/[::1]:7447", ("tcp", "::1")),
    ("TLS/campus-router.local:7447?iface=eth0#x", ("tls", "campus-router.local")),
    ("udp/10.0.0.1:7447", ("udp", "10.0.0.1")),
])
def test_endpoint_host(endpoint: str, expected: tuple[str, str]) -> None:
    assert endpoint_host(endpoint) == expected


def test_only_plain_endpoints_off_loopback_are_flagged() -> None:
    endpoints = ["tcp/127.0.0.1:7447", "tcp/127.3.4.5:1", "tcp/[::1]:7447", "tcp/localhost:7447",
                 "tls/10.0.0.1:7447", "quic/10.0.0.1:7447", "tcp/10.0.0.1:7447",
                 "tcp/0.0.0.0:7447", "udp/192.168.1.2:7447", "ws/campus-router.local:8000",
                 "tcp/[fe80::1]:7447"]
    assert plain_remote(endpoints) == endpoints[6:]


def _parse(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_zenoh_arguments(parser)
    return parser.parse_args(list(argv))


def test_zenoh_options_exit_2_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        zenoh_options(_parse("--connect", "tcp/10.1.2.3:7447"))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "tcp/10.1.2.3:7447" in err and "--insecure" in err


def test_config_file_endpoints_are_checked_too(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):  # deploy/zenoh/client.json5: plain tcp to the router
        zenoh_options(_parse("--config", str(ROOT / "deploy" / "zenoh" / "client.json5")))
    assert "tcp/campus-router.local:7447" in capsys.readouterr().err


def test_loopback_tls_and_insecure_pass() -> None:
    assert zenoh_options(_parse()).connect is None  # default: tcp/127.0.0.1:7447
    assert zenoh_options(_parse("--connect", "tls/10.1.2.3:7447")).connect == \
        ["tls/10.1.2.3:7447"]
    assert zenoh_options(_parse("--connect", "tcp/10.1.2.3:7447", "--insecure")).connect == \
        ["tcp/10.1.2.3:7447"]
