"""The tick record: one JSON line per tick with the keys records are read by, read back equal."""

from __future__ import annotations

import json

from edge_agent.tick_record import TickRecord

KEYS = ["building", "tick", "time_s", "temperature_c", "true_temperature_c", "power_kw",
        "ambient_c", "counterfactual_kw", "ramp_kw_per_s", "shared", "consensus_estimate",
        "own_state", "comfort_index", "neighbour_lag", "neighbour_rows", "meter_kw",
        "meter_lag", "commitment_kw", "reference", "plan_version", "alive", "guard",
        "isolated", "update_wall_s", "fault", "following", "lag_s",
        "campus_baseline_kw", "loop_correction_kw"]


def record(**update: object) -> TickRecord:
    values: dict[str, object] = dict(
        building="B0", tick=7, time_s=57635.0, temperature_c=22.01, true_temperature_c=22.0,
        power_kw=150.5, ambient_c=31.0, counterfactual_kw=151.0, ramp_kw_per_s=-0.25,
        shared=(0.5, 1e-6, -2e-8, 1.0), consensus_estimate=(1e-4, 2e-7), own_state=(0.5, 1e-6),
        comfort_index=0.5025, neighbour_lag={"B1": 0, "B2": None},
        neighbour_rows={"B1": (0.5, 0.0, 0.0, 1.0), "B2": (0.49, 0.0, 0.0, 1.0)},
        meter_kw=900.0, meter_lag=1, commitment_kw=120.0, reference=(0.51, 3e-6),
        plan_version=2, alive={"B1": True, "B2": False}, guard=0, isolated=False,
        update_wall_s=1.7e9)
    values.update(update)
    return TickRecord(**values)  # type: ignore[arg-type]


def test_json_line_has_the_record_keys_in_order_and_reads_back_equal() -> None:
    original = record()
    line = json.dumps(original.to_json())
    data = json.loads(line)
    assert list(data) == KEYS
    assert data["shared"] == [0.5, 1e-6, -2e-8, 1.0] and data["neighbour_lag"]["B2"] is None
    assert TickRecord.from_json(data) == original


def test_a_record_without_the_fault_fields_reads_back_healthy() -> None:
    data = record().to_json()
    del data["fault"], data["following"]  # a record written before readings were guarded
    assert TickRecord.from_json(data) == record()
    assert record(fault="timeout", following=0.0).to_json()["fault"] == "timeout"


def test_a_follower_record_reads_back_with_its_nones() -> None:
    follower = record(meter_kw=None, meter_lag=None, commitment_kw=None, reference=None,
                      plan_version=None, true_temperature_c=None)
    assert TickRecord.from_json(json.loads(json.dumps(follower.to_json()))) == follower


def test_stale_inputs_count_lagging_or_missing_neighbours_and_a_late_meter() -> None:
    assert record().stale_inputs == 2  # B2 none yet, meter one tick behind
    assert record(neighbour_lag={"B1": 0, "B2": 0}, meter_lag=0).stale_inputs == 0
    assert record(neighbour_lag={"B1": 3}, meter_lag=None).stale_inputs == 1
