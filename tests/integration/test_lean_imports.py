"""Issue 23: an agent pays only for what it uses.  In a fresh interpreter, the agent's modules
load none of the costly libraries; each comes in with the flag that needs it."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from support import ROOT

pytestmark = pytest.mark.integration

COSTLY = ("rerun", "matplotlib", "bacpypes3", "pymodbus", "openleadr", "aiohttp",
          "prometheus_client", "holidays", "pyarrow", "scipy")


def loaded_after(code: str) -> set[str]:
    """The COSTLY libraries in ``sys.modules`` after ``code`` runs in a fresh interpreter."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(m for m in {COSTLY!r} " \
            "if m in sys.modules)))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          check=True, cwd=ROOT, timeout=120)
    return set(json.loads(done.stdout.splitlines()[-1]))


@pytest.mark.parametrize("module", ["edge_agent.agent", "edge_agent.cli.agent",
                                    "edge_agent.cli.meter", "edge_agent.cli.router"])
def test_the_programs_load_no_costly_library(module: str) -> None:
    assert loaded_after(f"import {module}") == set()


def test_each_library_comes_with_its_flag() -> None:
    assert loaded_after("import edge_agent.dashboard_feed") == {"rerun", "pyarrow"}  # its own
    assert loaded_after("import edge_agent.bms.open_plant") == {"bacpypes3", "pymodbus"}
    assert loaded_after("import edge_agent.net.metrics") == {"prometheus_client"}


def test_a_noiseless_simulated_building_loads_no_random_generator() -> None:
    """numpy.random (2.6 MB of an agent) comes only with a noisy sensor."""
    code = """
import sys
from edge_agent.config.campus import load_campus
from edge_agent.core.thermal import AmbientProfile, BuildingParameters, TemperatureSensor
from edge_agent.plant.simulated import SimulatedPlant
campus = load_campus()
params = BuildingParameters.from_config(campus.buildings).subset([1])
for noise in (0.0, 0.05):
    plant = SimulatedPlant(params, AmbientProfile.of_campus(campus), TemperatureSensor(noise),
                           initial_time_s=0.0)
    plant.read(60.0)
    print(noise, "numpy.random" in sys.modules)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, cwd=ROOT, timeout=120)
    assert done.stdout.split() == ["0.0", "False", "0.05", "True"], done.stdout + done.stderr
