"""Bad input on the wire: physical ranges, freshness per sender and key, size, hostile JSON."""

from __future__ import annotations

import json
from typing import Any

import pytest
from campus_time import scenario_schedule

from edge_agent.net.wire import (
    MAX_PAYLOAD_BYTES,
    REJECT_REASONS,
    BuildingState,
    CampusMeter,
    Decoder,
    LeaderPlan,
)

KEY = "dr/c/building/B1/state"


def state(**changes: Any) -> dict[str, Any]:
    base: dict[str, Any] = dict(
        sender="B1", seq=3, tick=7, campus_time_s=57600.0, wall_time_s=1.7e9,
        comfort_index=0.51, comfort_rate=1e-5, input_effect=-2e-7, following=1.0,
        temperature_c=24.3, power_kw=321.0, ramp_kw_per_s=-0.4, measured_comfort_index=0.5)
    return {**json.loads(BuildingState(**base).encode()), **changes}


def decode(decoder: Decoder, data: dict[str, Any] | bytes, **kw: Any) -> BuildingState | None:
    payload = data if isinstance(data, bytes) else json.dumps(data).encode()
    return decoder.decode(payload, BuildingState, KEY, expected_sender="B1", **kw)


def rejected_as(data: dict[str, Any] | bytes, reason: str, **kw: Any) -> None:
    decoder = Decoder()
    assert decode(decoder, data, **kw) is None
    assert decoder.counts()[reason] == 1, decoder.counts()
    assert sum(decoder.counts().values()) == 1


@pytest.mark.parametrize("field,value", [
    ("comfort_index", 6.5), ("comfort_index", -5.1), ("measured_comfort_index", 1e9),
    ("comfort_rate", 0.02), ("input_effect", -1e-2), ("temperature_c", 81.0),
    ("temperature_c", -60.0), ("power_kw", -1.0), ("power_kw", 2e5), ("ramp_kw_per_s", 1e4),
    ("seq", 2**60), ("tick", 10**30), ("campus_time_s", 1e300), ("commitment_kw", 1e9),
])
def test_out_of_range_numbers_are_refused(field: str, value: float) -> None:
    rejected_as(state(**{field: value}), "range")


@pytest.mark.parametrize("value", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_numbers_are_refused(value: str) -> None:
    rejected_as(state(comfort_rate=value), "schema")  # as a string
    literal = json.dumps(state(comfort_rate=12345.0)).replace("12345.0", value)  # as a literal
    rejected_as(literal.encode(), "schema")


def test_hostile_payloads_never_raise() -> None:
    rejected_as(b"[" * 50_000, "json")  # RecursionError inside json.loads
    rejected_as(b"9" * 5000, "json")  # int longer than Python converts
    rejected_as(b"\xff\xfe\x00", "json")
    rejected_as(b" " * (MAX_PAYLOAD_BYTES + 1), "size")
    rejected_as(json.dumps([state()]).encode(), "schema")
    rejected_as(state(stale_neighbours=["B2"] * 65), "range")
    rejected_as(state(rejected={f"r{i}": 1 for i in range(40)}), "range")
    rejected_as(state(sender="B1/../B2"), "schema")
    rejected_as(state(seq="4"), "schema")  # strict: numbers are JSON numbers
    rejected_as(state(comfort_index="0.5"), "schema")
    rejected_as(state(following=True), "schema")
    rejected_as(state(guard=True), "schema")
    rejected_as(state(schema_version=True), "schema")
    assert set(Decoder().counts()) == set(REJECT_REASONS)


def test_freshness_per_sender_and_key() -> None:
    decoder = Decoder()
    assert decode(decoder, state()) is not None
    assert decode(decoder, state()) is None  # the same message again
    assert decode(decoder, state(seq=4, tick=6, campus_time_s=57595.0)) is None  # older tick
    assert decode(decoder, state(seq=5, campus_time_s=57590.0)) is None  # older time, same tick
    assert decoder.counts()["replay"] == 1 and decoder.counts()["stale"] == 2
    # a restarted sender: sequence from 0 again, its clock went on
    assert decode(decoder, state(seq=0, tick=9, campus_time_s=57610.0)) is not None
    assert decode(decoder, state(seq=0, tick=9, campus_time_s=57610.0)) is None
    # the same sender on another key has its own history
    other = json.dumps(state(seq=0, tick=0, campus_time_s=0.0)).encode()
    assert decoder.decode(other, BuildingState, "dr/c/building/B1/x", "B1") is not None
    assert decoder.accepted == 3


def test_messages_from_the_future_are_refused_before_they_poison_freshness() -> None:
    decoder = Decoder()
    forged = state(seq=10**6, tick=10**6, campus_time_s=1e8)
    assert decode(decoder, forged, not_after_s=57700.0) is None
    assert decoder.counts()["future"] == 1
    assert decode(decoder, state(), not_after_s=57700.0) is not None


def test_plan_and_meter_ranges() -> None:
    schedule = json.loads(scenario_schedule("A").model_dump_json())
    plan = dict(sender="console", seq=0, tick=-1, campus_time_s=0.0, wall_time_s=0.0,
                plan_version=1, schedule=schedule)
    decoder = Decoder()
    assert decoder.decode(json.dumps(plan).encode(), LeaderPlan, "p") is not None
    huge = {**plan, "seq": 1, "schedule": {"changes": [{"time_s": 57600.0, "level_kw": 1e7}]}}
    many = {**plan, "seq": 2, "schedule": {"changes": [
        {"time_s": float(i), "level_kw": 1.0} for i in range(300)]}}
    for bad in (huge, many):
        assert decoder.decode(json.dumps(bad).encode(), LeaderPlan, "p") is None
    assert decoder.counts()["range"] == 2
    meter = dict(sender="meter", seq=0, tick=0, campus_time_s=0.0, wall_time_s=0.0,
                 power_kw=1e9, buildings=6, complete=True)
    assert decoder.decode(json.dumps(meter).encode(), CampusMeter, "m", "meter") is None
    assert decoder.counts()["range"] == 3
