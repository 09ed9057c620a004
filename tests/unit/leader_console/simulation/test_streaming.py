"""Streamed KPIs (``simulate(..., history="kpis")``) against those of the full histories."""

from __future__ import annotations

import numpy as np
import pytest
from campus_time import scenario_schedule
from kpi_compare import differences

from leader_console.simulation import streaming
from leader_console.simulation.kpi import event_kpis
from leader_console.simulation.simulate import (
    Outage,
    SimulationOptions,
    StreamedResult,
    simulate,
)
from leader_console.simulation.streaming import KpiStream
from leader_console.simulation.synthetic import synthetic_campus


@pytest.mark.parametrize("chunk_elements", [None, 7 * 24])
def test_streamed_kpis_equal_the_full_histories(chunk_elements: int | None,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """Scenario C with its recovery to the end, noisy sensors and a dropped building, in one
    chunk and in chunks of 7 steps (every boundary case: the event's first sample, the
    pre-event window, sign changes across chunks)."""
    if chunk_elements is not None:
        monkeypatch.setattr(streaming, "CHUNK_ELEMENTS", chunk_elements)
    campus = synthetic_campus(24, seed=3)
    schedule = scenario_schedule("C").scaled(2.0)  # 1 MW on a campus of about 3.6 MW
    options = SimulationOptions(sensor_noise=0.01, seed=1, step=30.0, outages=(
        Outage("B5", schedule.start_s + 1800.0, schedule.start_s + 2400.0),))
    full = simulate(campus, schedule, options)
    streamed = simulate(campus, schedule, options, history="kpis")
    assert isinstance(streamed, StreamedResult)
    kpis, streamed_kpis = event_kpis(full, "C"), event_kpis(streamed, "C")
    assert kpis["recovery"]["enabled"] and kpis["recovery"]["time_to_comfort_s"] > 3600.0
    assert None not in kpis["commitment"]["time_to_5pct_s"]
    assert kpis["actuation"]["input_sign_reversals_per_h"] > 0
    assert differences(kpis, streamed_kpis) == []
    np.testing.assert_array_equal(full.effective_commitment, streamed.effective_commitment)


def test_the_stream_keeps_no_buildings_by_steps_array() -> None:
    """For 2,000 buildings over 4,000 steps every array the stream holds is of a chunk
    (≤ CHUNK_ELEMENTS per series) or of the run's length or of the campus's size."""
    campus = synthetic_campus(2000, seed=0)
    schedule = scenario_schedule("C")
    times = schedule.start_s - 900.0 + 5.0 * np.arange(4000, dtype=np.float64)
    stream = KpiStream(campus.params, campus.graph, schedule, times, campus.ambient(times),
                       np.ones(2000, dtype=bool))
    arrays = {name: value for name, value in vars(stream).items()
              if isinstance(value, np.ndarray)}
    assert {"temperature", "power", "ramp", "estimate", "campus_reduction"} <= set(arrays)
    for name, value in arrays.items():
        assert value.size <= max(2 * streaming.CHUNK_ELEMENTS, 2 * 4000), name
    assert stream.rows * 2000 <= streaming.CHUNK_ELEMENTS < 4000 * 2000
