"""The systemd units parse: ``systemd-analyze verify`` on each, pointed at this venv's scripts.

systemd older than 254 does not know ``RestartSteps``/``RestartMaxDelaySec`` and says so (the
units document it); anything else it reports fails the test."""

from __future__ import annotations

import shutil
import subprocess
import sys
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
