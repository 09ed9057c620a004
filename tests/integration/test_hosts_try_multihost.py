"""docs/deploy.md's script, as a new user runs it: a secure campus over network namespaces
(two meshed mTLS routers, three agent hosts, an operations host with the meter, the console and
one Rerun viewer) delivers Scenario A within 2 %, and every agent host streams to the viewer."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from support import ROOT

pytestmark = pytest.mark.integration


@pytest.mark.skipif(os.geteuid() != 0, reason="network namespaces need root")
def test_try_multihost_passes(tmp_path: Path) -> None:
    # 100x (the script's default is 50x): the same campus in half the wall time
    result = subprocess.run([sys.executable, "-m", "deploy.try_multihost",
                             "--keep", str(tmp_path), "--time-scale", "100"],
                            capture_output=True, text=True, timeout=600, cwd=ROOT, check=False)
    summary = [line for line in result.stdout.splitlines() if line.startswith('{"rms_error')]
    print(summary)
    # the failed checks and the results first: a long log's tail may not reach them
    verdict = [line for line in result.stdout.splitlines()
               if line.lstrip().startswith(("FAIL", "campus reduction", "host-"))]
    assert result.returncode == 0, "\n".join([*verdict, *summary, result.stderr[-2000:],
                                               result.stdout[-3000:]])
    checks = json.loads(summary[-1])["checks"]
    assert checks["plain tcp refused"] and checks["Scenario A within 2 %"]
    assert all(checks[f"host-{h} streamed to the viewer"] for h in "abc")
    assert not any(line.startswith("cdr-") for line in subprocess.run(
        ["ip", "netns", "list"], capture_output=True, text=True, check=False).stdout.splitlines()
                   if tmp_path.name in line)


@pytest.mark.skipif(os.geteuid() != 0, reason="network namespaces need root")
def test_try_multihost_real_time_with_the_units_commands(tmp_path: Path) -> None:
    """The units' own ExecStart= (no clock argument), started one by one at real time: all up
    with no problem, a 50 kW minute delivered within 5 %, the meter's history complete."""
    result = subprocess.run([sys.executable, "-m", "deploy.try_multihost", "--real-time",
                             "--keep", str(tmp_path)],
                            capture_output=True, text=True, timeout=400, cwd=ROOT, check=False)
    print(result.stdout[-3000:])
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    checks = json.loads([line for line in result.stdout.splitlines()
                         if line.startswith('{"checks')][-1])["checks"]
    assert checks == {"plain tcp refused": True, "status --check finds no problem": True,
                      "plan accepted": True, "50 kW delivered within 5 %": True,
                      "meter history complete since all were up": True}
    shown = [line for line in result.stdout.splitlines() if "edge-agent --campus" in line]
    assert len(shown) == 6  # each agent ran its unit's command: no clock argument
    assert not any(flag in line for line in shown for flag in ("--epoch", "--start",
                                                                "--time-scale"))
