"""A user without a checkout: build the wheel, install it into a fresh venv with the lock's pins,
and run the console and the agent from a directory outside the repository on the embedded
default campus (issue: a non-editable install had no default campus); every program is an
installed script with ``--version`` and ``--help``."""

from __future__ import annotations

import json
import subprocess
import sys
import venv
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
# each installed program, and a flag its --help must show
PROGRAMS = {"edge-agent": "--building", "campus-meter": "--history",
            "campus-router": "--listen", "leader-console": "respond",
            "virtual-bms": "--bacnet-address", "campus-launch": "--plant",
            "campus-certs": "--router"}


def run(command: list[str], cwd: Path, timeout: float = 600.0) -> subprocess.CompletedProcess[str]:
    done = subprocess.run(command, cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          check=False)
    assert done.returncode in (0,), f"{command} exited {done.returncode}:\n{done.stderr[-3000:]}"
    return done


def test_the_installed_wheel_runs_on_its_embedded_campus(tmp_path: Path) -> None:
    dist = tmp_path / "dist"
    run([sys.executable, "-m", "build", "--wheel", "--outdir", str(dist), str(ROOT)], tmp_path)
    wheel = next(dist.glob("campus_dr-*.whl"))
    env = tmp_path / "venv"
    venv.create(env, with_pip=True)
    python = env / "bin" / "python"
    run([str(python), "-m", "pip", "install", "-q", "--no-compile", "-c",
         str(ROOT / "requirements" / "lock.txt"), str(wheel)], tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    bin_dir = env / "bin"

    simulated = json.loads(run([str(bin_dir / "leader-console"), "simulate", "--scenario", "A",
                                "--json"], elsewhere).stdout)
    assert simulated["commitment"]["peak_kw"] == 300.0
    assert simulated["commitment"]["rms_error_pct"] < 1.0  # the default mode meets Scenario A

    plan = run([str(bin_dir / "leader-console"), "plan", "--reduce", "300kW", "--for", "1h",
                "--start", "16:00"], elsewhere).stdout
    assert "feasible" in plan and "NOT FEASIBLE" not in plan
    assert "B0" in plan and "B5" in plan  # every building of Table 1 has its share

    help_text = run([str(bin_dir / "edge-agent"), "--help"], elsewhere).stdout
    assert "--building" in help_text
    # every long-running program is an installed script: no file of a checkout is run
    for program, flag in PROGRAMS.items():
        version = run([str(bin_dir / program), "--version"], elsewhere).stdout
        assert version.startswith(f"{program} (campus-dr) 0."), version
        assert flag in run([str(bin_dir / program), "--help"], elsewhere).stdout, program
    # the default campus is the package's own file, not a path into a checkout
    installed = run([str(python), "-c", "from edge_agent.config.campus import DEFAULT_CAMPUS, "
                     "load_campus; print(DEFAULT_CAMPUS); print(load_campus().name)"],
                    elsewhere).stdout.split()
    assert "site-packages" in installed[0] and installed[1] == "ucr-campus"
