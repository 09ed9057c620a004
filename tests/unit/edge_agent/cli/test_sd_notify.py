"""sd_notify over a real AF_UNIX datagram socket, as systemd listens on it."""

from __future__ import annotations

import os
import socket
import uuid
from pathlib import Path

from edge_agent.cli.lifecycle import Notifier, socket_address


def _receive(sock: socket.socket) -> str:
    sock.settimeout(2.0)
    return sock.recv(4096).decode()


def test_ready_watchdog_stopping_reach_the_socket(tmp_path: Path) -> None:
    path = tmp_path / "notify"
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as server:
        server.bind(str(path))
        notifier = Notifier.from_env({"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "30000000",
                                      "WATCHDOG_PID": str(os.getpid())})
        assert notifier.enabled and notifier.watchdog_s == 30.0
        assert notifier.ready("B1 following")
        assert _receive(server) == "READY=1\nSTATUS=B1 following"
        assert notifier.watchdog()
        assert _receive(server) == "WATCHDOG=1"
        assert not notifier.watchdog()  # within a tenth of the interval: not sent again
        assert notifier.stopping()
        assert _receive(server) == "STOPPING=1"


def test_abstract_socket_address() -> None:
    name = f"@campus-dr-test-{uuid.uuid4().hex}"
    assert socket_address(name) == b"\0" + name[1:].encode()
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as server:
        server.bind(socket_address(name))
        assert Notifier.from_env({"NOTIFY_SOCKET": name}).watchdog()
        assert _receive(server) == "WATCHDOG=1"


def test_without_systemd_every_call_is_a_no_op(tmp_path: Path) -> None:
    notifier = Notifier.from_env({})
    assert not notifier.enabled
    assert not notifier.ready() and not notifier.watchdog() and not notifier.stopping()
    # another process's watchdog (WATCHDOG_PID not ours) is not ours to feed
    other = Notifier.from_env({"NOTIFY_SOCKET": str(tmp_path / "x"), "WATCHDOG_USEC": "1000",
                               "WATCHDOG_PID": "1"})
    assert other.watchdog_s is None
    # a socket nobody listens on: False, never an exception
    assert not other.ready()
