"""The leader's checkpoint: a resumed generator continues exactly where the lost one was."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest
from campus_time import at, scenario_schedule

from edge_agent.config.campus import load_campus
from edge_agent.core.thermal import BuildingParameters
from edge_agent.core.trajectory import TrajectoryGenerator
from edge_agent.leader_checkpoint import LeaderCheckpointFile, capture, resume

H = 5.0
T16 = at("16:00")
LOG = logging.getLogger("test")


def _generator(campus_loop: bool) -> TrajectoryGenerator:
    campus = load_campus()
    params = BuildingParameters.from_config(campus.buildings)
    return TrajectoryGenerator(scenario_schedule("A"), params, 0, H, campus_loop=campus_loop)


@pytest.mark.parametrize("campus_loop", [False, True])
def test_resumed_reference_equals_the_uninterrupted_one(tmp_path: Path, campus_loop: bool
                                                        ) -> None:
    times = [T16 - 600.0 + k * H for k in range(600)]
    kill, restart = 300, 340  # ticks: the checkpoint after tick 299, resumed at tick 340

    def meter(k: int) -> float | None:  # a campus meter, silent while the leader is down
        return None if kill <= k < restart else 1000.0 - 0.05 * k

    reference = _generator(campus_loop)
    expected = [reference.reference(t, campus_meter_kw=meter(k), ambient=30.0)
                for k, t in enumerate(times)]
    lost = _generator(campus_loop)
    store = LeaderCheckpointFile(tmp_path / "B0.plant.json.leader", "0123456789abcdef", LOG)
    for k in range(kill):
        lost.reference(times[k], campus_meter_kw=meter(k), ambient=30.0)
        store.save(capture(lost, 3, times[k], store.digest))
    saved = store.load()
    assert saved is not None and saved.plan_version == 3
    resumed = _generator(campus_loop)
    assert resume(resumed, saved, times[restart], H) == restart - kill
    for k in range(restart, len(times)):
        got = resumed.reference(times[k], campus_meter_kw=meter(k), ambient=30.0)
        assert got == expected[k], k
    assert expected[restart].commitment_kw == 300.0  # mid-event, not a trivial comparison
    assert abs(expected[restart].comfort_index - 0.5) > 0.005


def test_other_campus_or_broken_file_is_not_used(tmp_path: Path,
                                                  caplog: pytest.LogCaptureFixture) -> None:
    path = tmp_path / "leader"
    generator = _generator(False)
    generator.reference(T16)
    LeaderCheckpointFile(path, "0123456789abcdef", LOG).save(
        capture(generator, 1, T16, "0123456789abcdef"))
    assert LeaderCheckpointFile(path, "fedcba9876543210", LOG).load() is None
    assert "another campus file" in caplog.text
    path.write_text('{"schema_version": 1, "campus_digest": "0123456789abcdef"')
    assert LeaderCheckpointFile(path, "0123456789abcdef", LOG).load() is None
    assert LeaderCheckpointFile(tmp_path / "none", "0123456789abcdef", LOG).load() is None
