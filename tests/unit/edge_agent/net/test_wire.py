"""Wire messages: exact round trips, the plan's schedule, and a decoder that counts what it
rejects and never raises."""

from __future__ import annotations

import json

import pytest
from campus_time import scenario_schedule

from edge_agent.net.wire import BuildingState, CampusMeter, Decoder, LeaderPlan


def make_state(**update: object) -> BuildingState:
    base = dict(sender="B1", seq=3, tick=7, campus_time_s=57600.0, wall_time_s=1.7e9,
                comfort_index=0.5000000000000002, comfort_rate=-1.234567890123e-5,
                input_effect=3.3e-9, temperature_c=23.0, power_kw=181.23456789,
                ramp_kw_per_s=-0.1, measured_comfort_index=0.5)
    base.update(update)
    return BuildingState.model_validate(base)


def test_state_round_trip_is_bit_exact() -> None:
    message = make_state()
    decoded = Decoder().decode(message.encode(), BuildingState, "k", expected_sender="B1")
    assert decoded == message
    assert decoded.shared_row() == [message.comfort_index, message.comfort_rate,
                                    message.input_effect, message.following]


def test_plan_carries_a_schedule() -> None:
    schedule = scenario_schedule("B")
    plan = LeaderPlan(sender="console", seq=0, tick=0, campus_time_s=0.0, wall_time_s=0.0,
                      plan_version=2, schedule=schedule)
    decoded = Decoder().decode(plan.encode(), LeaderPlan, "dr/c/leader/plan")
    assert decoded is not None and decoded.schedule == schedule


@pytest.mark.parametrize(("payload", "reason"), [
    (b"\xff\xfe", "json"),
    (b"[1, 2", "json"),
    (json.dumps({"sender": "B1"}).encode(), "schema"),
    (json.dumps({**json.loads(make_state().encode()), "extra": 1}).encode(), "schema"),
    (json.dumps({**json.loads(make_state().encode()), "power_kw": "inf"}).encode(), "schema"),
    (json.dumps({**json.loads(make_state().encode()), "schema_version": 4}).encode(), "version"),
    (make_state(sender="B2").encode(), "sender"),
])
def test_decoder_counts_rejections_and_never_raises(payload: bytes, reason: str) -> None:
    decoder = Decoder()
    assert decoder.decode(payload, BuildingState, "dr/c/building/B1/state",
                          expected_sender="B1") is None
    assert decoder.counts()[reason] == 1
    assert sum(decoder.counts().values()) == 1 and decoder.accepted == 0


def test_decoder_rejects_replays_and_wrong_kind() -> None:
    decoder = Decoder()
    key = "dr/c/building/B1/state"
    assert decoder.decode(make_state(seq=5).encode(), BuildingState, key, "B1") is not None
    assert decoder.decode(make_state(seq=5).encode(), BuildingState, key, "B1") is None
    assert decoder.decode(make_state(seq=4).encode(), BuildingState, key, "B1") is None
    assert decoder.decode(make_state(seq=6).encode(), BuildingState, key, "B1") is not None
    assert decoder.counts()["replay"] == 2
    # a state where a meter reading is expected
    assert decoder.decode(make_state(seq=7).encode(), CampusMeter, "dr/c/meter/campus") is None
    assert decoder.counts()["schema"] == 1


def test_decode_building_reads_a_wildcard_key_for_known_buildings_only() -> None:
    decoder = Decoder()
    key = "dr/ucr-campus/building/B1/state"
    message = make_state()
    assert decoder.decode_building(message.encode(), BuildingState, key, ["B0", "B1"]) == message
    # a key of no campus building is not ours to judge: ignored, not counted
    stranger = "dr/ucr-campus/building/B9/state"
    assert decoder.decode_building(message.encode(), BuildingState, stranger, ["B1"]) is None
    assert sum(decoder.counts().values()) == 0
    # a building's key carrying another sender is refused and counted
    assert decoder.decode_building(make_state(sender="B2", seq=5).encode(), BuildingState, key,
                                   ["B1", "B2"]) is None
    assert decoder.counts()["sender"] == 1
