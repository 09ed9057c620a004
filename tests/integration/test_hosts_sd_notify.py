"""systemd's notification protocol from real processes: the agent and the router say READY=1,
WATCHDOG=1 (the agent after its ticks, the router every second) and STOPPING=1 on a socket
bound like systemd's ``$NOTIFY_SOCKET``."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest
from campus_time import at, iso
from support import PY, ROUTER, processes, start_router

from edge_agent.net.session import free_port

pytestmark = pytest.mark.integration


def _messages(sock: socket.socket, until: float, most: int = 10**6) -> list[str]:
    received: list[str] = []
    while time.time() < until:
        sock.settimeout(max(0.01, until - time.time()))
        try:
            received.append(sock.recv(4096).decode())
        except TimeoutError:
            break
        if received[-1] == "STOPPING=1" or len(received) >= most:
            break
    return received


@pytest.mark.exclusive  # asserts on wall-clock timing
def test_agent_notifies_ready_watchdog_per_tick_and_stopping(tmp_path: Path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    path = tmp_path / "notify"
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as server, \
            processes(tmp_path) as procs:
        server.bind(str(path))
        start_router(procs, [endpoint])
        env = {**os.environ, "NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "1000000"}
        epoch = time.time() + 4.0
        procs.children["B5"] = subprocess.Popen(
            [PY, "-m", "edge_agent.cli.agent", "--building", "B5", "--connect", endpoint,
             "--time-scale", "50", "--epoch", repr(epoch), "--start", iso(at("16:00")),
             "--duration", "100", "--plant-state", str(tmp_path / "B5.plant.json")],
            env=env, stdin=subprocess.DEVNULL,
            stdout=(tmp_path / "B5.log").open("wb"), stderr=subprocess.STDOUT)
        received = _messages(server, time.time() + 40.0)
        assert procs.children["B5"].wait(20) == 0, procs.log("B5")
    assert received[0].startswith("READY=1\nSTATUS=B5: session open"), received
    assert received[-1] == "STOPPING=1", received
    watchdogs = received.count("WATCHDOG=1")
    # 20 ticks in 2 s of wall time, at most one ping per 0.1 s (a tenth of WatchdogSec)
    assert 8 <= watchdogs <= 21, received
    assert (tmp_path / "B5.plant.json").exists()  # --plant-state, as the unit passes it


@pytest.mark.exclusive  # asserts on wall-clock timing
def test_router_notifies_ready_and_watchdog(tmp_path: Path) -> None:
    path = tmp_path / "notify"
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as server:
        server.bind(str(path))
        process = subprocess.Popen(
            [*ROUTER, "--listen", f"tcp/127.0.0.1:{free_port()}"],
            env={**os.environ, "NOTIFY_SOCKET": str(path)},
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            first = _messages(server, time.time() + 20.0, most=1)
            time.sleep(2.5)
            process.send_signal(signal.SIGTERM)
            rest = _messages(server, time.time() + 10.0)
            assert process.wait(10) == 0
        finally:
            if process.poll() is None:
                process.kill()
    assert first and first[0].startswith("READY=1"), first
    assert rest.count("WATCHDOG=1") >= 1 and rest[-1] == "STOPPING=1", rest
