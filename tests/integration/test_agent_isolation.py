"""A building's observer sees its in-neighbours' valid messages and nothing else.

One real agent process (B3, whose only in-neighbour is B1) behind a real router; the test's own
zenoh session plays B1 and an attacker: valid states of non-neighbours (B0, B2, B4, and a
building B9 that does not exist) with absurd values, and on B1's key malformed JSON, a schema
violation, another schema version, another sender and a replayed sequence number.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest
import zenoh
from campus_time import at, iso
from support import PY, processes, start_router

from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import CampusConfig
from edge_agent.core.graph import CommunicationGraph
from edge_agent.net import keys
from edge_agent.net.session import ZenohOptions, close_session, free_port
from edge_agent.net.wire import BuildingState

pytestmark = pytest.mark.integration

TICKS = 40
SCALE = 50.0  # 5 s periods in 100 ms


def state(sender: str, seq: int, tick: int, t: float, comfort: float) -> BuildingState:
    return BuildingState(sender=sender, seq=seq, tick=tick, campus_time_s=t,
                         wall_time_s=time.time(), comfort_index=comfort, comfort_rate=0.0,
                         input_effect=0.0, temperature_c=24.0, power_kw=100.0,
                         ramp_kw_per_s=0.0, measured_comfort_index=comfort)


def test_agent_uses_only_valid_in_neighbour_messages(tmp_path: Path,
                                                     campus_config: CampusConfig) -> None:
    graph = CommunicationGraph.from_config(campus_config)
    assert graph.neighbours_of("B3") == ["B1"]
    campus, h = campus_config.name, campus_config.control.step
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    start = at("15:00")
    record = tmp_path / "B3.jsonl"
    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        # the epoch once the router runs: on a loaded machine its start took seconds of the 4
        clock = CampusClock(epoch=time.time() + 4.0, origin_s=start, time_scale=SCALE)
        procs.start("B3", [PY, "-m", "edge_agent.cli.agent", "--building", "B3", "--mode", "meter",
                           "--time-scale", repr(SCALE), "--epoch", repr(clock.epoch),
                           "--start", iso(start), "--duration", repr(TICKS * h),
                           "--zenoh-mode", "client", "--connect", endpoint,
                           "--record", str(record)])
        session = zenoh.open(ZenohOptions(mode="client", connect=[endpoint]).build())
        try:
            put = session.put
            b1_key = keys.building_state(campus, "B1")
            first = CampusClock.tick_at(start, h)  # B3's first tick
            for j in range(-1, TICKS):  # B1's tick first + j, published after B3's tick
                k = first + j
                t = clock.tick_time(k, h)
                clock.sleep_until(t + 0.3 * h)  # after B3's tick k, well before its tick k + 1
                valid = state("B1", j + 1, k, t, 0.5 + 1e-4 * j)
                put(b1_key, valid.encode())
                for other in ("B0", "B2", "B4", "B9"):  # not B3's in-neighbours
                    put(keys.building_state(campus, other),
                        state(other, j + 1, k, t, 99.0).encode())
                put(b1_key, b"{not json")
                put(b1_key, json.dumps({**json.loads(valid.encode()), "comfort_index": "NaN",
                                        "seq": j + 10_000}).encode())
                put(b1_key, json.dumps({**json.loads(valid.encode()), "schema_version": 99,
                                        "seq": j + 20_000}).encode())
                put(b1_key, state("B0", j + 30_000, k, t, 99.0).encode())  # wrong sender
                put(b1_key, state("B1", j + 1, k, t, 99.0).encode())  # replayed seq
            procs.children["B3"].wait(20)
        finally:
            close_session(session)
        summary = procs.summary("B3")
        log = procs.log("B3")
    assert "subscribed to dr/ucr-campus/building/B1/state" in log
    assert f"{campus}/building/B0" not in log.split("subscribed to", 1)[1].splitlines()[0]
    rows = [json.loads(line) for line in record.read_text().splitlines()]
    assert [r["tick"] for r in rows] == list(range(first, first + TICKS))
    fresh = 0
    for r in rows:
        assert set(r["neighbour_rows"]) == {"B1"}
        used = r["neighbour_rows"]["B1"]
        assert all(abs(v) <= 1.0 for v in used), r  # nothing of the absurd 99s
        lag = r["neighbour_lag"]["B1"]
        if lag == 0:
            fresh += 1
            assert used == [0.5 + 1e-4 * (r["tick"] - 1 - first), 0.0, 0.0, 1.0]
    assert fresh >= TICKS - 3, rows
    rejected = summary["rejected"]
    # every kind of bad message on the neighbour's key was seen and counted, none accepted
    for reason in ("json", "schema", "version", "sender", "replay"):
        assert rejected[reason] >= TICKS - 2, (reason, summary)
    assert summary["accepted"] <= TICKS + 1, summary
