"""deploy/launch.py starts router, meter and six agents; stopping it stops all of them."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]


def children_of(pid: int) -> set[int]:
    found: set[int] = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        found |= {int(p) for p in text}
    return found


def test_launcher_stop_stops_every_process(tmp_path: Path) -> None:
    launcher = subprocess.Popen(
        [sys.executable, "-m", "deploy.launch", "--time-scale", "100",
         "--progress", "1", "--warmup", "4", "--record-dir", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT)
    try:
        assert launcher.stdout is not None
        lines = []
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline:
            line = launcher.stdout.readline()
            lines.append(line)
            if "6 agents  campus" in line:
                break
        else:
            raise AssertionError("".join(lines))
        started = children_of(launcher.pid)
        assert len(started) == 8, (started, lines)  # router, meter, six agents
        launcher.send_signal(signal.SIGTERM)
        code = launcher.wait(10)
        out = launcher.stdout.read()
    finally:
        if launcher.poll() is None:
            launcher.kill()
            launcher.wait()
    assert code == 130, out
    assert "every process the launcher started has exited" in out
    alive = [pid for pid in started if Path(f"/proc/{pid}").exists()
             and "zombie" not in Path(f"/proc/{pid}/status").read_text().lower()]
    assert alive == [], alive
