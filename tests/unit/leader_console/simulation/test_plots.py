"""Figures of a short simulated event: five PNGs that exist, decode and are not blank."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from campus_time import CALENDAR, at, scenario_schedule
from matplotlib import image

from edge_agent.config.campus import load_campus
from edge_agent.core.schedule import CommitmentSchedule
from leader_console.simulation.plots import FIGURE_NAMES, scenario_name, thin, write_figures
from leader_console.simulation.simulate import Campus, SimulationOptions, SimulationResult, simulate

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def short_result() -> SimulationResult:
    campus = Campus.from_config(load_campus())
    schedule = CommitmentSchedule.request(300.0, at("16:00"), 600.0, ramp_s=120.0)
    return simulate(campus, schedule, SimulationOptions(
        mode="meter-campus", sensor_noise=0.01, quantization=0.0, seed=0,
        lead_s=300.0, tail_s=300.0))


def test_write_figures_writes_five_nonblank_pngs(short_result: SimulationResult,
                                                  tmp_path: Path) -> None:
    paths = write_figures(short_result, tmp_path / "figures")
    assert [p.name for p in paths] == list(FIGURE_NAMES)
    for path in paths:
        assert path.is_file()
        assert path.read_bytes()[:8] == PNG_SIGNATURE
        assert 10_000 < path.stat().st_size < 2_000_000, path
        pixels = np.asarray(image.imread(path))
        assert pixels.ndim == 3 and pixels.shape[0] >= 300 and pixels.shape[1] >= 600
        assert float(pixels[..., :3].var()) > 0.0, f"{path.name} is blank"


def test_scenario_is_recognised_for_titles() -> None:
    assert scenario_name(scenario_schedule("B"), CALENDAR) == "B"
    assert scenario_name(CommitmentSchedule.request(1.0, 0.0, 60.0), CALENDAR) is None


def test_thin_keeps_the_extremes_of_a_chattering_signal() -> None:
    time = np.arange(10_001, dtype=np.float64)
    values = np.where(time % 2 == 0, 1.0, -1.0)
    values[4321] = 7.0
    t, v = thin(time, values, points=500)
    assert len(t) <= 502
    assert np.all(np.diff(t) > 0)
    assert v.max() == 7.0 and v.min() == -1.0
    assert t[0] == 0.0
    short = np.arange(10, dtype=np.float64)
    assert thin(short, short)[0] is short
