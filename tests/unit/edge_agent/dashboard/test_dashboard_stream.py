"""The dashboard stream to a file: what the console logs is what is read back with Rerun's own
reader (``rerun.chunk.RrdReader``; no part of rerun is mocked).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from rerun.chunk import RrdReader

from edge_agent.dashboard import schema as d
from edge_agent.dashboard.schema import CampusSnapshot
from edge_agent.dashboard.stream import DashboardStream
from leader_console.simulation.recording import (
    read_scalar_series,
)


@pytest.fixture(autouse=True)
def rerun_on(monkeypatch: pytest.MonkeyPatch) -> None:
    """conftest switches Rerun off (RERUN=off) for every other test; these need it on."""
    monkeypatch.delenv("RERUN", raising=False)
    monkeypatch.setenv("RERUN_ANALYTICS", "0")


@pytest.mark.filterwarnings("ignore:.*no footer")  # a live stream's file has no footer
def test_console_side_through_the_stream(tmp_path: Path) -> None:
    path = tmp_path / "console.rrd"
    with DashboardStream(recording_id="console", file_path=path) as stream:
        for k in range(20):
            stream.log(CampusSnapshot(campus_time=57600.0 + k, power=900.0 + k, baseline=1000.0,
                                      commitment=100.0, plan=(0.5, 1e-6),
                                      events=("plan v1: 0 → 100 kW",) if k == 0 else ()))
    series = read_scalar_series(path)
    assert_allclose(series[d.CAMPUS_REDUCTION][1], 100.0 - np.arange(20))
    assert_allclose(series[d.CAMPUS_PLAN[1]][1], 1e-6)
    events = [c for c in RrdReader(path).stream() if c.entity_path == "/" + d.CAMPUS_EVENTS]
    assert sum(c.num_rows for c in events) == 1
