"""The durable decision log."""

from __future__ import annotations

from pathlib import Path

from edge_agent.core.schedule import SCENARIOS, CommitmentSchedule
from leader_console.decisions.log import Decision, DecisionLog


def decision(version: int, schedule: CommitmentSchedule) -> Decision:
    return Decision(campus="ucr-campus", operator="test", action="start", plan_version=version,
                    wall_time_s=0.0, campus_time_s=0.0, schedule=schedule, request="test",
                    preview={})


def test_event_log_is_durable_and_skips_a_torn_line(tmp_path: Path) -> None:
    log = DecisionLog(tmp_path / "decisions.jsonl")
    a = SCENARIOS["A"][1]
    log.append(decision(1, a))
    log.append(decision(2, a.with_change(16 * 3600 + 1800, 100.0)))
    with log.path.open("a") as handle:
        handle.write('{"schema_version": 1, "campus": "ucr-cam')  # a crash mid-write
    decisions, problems = log.read()
    assert [d.plan_version for d in decisions] == [1, 2]
    assert len(problems) == 1 and "unreadable" in problems[0]
    assert log.next_version("ucr-campus") == 3
    active = log.active("ucr-campus", 16.6 * 3600)
    assert active is not None and active.plan_version == 2
    assert log.active("ucr-campus", 18 * 3600) is None  # the plan has ended
