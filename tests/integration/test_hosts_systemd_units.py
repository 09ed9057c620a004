"""The systemd units parse: ``systemd-analyze verify`` on each, pointed at this venv's scripts.

systemd older than 254 does not know ``RestartSteps``/``RestartMaxDelaySec`` and says so (the
units document it); anything else it reports fails the test."""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from support import ROOT

pytestmark = pytest.mark.integration

UNITS = {"edge-agent@.service": "edge-agent@B1.service",
         "campus-dr-router@.service": "campus-dr-router@router-1.service",
         "campus-dr-meter.service": "campus-dr-meter.service",
         "campus-dr-ven.service": "campus-dr-ven.service"}
KNOWN_NEWER = ("Unknown key 'RestartSteps'", "Unknown key 'RestartMaxDelaySec'")


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze")
@pytest.mark.parametrize("unit", sorted(UNITS))
def test_unit_verifies(tmp_path: Path, unit: str) -> None:
    venv = Path(sys.executable).parent.parent
    text = (ROOT / "deploy" / "systemd" / unit).read_text()
    text = text.replace("/opt/campus-dr/venv", str(venv))
    (tmp_path / unit).write_text(text)
    result = subprocess.run(["systemd-analyze", "verify", "--man=no", UNITS[unit]],
                            cwd=tmp_path, capture_output=True, text=True, timeout=60,
                            check=False)
    problems = [line for line in (result.stdout + result.stderr).splitlines()
                if line.strip() and not any(k in line for k in KNOWN_NEWER)]
    assert not problems, problems
    if unit == "campus-dr-ven.service":  # an asyncio service: restarted whatever ended it
        assert "Restart=always" in text and "StateDirectory=campus-dr" in text
    else:
        assert "Type=notify" in text and "WatchdogSec=" in text and "Restart=on-failure" in text
    exec_start = next(line for line in text.splitlines() if line.startswith("ExecStart="))
    # one time law: no unit passes a clock (tick k is at UTC k·h on every host)
    assert "--epoch" not in exec_start and "--start" not in exec_start
    if unit != "campus-dr-router@.service":  # their durable state where the programs look
        assert "StateDirectory=campus-dr" in text
        assert "Environment=CAMPUS_DR_STATE=%S/campus-dr" in text
    if unit == "campus-dr-meter.service":  # the deployed campus keeps its own history
        assert exec_start.split()[-2:] == ["--history", "$METRICS_FLAGS"]


def test_the_meter_units_history_is_where_settle_looks(tmp_path: Path) -> None:
    """``campus-meter --history`` (no file), as the unit runs it, keeps the history as
    <campus>-meter.sqlite in $CAMPUS_DR_STATE, which ``leader-console settle`` reads."""
    state = tmp_path / "state"
    env = {**os.environ, "CAMPUS_DR_STATE": str(state)}
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    result = subprocess.run(
        [sys.executable, "-m", "edge_agent.cli.meter", "--history", "--duration", "120",
         # the clock starts 16:00 three wall seconds from now: the meter is up by then even on
         # a loaded machine (at 60x a second late would lose the 16:00 minute)
         "--time-scale", "60", "--start", "2026-07-15T16:00",
         "--epoch", repr(time.time() + 3.0), "--insecure",
         "--zenoh-mode", "peer", "--listen", f"tcp/127.0.0.1:{port}"],
        env=env, capture_output=True, text=True, timeout=60, check=False, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    settle = subprocess.run([sys.executable, "-m", "leader_console.cli", "settle",
                             "2026-07-15", "16:00-16:01"],
                            env=env, capture_output=True, text=True, timeout=60, check=False,
                            cwd=ROOT)
    history = state / "ucr-campus-meter.sqlite"
    assert history.exists()
    # settle opened that file: it holds the minutes the meter ran (no building, so no power
    # yet; from a few minutes before 16:00, the clock's three wall seconds before the epoch),
    # not the hours before 16:00 that the baseline's adjustment needs
    assert re.search(rf"{re.escape(str(history))} holds 2026-07-15 (15:5\d|16:00) PDT to "
                     r"2026-07-15 16:0\d PDT", settle.stderr), settle.stderr
    assert "the event needs 2026-07-15 1" in settle.stderr, settle.stderr
