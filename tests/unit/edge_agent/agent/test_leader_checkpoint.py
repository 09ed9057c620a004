"""The leader's checkpoint: a resumed generator continues exactly where the lost one was."""

from __future__ import annotations

import logging
from pathlib import Path

import pytest
from campus_time import at, scenario_schedule

from edge_agent.config.campus import load_campus
from edge_agent.core.recovery import RecoveryChoice
from edge_agent.core.thermal import BuildingParameters
from edge_agent.core.trajectory import TrajectoryGenerator
from edge_agent.leader_checkpoint import LeaderCheckpointFile, capture, resume

H = 5.0
T16 = at("16:00")
LOG = logging.getLogger("test")


def _generator(campus_loop: bool, recover_by_s: float | None = None) -> TrajectoryGenerator:
    """Scenario A's generator; ``recover_by_s``: the manager's recover-by time, whose cap is
    resolved from ε_ref at the event's end (the default cap is a fixed fraction of the peak)."""
    campus = load_campus()
    params = BuildingParameters.from_config(campus.buildings)
    schedule = scenario_schedule("A")
    if recover_by_s is not None:
        schedule = schedule.model_copy(update={"recovery": RecoveryChoice(within_s=recover_by_s)})
    return TrajectoryGenerator(schedule, params, 0, H, campus_loop=campus_loop)


# ticks (from 15:50, 5 s each) of the kill (the checkpoint after the tick before) and restart:
# mid-event (16:15–16:18), and in the recovery after the ramp to zero at 17:00 (17:18–17:23)
MID_EVENT, IN_RECOVERY = (300, 340), (1060, 1120)


@pytest.mark.parametrize(("campus_loop", "down"), [(False, MID_EVENT), (True, MID_EVENT),
                                                   (False, IN_RECOVERY), (True, IN_RECOVERY)])
def test_resumed_reference_equals_the_uninterrupted_one(tmp_path: Path, campus_loop: bool,
                                                        down: tuple[int, int]) -> None:
    times = [T16 - 600.0 + k * H for k in range(1400)]
    kill, restart = down
    recover_by = 5400.0 if down == IN_RECOVERY else None

    def meter(k: int) -> float | None:  # a campus meter, silent while the leader is down
        return None if kill <= k < restart else 1000.0 - 0.05 * k

    reference = _generator(campus_loop, recover_by)
    expected = [(reference.reference(t, campus_meter_kw=meter(k), ambient=30.0),
                 reference.effective_commitment_kw) for k, t in enumerate(times)]
    lost = _generator(campus_loop, recover_by)
    store = LeaderCheckpointFile(tmp_path / "B0.plant.json.leader", "0123456789abcdef", LOG)
    for k in range(kill):
        lost.reference(times[k], campus_meter_kw=meter(k), ambient=30.0)
        store.save(capture(lost, 3, times[k], store.digest))
    saved = store.load()
    assert saved is not None and saved.plan_version == 3
    resumed = _generator(campus_loop, recover_by)
    assert resume(resumed, saved, times[restart], H) == restart - kill
    for k in range(restart, len(times)):
        got = resumed.reference(times[k], campus_meter_kw=meter(k), ambient=30.0)
        assert (got, resumed.effective_commitment_kw) == expected[k], k
    # not a trivial comparison: mid-event, or a recovery under way (the rebound the leader
    # plans for: a negative effective commitment, within the cap resolved at the event's end)
    plan, effective = expected[restart]
    if down == MID_EVENT:
        assert plan.commitment_kw == 300.0
    else:
        assert plan.commitment_kw == 0.0 and effective < -1.0, expected[restart]
        assert resumed.recovery.cap_kw == reference.recovery.cap_kw
    assert abs(plan.comfort_index - 0.5) > 0.005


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
