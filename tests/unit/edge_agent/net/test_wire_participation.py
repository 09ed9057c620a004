"""The plan's exclusions on the wire: LeaderPlan/AcceptedPlan v2, BuildingState v3,
Participation; a message that needs none of them is exactly what an older reader knows."""

from __future__ import annotations

import datetime as dt
import json

from campus_time import REFERENCE_DAY, scenario_schedule

from edge_agent.core.participation import Exclusion
from edge_agent.net.wire import (
    AcceptedPlan,
    BuildingState,
    Decoder,
    LeaderPlan,
    Participation,
    plan_version_for,
)

EXAMS = (Exclusion(building="B3", first_day=REFERENCE_DAY, last_day=REFERENCE_DAY,
                   reason="exams"),)


def plan(version: int = 3, exclusions: tuple[Exclusion, ...] = (), **extra: object
         ) -> LeaderPlan:
    return LeaderPlan(schema_version=plan_version_for(exclusions), sender="console", seq=0,
                      tick=-1, campus_time_s=1.78e9, wall_time_s=1.78e9, plan_version=version,
                      schedule=scenario_schedule("A"), exclusions=exclusions, **extra)


def test_a_plan_with_exclusions_is_v2_and_round_trips() -> None:
    message = plan(exclusions=EXAMS)
    payload = json.loads(message.encode())
    assert payload["schema_version"] == 2
    assert payload["exclusions"] == [{"building": "B3", "first_day": "2026-07-15",
                                      "last_day": "2026-07-15", "reason": "exams"}]
    decoded = Decoder().decode(message.encode(), LeaderPlan, "k", expected_sender="console")
    assert decoded is not None and decoded.exclusions == EXAMS


def test_a_plan_without_exclusions_is_the_v1_an_older_leader_reads() -> None:
    payload = json.loads(plan().encode())
    assert payload["schema_version"] == 1 and "exclusions" not in payload
    # an older v1 sender's plan is read as before, without exclusions
    decoded = Decoder().decode(json.dumps(payload).encode(), LeaderPlan, "k")
    assert decoded is not None and decoded.exclusions == ()


def test_exclusions_need_v2_and_are_checked_with_their_path() -> None:
    decoder = Decoder()
    v1 = {**json.loads(plan(exclusions=EXAMS).encode()), "schema_version": 1}
    assert decoder.decode(json.dumps(v1).encode(), LeaderPlan, "k") is None
    backwards = json.loads(plan(version=4, exclusions=EXAMS).encode())
    backwards["exclusions"][0]["last_day"] = "2026-07-14"
    assert decoder.decode(json.dumps(backwards).encode(), LeaderPlan, "k") is None
    bad_day = json.loads(plan(version=5, exclusions=EXAMS).encode())
    bad_day["exclusions"][0]["first_day"] = "2026-02-30"
    assert decoder.decode(json.dumps(bad_day).encode(), LeaderPlan, "k") is None
    assert decoder.counts()["schema"] == 3
    many = tuple(Exclusion(building=f"B{k}", first_day=REFERENCE_DAY,
                           last_day=REFERENCE_DAY) for k in range(257))
    assert decoder.decode(plan(version=6, exclusions=many).encode(), LeaderPlan, "k") is None
    assert decoder.counts()["range"] == 1


def test_the_accepted_plan_and_the_participation_carry_them() -> None:
    accepted = AcceptedPlan(schema_version=2, sender="B0", seq=0, tick=10, campus_time_s=1.78e9,
                            wall_time_s=1.78e9, plan_version=3,
                            schedule=scenario_schedule("A"), exclusions=EXAMS)
    read = Decoder().decode(accepted.encode(), AcceptedPlan, "a", expected_sender="B0")
    assert read is not None and read.exclusions == EXAMS
    told = Participation(sender="B0", seq=0, tick=10, campus_time_s=1.78e9,
                         wall_time_s=1.78e9, plan_version=3, exclusions=EXAMS)
    heard = Decoder().decode(told.encode(), Participation, "p", expected_sender="B0")
    assert heard is not None and heard.exclusions[0].first_day == dt.date(2026, 7, 15)
    assert Decoder().decode(told.encode(), Participation, "p", expected_sender="B1") is None


def test_an_excluded_state_is_v3_and_others_stay_v2() -> None:
    fields = dict(sender="B3", seq=0, tick=0, campus_time_s=1.78e9, wall_time_s=1.78e9,
                  comfort_index=0.5, comfort_rate=0.0, input_effect=0.0, following=0.0,
                  temperature_c=25.0, power_kw=100.0, ramp_kw_per_s=0.0,
                  measured_comfort_index=0.5)
    excluded = BuildingState(schema_version=3, excluded=True, **fields)
    payload = json.loads(excluded.encode())
    assert payload["schema_version"] == 3 and payload["excluded"] is True
    read = Decoder().decode(excluded.encode(), BuildingState, "s")
    assert read is not None and read.excluded
    usual = json.loads(BuildingState(**fields).encode())
    assert usual["schema_version"] == 2 and "excluded" not in usual
    decoder = Decoder()
    assert decoder.decode(json.dumps({**payload, "schema_version": 2}).encode(),
                          BuildingState, "s") is None
    assert decoder.counts()["schema"] == 1
