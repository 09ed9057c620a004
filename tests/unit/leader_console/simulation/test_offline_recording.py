"""The offline recording of a simulation holds the values the simulator used, read back with
Rerun's own reader (``rerun.chunk.RrdReader``; no part of rerun is mocked).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from campus_time import scenario_schedule
from numpy.testing import assert_allclose
from rerun.chunk import RrdReader

from edge_agent.dashboard import schema as d
from leader_console.simulation.recording import (
    read_scalar_series,
    write_simulation_rrd,
)
from leader_console.simulation.simulate import Campus, SimulationOptions, simulate


@pytest.fixture(autouse=True)
def rerun_on(monkeypatch: pytest.MonkeyPatch) -> None:
    """conftest switches Rerun off (RERUN=off) for every other test; these need it on."""
    monkeypatch.delenv("RERUN", raising=False)
    monkeypatch.setenv("RERUN_ANALYTICS", "0")


# (a) -----------------------------------------------------------------------------------------
def test_simulation_recording_holds_the_values_the_simulator_used(
        campus: Campus, tmp_path: Path) -> None:
    result = simulate(campus, scenario_schedule("A"),
                      SimulationOptions(mode="meter-campus", lead_s=300, tail_s=300))
    path = write_simulation_rrd(result, tmp_path / "a.rrd", scenario="A")
    series = read_scalar_series(path)
    params = campus.params
    for i, building in enumerate(result.ids):
        expected = {
            d.POWER: result.power[:, i], d.COMFORT_TRUE: result.comfort_index[:, i],
            d.COMFORT_MEASURED: params.comfort_index(result.measured_temperature)[:, i],
            d.TEMPERATURE: result.measured_temperature[:, i], d.RAMP: result.ramp[:, i],
            d.CONSENSUS_ESTIMATE[0]: result.consensus_estimate[:, i, 0],
            d.OBSERVER_ERROR[1]: result.observer_error[:, i, 1],
            d.BAND_HIGH: np.full(len(result.time), params.setpoint[i] + params.tolerance[i])}
        for leaf, values in expected.items():
            times, recorded = series[d.building_path(building, leaf)]
            assert_allclose(times, result.time, atol=1e-6)
            assert_allclose(recorded, values, rtol=1e-12, atol=0.0)
    times, commitment = series[d.CAMPUS_COMMITMENT]
    assert_allclose(commitment, result.commitment)
    assert commitment.max() == pytest.approx(300.0)
    reduction = series[d.CAMPUS_REDUCTION][1]
    power = series[d.CAMPUS_POWER][1]
    assert_allclose(power, result.power.sum(axis=1))
    assert_allclose(series[d.CAMPUS_BASELINE][1] - power, reduction)
    reader = RrdReader(path)
    assert reader.blueprints(), "the blueprint travels with the recording"
    events = [c for c in reader.stream() if c.entity_path == "/" + d.CAMPUS_EVENTS]
    assert sum(c.num_rows for c in events) == len(result.schedule.changes) + 2
