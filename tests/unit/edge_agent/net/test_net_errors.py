"""What a user reads when a Zenoh session cannot be opened: one line naming what to change."""

from __future__ import annotations

import json
from pathlib import Path

from edge_agent.net.session import (
    ZenohOptions,
    explain_session_error,
    missing_tls_files,
    zenoh_error_text,
)

RUST = "Unable to connect to any of [Single(tcp/10.0.0.9:7447)]!  at /root/.cargo/z/src/x.rs:447."


def test_zenoh_errors_lose_their_rust_source_location() -> None:
    assert zenoh_error_text(RuntimeError(RUST)) == \
        "Unable to connect to any of [Single(tcp/10.0.0.9:7447)]!"


def test_an_unreachable_router_names_the_endpoint_and_the_flag() -> None:
    options = ZenohOptions(mode="client", connect=["tcp/10.0.0.9:7447"])
    line = explain_session_error(options, RuntimeError(RUST))
    assert "tcp/10.0.0.9:7447" in line and "--connect" in line and "\n" not in line
    assert ".rs" not in line


def test_a_port_in_use_names_the_listen_endpoint() -> None:
    options = ZenohOptions(mode="router", listen=["tcp/127.0.0.1:7447"], connect=[])
    error = RuntimeError("Can not create a new TCP listener bound to tcp/127.0.0.1:7447: "
                         "[127.0.0.1:7447: Address already in use (os error 98) at a/b.rs:61.]")
    line = explain_session_error(options, error)
    assert "tcp/127.0.0.1:7447" in line and "already in use" in line and "--listen" in line


def test_missing_tls_files_are_listed_by_key(tmp_path: Path) -> None:
    ca = tmp_path / "ca.pem"
    ca.write_text("-----BEGIN CERTIFICATE-----\n")
    config = tmp_path / "client.json5"
    config.write_text(json.dumps({"transport": {"link": {"tls": {
        "root_ca_certificate": str(ca), "connect_certificate": str(tmp_path / "B1.pem"),
        "connect_private_key": str(tmp_path / "B1.key")}}}}))
    built = ZenohOptions(mode="client", config_file=config).build()
    assert missing_tls_files(built) == [f"connect_private_key={tmp_path / 'B1.key'}",
                                        f"connect_certificate={tmp_path / 'B1.pem'}"]
