"""The durable decision log."""

from __future__ import annotations

from pathlib import Path

from campus_time import at, scenario_schedule

from edge_agent.core.schedule import CommitmentSchedule
from leader_console.decisions.log import Decision, DecisionLog


def decision(version: int, schedule: CommitmentSchedule) -> Decision:
    return Decision(campus="ucr-campus", operator="test", action="start", plan_version=version,
                    wall_time_s=0.0, campus_time_s=0.0, schedule=schedule, request="test",
                    preview={})


def test_event_log_is_durable_and_skips_a_torn_line(tmp_path: Path) -> None:
    log = DecisionLog(tmp_path / "decisions.jsonl")
    a = scenario_schedule("A")
    log.append(decision(1, a))
    log.append(decision(2, a.with_change(16 * 3600 + 1800, 100.0)))
    with log.path.open("a") as handle:
        handle.write('{"schema_version": 1, "campus": "ucr-cam')  # a crash mid-write
    decisions, problems = log.read()
    assert [d.plan_version for d in decisions] == [1, 2]
    assert len(problems) == 1 and "unreadable" in problems[0]
    assert log.next_version("ucr-campus") == 3
    active = log.active("ucr-campus", at("16:36"))
    assert active is not None and active.plan_version == 2
    assert log.active("ucr-campus", at("18:00")) is None  # the plan has ended
