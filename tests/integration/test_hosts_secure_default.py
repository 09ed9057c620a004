"""Secure by default: every program refuses a plain endpoint off the host, in one line."""

from __future__ import annotations

import subprocess
import sys

import pytest
from support import ROOT

pytestmark = pytest.mark.integration

PY = sys.executable
REMOTE = "tcp/10.11.12.13:7447"  # never reached: the check comes before any connection
PROGRAMS = {
    "edge-agent": [PY, "-m", "edge_agent.cli.agent", "--building", "B1", "--connect", REMOTE],
    "meter": [PY, "-m", "edge_agent.cli.meter", "--connect", REMOTE],
    "leader-console status": [PY, "-m", "leader_console.cli", "status", "--connect", REMOTE],
    "router": [PY, "-m", "edge_agent.cli.router", "--listen", "tcp/0.0.0.0:7447"],
    "edge-agent with the plain config file": [
        PY, "-m", "edge_agent.cli.agent", "--building", "B1", "--config",
        str(ROOT / "deploy" / "zenoh" / "client.json5")],
}


@pytest.mark.parametrize("program", sorted(PROGRAMS))
def test_plain_endpoint_off_the_host_is_refused(program: str) -> None:
    result = subprocess.run(PROGRAMS[program], capture_output=True, text=True, timeout=60,
                            cwd=ROOT, check=False)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stderr
    assert len(lines) == 1, lines
    assert lines[0].startswith("error: refusing plain tcp/") and "--insecure" in lines[0]
    assert "Traceback" not in result.stderr
