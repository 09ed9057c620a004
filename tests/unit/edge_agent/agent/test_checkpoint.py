"""The observer checkpoint a restarted agent resumes from (``ConsensusCore.checkpoint`` /
``restore``)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from edge_agent.checkpoint import (
    ObserverCheckpointFile,
    load_observer,
    save_observer,
)
from edge_agent.core.consensus import ConsensusCore, ObserverCheckpoint, PlanReference, initial_row
from edge_agent.core.modes import get_mode
from leader_console.simulation.simulate import Campus


def test_observer_checkpoint_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "x.observer"
    save_observer(path, ObserverCheckpoint(bias=(-3.25e-6,), samples=41))
    assert json.loads(path.read_text()) == {"bias": -3.25e-6, "samples": 41}
    assert load_observer(path) == ObserverCheckpoint(bias=(-3.25e-6,), samples=41)


@pytest.mark.parametrize("content", ['{"bias": 0.5, "samples": 3}', '{"bias": 0.0}',
                                     '{"bias": NaN, "samples": 1}', '{"bias": 0, "samples": -1}',
                                     '[1, 2]', "not json"])
def test_unusable_observer_checkpoint_is_a_value_error(tmp_path: Path, content: str) -> None:
    path = tmp_path / "x.observer"
    path.write_text(content)
    with pytest.raises(ValueError):
        load_observer(path)


def _core(campus: Campus, index: int) -> ConsensusCore:
    params = campus.params
    model = params.subset([index])
    edges = campus.graph.in_edges([index])
    return ConsensusCore(model, edges, get_mode("meter"), campus.control,
                         source_ramp_limit=params.ramp_limit[campus.graph.source_index([index])],
                         campus_size=len(params))


def test_restored_core_continues_as_the_one_that_saved(campus: Campus, tmp_path: Path) -> None:
    """A core restored from a checkpoint (with ε̂ from the current reading) computes the same
    ramps as one that ran on, when the running one's ε̂ equals that reading."""
    index = 3
    model = campus.params.subset([index])
    temperature = model.setpoint + 0.2
    power = np.array([150.0])
    comfort = model.comfort_index(temperature)
    edges = len(campus.graph.in_edges([index]).sources)
    rows = np.array([initial_row(float(comfort[0]))] * edges)
    running = _core(campus, index)
    for _ in range(5):
        running.step(temperature, power, 30.0, rows, PlanReference())
    file = ObserverCheckpointFile(tmp_path / "B3.observer", logging.getLogger("test"))
    file.save(running)
    assert running.checkpoint().samples == 5
    restored = _core(campus, index)
    file.restore(restored, float(comfort[0]), float(power[0]))
    assert restored.checkpoint() == running.checkpoint()
    running.power_observer.comfort_estimate = comfort.copy()  # what restore takes from the reading
    for _ in range(3):
        a = running.step(temperature, power, 30.0, rows, PlanReference())
        b = restored.step(temperature, power, 30.0, rows, PlanReference())
        assert_allclose(b.ramp, a.ramp, rtol=0, atol=0)
        assert_allclose(b.shared, a.shared, rtol=0, atol=0)


def test_missing_checkpoint_leaves_a_first_start(campus: Campus, tmp_path: Path) -> None:
    core = _core(campus, 1)
    ObserverCheckpointFile(tmp_path / "none.observer", logging.getLogger("test")).restore(
        core, 0.5, 100.0)
    assert core.checkpoint() == ObserverCheckpoint(bias=(0.0,), samples=0)
    assert not core.started
