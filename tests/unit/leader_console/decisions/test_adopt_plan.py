"""A console started later: adopt the leader's accepted plan, or keep the log's newer one."""

from __future__ import annotations

from pathlib import Path

import pytest
from campus_time import scenario_schedule

from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.net.wire import AcceptedPlan, Decoder
from leader_console.decisions.adopt import adopted_decision, reconcile
from leader_console.decisions.log import Decision, DecisionLog

A = scenario_schedule("A")
REVISED = A.with_change(16 * 3600 + 1800, 100.0)
T = 16.2 * 3600


def accepted(version: int, schedule: CommitmentSchedule = A, sender: str = "B0"
             ) -> AcceptedPlan:
    return AcceptedPlan(sender=sender, seq=0, tick=100, campus_time_s=T, wall_time_s=1e9,
                        plan_version=version, schedule=schedule,
                        campus_digest="0123456789abcdef")


def logged(version: int, schedule: CommitmentSchedule = A) -> Decision:
    return Decision(campus="ucr-campus", operator="test", action="start", plan_version=version,
                    wall_time_s=0.0, campus_time_s=0.0, schedule=schedule, request="test",
                    preview={})


@pytest.mark.parametrize(("newest", "answer", "outcome"), [
    (None, 3, "adopt"),  # an empty log: the leader's plan
    (1, 3, "adopt"),  # a stale log (another console decided v2, v3)
    (3, 3, "same"),
    (4, 3, "keep"),  # published here, not yet accepted by the leader
    (None, -1, "no-plan"),  # the leader follows --scenario or no event
    (2, -1, "no-plan"),
])
def test_the_newer_plan_wins(newest: int | None, answer: int, outcome: str) -> None:
    result = reconcile(None if newest is None else logged(newest), accepted(answer), "B0")
    assert result.outcome == outcome
    if outcome == "adopt":
        assert result.note == f"adopted plan v{answer} from the leader B0: {A.describe()}"
    if outcome == "keep":
        assert result.note is not None and "v4 is newer" in result.note \
            and "follows plan v3" in result.note
    if outcome in ("same", "no-plan"):
        assert result.note is None


def test_same_version_another_schedule_is_the_leaders() -> None:
    """Two consoles that both made v2: the leader runs the one it accepted first."""
    result = reconcile(logged(2, A), accepted(2, REVISED), "B0")
    assert result.outcome == "adopt"


def test_no_answer_uses_the_log_and_says_so() -> None:
    result = reconcile(logged(2), None, "B0")
    assert result.outcome == "no-answer"
    assert result.note is not None and "leader B0" in result.note and "log" in result.note


def test_an_adopted_plan_is_the_active_plan_and_the_next_version_follows_it(
        tmp_path: Path) -> None:
    log = DecisionLog(tmp_path / "late.jsonl")
    log.append(logged(1))
    log.append(adopted_decision(accepted(3, REVISED), "ucr-campus", T))
    decisions, problems = log.read()  # the record survives the round trip
    assert not problems and [d.action for d in decisions] == ["start", "adopt"]
    adopted = decisions[-1]
    assert adopted.adopted_from == "B0" and adopted.acknowledged is True
    assert adopted.plan_version == 3 and adopted.schedule == REVISED
    active = log.active("ucr-campus", T)
    assert active is not None and active.plan_version == 3
    assert log.next_version("ucr-campus") == 4


def test_the_answer_is_a_validated_wire_message() -> None:
    """Only the leader's answer of our campus file counts; a plan version below −1 is refused."""
    decoder = Decoder(campus_digest="0123456789abcdef")
    key = "dr/ucr-campus/leader/accepted"
    good = accepted(3).encode()
    assert decoder.decode(good, AcceptedPlan, key, expected_sender="B0") is not None
    assert decoder.decode(accepted(3, sender="B3").encode(), AcceptedPlan, key,
                          expected_sender="B0") is None
    other_campus = accepted(4).model_copy(update={"campus_digest": "fedcba9876543210",
                                                  "seq": 1})
    assert decoder.decode(other_campus.encode(), AcceptedPlan, key, expected_sender="B0") is None
    bad = good.replace(b'"plan_version":3', b'"plan_version":-2')
    assert decoder.decode(bad, AcceptedPlan, key, expected_sender="B0") is None
    assert decoder.counts()["sender"] == 1 and decoder.counts()["campus"] == 1
    assert decoder.counts()["schema"] == 1
