"""Programs that cannot reach their router, or whose port is taken, exit with one line."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from edge_agent.net.session import free_port

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=60,
                          cwd=ROOT, check=False)


def error_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if "ERROR" in line or "leader-console:" in line]


def test_console_without_router_says_which_endpoint_in_one_line() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    done = run("-m", "leader_console.cli", "status", "--connect", endpoint, "--wait", "1")
    assert done.returncode == 5
    assert "Traceback" not in done.stderr and ".rs:" not in done.stderr
    assert done.stderr.strip().count("\n") == 0, done.stderr
    assert endpoint in done.stderr and "--connect" in done.stderr


def test_agent_without_router_exits_non_zero_with_one_error_line() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    done = run("-m", "edge_agent.cli.agent", "--building", "B1", "--connect", endpoint,
               "--duration", "5")
    assert done.returncode == 1
    lines = error_lines(done.stderr)
    assert len(lines) == 1 and endpoint in lines[0] and "--connect" in lines[0], done.stderr
    assert "Traceback" not in done.stderr


def test_router_on_a_port_in_use_says_so() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    first = subprocess.Popen([sys.executable, "-m", "edge_agent.cli.router", "--listen", endpoint],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    try:
        assert first.stdout is not None and first.stdout.readline().startswith(b"READY")
        done = run("-m", "edge_agent.cli.router", "--listen", endpoint)
        assert done.returncode == 1
        lines = error_lines(done.stderr)
        assert len(lines) == 1 and "already in use" in lines[0] and endpoint in lines[0]
    finally:
        first.terminate()
        first.wait(10)


def test_unreadable_campus_file_is_one_line(tmp_path: Path) -> None:
    done = run("-m", "leader_console.cli", "plan", "--campus", str(tmp_path / "nope.toml"))
    assert done.returncode == 2 and "no such campus file" in done.stderr
    assert done.stderr.strip().count("\n") == 0
