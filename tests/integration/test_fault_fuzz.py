"""A fuzz test of a running campus: ≥ 100,000 malformed, hostile and replayed messages.

Two real agent processes (the leader B0 and its out-neighbour B1) behind a real router run a
short accelerated event; the test's attacker session floods every key they listen to (B0's
``state`` for B1, ``leader/plan`` for B0) and keys nobody of them listens to with random bytes,
truncated JSON, huge numbers, NaN/inf, wrong types, unknown fields, other schema versions,
wrong senders, replays of what it overheard, old and future timestamps, oversized payloads and
valid-looking states of non-neighbours.  Then: both processes ran every tick and exited 0, not
one attack message was accepted (each one that reached an agent was counted under a reason),
and both power trajectories are those of the same run without the attack.
"""

from __future__ import annotations

import contextlib
import json
import logging
import random
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import zenoh
from campus_time import at, iso
from support import PY, Processes, processes, start_router

from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import CampusConfig
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.net import keys
from edge_agent.net.session import ZenohOptions, close_session, free_port
from edge_agent.net.wire import MAX_PAYLOAD_BYTES, BuildingState, Decoder, LeaderPlan
from leader_console.simulation.records import read_record

pytestmark = pytest.mark.integration

T16 = at("16:00")
# 5 s periods in 200 ms: 100,000 messages from one Python process in 20 s (at 40x, 12.5 s, the
# attacker fell behind on a loaded two-worker run and the agents ended first).  The campus span
# stays 600 s: the attacker's messages stamped in the agents' future must stay in it.
SCALE = 25.0
START, DURATION = T16 - 60.0, 600.0  # 120 ticks, 24 s of wall time
WARMUP_S = 8.0  # wall s from the router's start to the epoch: two agents import and connect
SCHEDULE = CommitmentSchedule.request(150.0, T16, 240.0, ramp_s=60.0)
ATTACK_MESSAGES = 100_000


def hostile_state(honest: dict[str, Any] | None, rng: random.Random, kind: int) -> bytes:
    """One bad message for B0's state key (B1 listens), of category ``kind``."""
    base = honest or {"schema_version": 1, "sender": "B0", "seq": 0, "tick": 0,
                      "campus_time_s": START, "wall_time_s": time.time(), "kind": "state",
                      "comfort_index": 0.5, "comfort_rate": 0.0, "input_effect": 0.0,
                      "following": 1.0, "temperature_c": 25.0, "power_kw": 300.0,
                      "ramp_kw_per_s": 0.0, "measured_comfort_index": 0.5}
    text = json.dumps(base)
    if kind == 0:
        return rng.randbytes(rng.randrange(0, 300))
    if kind == 1:
        return text[:rng.randrange(0, len(text) - 1)].encode()
    fresh = {**base, "seq": base["seq"] + 10**6 + rng.randrange(10**6)}
    field = rng.choice(["comfort_index", "comfort_rate", "input_effect", "temperature_c",
                        "power_kw", "ramp_kw_per_s", "measured_comfort_index"])
    if kind == 2:  # huge numbers
        value: Any = rng.choice([1e300, -1e300, 1e30, 10**40, 1e6])
        return json.dumps({**fresh, field: value}).encode()
    if kind == 3:  # NaN / inf, as strings and as literals
        literal = rng.choice(["NaN", "Infinity", "-Infinity"])
        if rng.random() < 0.5:
            return json.dumps({**fresh, field: literal}).encode()
        return json.dumps({**fresh, field: 12345.678}).replace("12345.678", literal).encode()
    if kind == 4:  # wrong types
        value = rng.choice(["warm", None, [1, 2], {"x": 1}, True])
        name = rng.choice([field, "seq", "tick", "sender", "following", "guard"])
        return json.dumps({**fresh, name: value}).encode()
    if kind == 5:
        return json.dumps({**fresh, "sender": rng.choice(["B2", "B3", "B9", "console"])}
                          ).encode()
    if kind == 6:  # the honest message, replayed verbatim
        return text.encode()
    if kind == 7:  # old timestamps with a fresh sequence number
        back = rng.randrange(1, 50)
        return json.dumps({**fresh, "tick": max(base["tick"] - back, -1),
                           "campus_time_s": base["campus_time_s"] - 5.0 * back}).encode()
    if kind == 8:  # from the future
        return json.dumps({**fresh, "tick": base["tick"] + 10**4,
                           "campus_time_s": base["campus_time_s"] + 5e4}).encode()
    if kind == 9:
        return json.dumps({**fresh, "schema_version": rng.choice([0, 4, 99])}).encode()
    if kind == 10:
        return json.dumps({**fresh, "extra_field": 1}).encode()
    return b'{"pad": "' + b"x" * (MAX_PAYLOAD_BYTES + rng.randrange(1, 1000)) + b'"}'


def hostile_plan(honest: LeaderPlan, rng: random.Random, kind: int) -> bytes:
    """One bad message for the leader's plan key."""
    base = json.loads(honest.encode())
    fresh = {**base, "seq": 10**6 + rng.randrange(10**6), "plan_version": 2}
    if kind == 0:
        return rng.randbytes(rng.randrange(0, 300))
    if kind == 1:
        text = json.dumps(fresh)
        return text[:rng.randrange(0, len(text) - 1)].encode()
    if kind == 2:
        return json.dumps({**fresh, "schedule": {"changes": [
            {"time_s": T16, "level_kw": rng.choice([1e9, 1e300])}]}}).encode()
    if kind == 3:
        return json.dumps({**fresh, "schedule": {"changes": [
            {"time_s": T16, "level_kw": "NaN"}]}}).encode()
    if kind == 4:
        return json.dumps({**fresh, "plan_version": rng.choice(["3", -1, None, 2.5])}).encode()
    if kind == 5:
        return json.dumps({**fresh, "sender": rng.choice(["B0", "B1", "attacker"])}).encode()
    if kind == 6:
        return honest.encode()
    if kind == 7:
        return json.dumps({**fresh, "campus_time_s": honest.campus_time_s - 100.0}).encode()
    if kind == 8:
        return json.dumps({**fresh, "schedule": {"changes": [
            {"time_s": float(i), "level_kw": 1.0} for i in range(300)]}}).encode()
    if kind == 9:
        return json.dumps({**fresh, "schema_version": 99}).encode()
    if kind == 10:
        return json.dumps({**fresh, "schedule": {"changes": [
            {"time_s": T16 + 60, "level_kw": 1.0}, {"time_s": T16, "level_kw": 2.0}]}}).encode()
    if rng.random() < 0.5:
        return b"[" * (MAX_PAYLOAD_BYTES - 1)  # nested past the parser's recursion limit
    return b'{"pad": "' + b"x" * (MAX_PAYLOAD_BYTES + rng.randrange(1, 1000)) + b'"}'


class Attacker:
    """Floods over its own session; overhears B0's states for replays."""

    def __init__(self, endpoint: str, campus: str, plan: LeaderPlan) -> None:
        self.session = zenoh.open(ZenohOptions(mode="client", connect=[endpoint]).build())
        self.campus = campus
        self.plan = plan
        self.rng = random.Random(6)
        self.honest: dict[str, Any] | None = None
        self.overheard = Decoder(logging.getLogger("attacker"), log_every=10**9)
        self.lock = threading.Lock()
        self.sent: dict[str, int] = {"B0 state": 0, "plan": 0, "not listened to": 0}
        self.b1_states: list[dict[str, Any]] = []
        self.session.declare_subscriber(keys.building_state(campus, "B0"), self._overhear,
                                        allowed_origin=zenoh.Locality.REMOTE)
        self.session.declare_subscriber(keys.building_state(campus, "B1"), self._b1)
        block = zenoh.CongestionControl.BLOCK
        self.state_pub = self.session.declare_publisher(keys.building_state(campus, "B0"),
                                                        congestion_control=block)
        self.plan_pub = self.session.declare_publisher(keys.leader_plan(campus),
                                                       congestion_control=block)
        self.others = [self.session.declare_publisher(key, congestion_control=block) for key in (
            *(keys.building_state(campus, b) for b in ("B1", "B2", "B3", "B4", "B5", "B9")),
            keys.building_power(campus, "B0"), keys.campus_meter(campus))]

    def _overhear(self, sample: zenoh.Sample) -> None:
        # its own session delivers its own puts too: keep only what B0 really published
        message = self.overheard.decode(sample.payload.to_bytes(), BuildingState, "B0",
                                        expected_sender="B0")
        if message is not None:
            with self.lock:
                self.honest = json.loads(message.encode())

    def _b1(self, sample: zenoh.Sample) -> None:
        with contextlib.suppress(ValueError):  # its own fakes on B1's key, too
            data = json.loads(sample.payload.to_bytes())
            if isinstance(data, dict) and data.get("seq", 0) < 10**9:
                self.b1_states.append(data)

    def burst(self, count: int) -> None:
        rng = self.rng
        with self.lock:
            honest = self.honest
        for _ in range(count):
            target = rng.random()
            kind = rng.randrange(12)
            if kind == 11 and rng.random() < 0.97:  # oversized payloads: a few only
                kind = rng.randrange(11)
            if target < 0.6:
                self.state_pub.put(hostile_state(honest, rng, kind))
                self.sent["B0 state"] += 1
            elif target < 0.85:
                self.plan_pub.put(hostile_plan(self.plan, rng, kind))
                self.sent["plan"] += 1
            else:  # valid-looking states (absurd values) where nobody of B0, B1 listens
                fake = {**(honest or {}), "sender": "B0", "comfort_index": 5.0,
                        "seq": 10**9 + rng.randrange(10**6)}
                rng.choice(self.others).put(json.dumps(fake).encode())
                self.sent["not listened to"] += 1

    def close(self) -> None:
        close_session(self.session)


def run_pair(tmp: Path, campus: CampusConfig, attack: bool) -> dict[str, Any]:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    schedule_file = tmp / "schedule.json"
    schedule_file.write_text(SCHEDULE.model_dump_json())
    plan = LeaderPlan(sender="console", seq=0, tick=-1, campus_time_s=START,
                      wall_time_s=time.time(), plan_version=1, schedule=SCHEDULE)
    result: dict[str, Any] = {}
    with processes(tmp) as procs:
        start_router(procs, [endpoint])
        # the epoch once the router runs, WARMUP_S ahead: with 4 s from before the router's
        # start, a loaded full run started B0 after the epoch (it joined 7 ticks late)
        clock = CampusClock(epoch=time.time() + WARMUP_S, origin_s=START, time_scale=SCALE)
        common = ["--mode", "meter", "--time-scale", repr(SCALE), "--epoch", repr(clock.epoch),
                  "--start", iso(START), "--duration", repr(DURATION),
                  "--zenoh-mode", "client", "--connect", endpoint]
        for building in ("B0", "B1"):
            extra = ["--schedule", str(schedule_file)] if building == "B0" else []
            procs.start(building, [PY, "-m", "edge_agent.cli.agent", "--building", building,
                                   *common, *extra, "--record", str(tmp / f"{building}.jsonl")])
        console = zenoh.open(ZenohOptions(mode="client", connect=[endpoint]).build())
        attacker = Attacker(endpoint, campus.name, plan) if attack else None
        try:
            clock.sleep_until(START + 20.0)  # both agents run; the honest plan, once
            console.put(keys.leader_plan(campus.name), plan.encode())
            clock.sleep_until(START + 40.0)
            if attacker is not None:
                # paced to end 100 campus s before the agents stop: on a loaded run the
                # bursts fell 40 campus s behind a schedule that left 40 s (it ended at 580.8)
                wall = (DURATION - 160.0) / SCALE
                batches = 200
                for b in range(batches):
                    attacker.burst(-(-ATTACK_MESSAGES // batches) + 5)
                    clock.sleep_until(START + 40.0 + (b + 1) * wall * SCALE / batches)
                    assert all(procs.children[x].poll() is None for x in ("B0", "B1")), \
                        "an agent died under attack"
                result["sent"] = dict(attacker.sent)
                result["attack_done_campus_s"] = clock.campus_time()
            codes = {b: wait(procs, b) for b in ("B0", "B1")}
        finally:
            if attacker is not None:
                result["b1_states"] = attacker.b1_states
                attacker.close()
            close_session(console)
        result["codes"] = codes
        result["summaries"] = {b: procs.summary(b) for b in ("B0", "B1")}
        result["logs"] = {b: procs.log(b) for b in ("B0", "B1")}
    result["rows"] = {b: read_record(tmp / f"{b}.jsonl") for b in ("B0", "B1")}
    return result


def wait(procs: Processes, name: str) -> int:
    try:
        return procs.children[name].wait(60)
    except subprocess.TimeoutExpired:
        raise AssertionError(f"{name} did not finish:\n{procs.log(name)[-3000:]}") from None


@pytest.fixture  # of the test's own scope: the runs hold the test's share of the machine
def runs(tmp_path: Path, campus_config: CampusConfig) -> dict[str, dict[str, Any]]:
    (tmp_path / "quiet").mkdir()
    (tmp_path / "attacked").mkdir()
    return {"quiet": run_pair(tmp_path / "quiet", campus_config, attack=False),
            "attacked": run_pair(tmp_path / "attacked", campus_config, attack=True)}


def test_fuzz_running_agents(runs: dict[str, dict[str, Any]]) -> None:
    quiet, attacked = runs["quiet"], runs["attacked"]
    ticks = round(DURATION / 5.0)
    sent = attacked["sent"]
    total = sum(sent.values())
    assert total >= ATTACK_MESSAGES, sent
    assert attacked["attack_done_campus_s"] < START + DURATION - 20.0  # while they ran
    # zero crashes: every tick done, exit 0
    for run in (quiet, attacked):
        assert run["codes"] == {"B0": 0, "B1": 0}, run["logs"]
        for b in ("B0", "B1"):
            assert run["summaries"][b]["ticks"] == ticks, run["summaries"][b]
    b0, b1 = attacked["summaries"]["B0"], attacked["summaries"]["B1"]
    # zero accepted from the attacker: each accepted what it did in the quiet twin run (the
    # leader the console's one plan and its own participation message a tick, B1 B0's states
    # and the same participation; give or take the first tick's, sent possibly before the
    # subscriber was up); every attack message that reached them is counted under a reason
    for b, summary in (("B0", b0), ("B1", b1)):
        assert abs(summary["accepted"] - quiet["summaries"][b]["accepted"]) <= 2, \
            (summary, quiet["summaries"][b])
    assert b0["accepted"] >= 1 and b1["accepted"] >= ticks - 1, (b0, b1)
    assert sum(b0["rejected"].values()) == sent["plan"], (b0, sent)
    assert sum(b1["rejected"].values()) == sent["B0 state"], (b1, sent)
    for reason in ("size", "json", "schema", "version", "range", "sender", "stale", "replay"):
        assert b1["rejected"][reason] > 10, (reason, b1)
        assert b0["rejected"][reason] > 10, (reason, b0)
    assert b1["rejected"]["future"] > 10, b1
    # ... and visible on the wire: B1's last published state carries its counts
    published = attacked["b1_states"][-1]["rejected"]
    assert sum(published.values()) >= 0.99 * sent["B0 state"], published
    # the leader never left the console's plan, B1 used only what B0 published
    rows = attacked["rows"]
    assert {r["plan_version"] for r in rows["B0"][20:]} == {1}
    shared = {r["tick"]: r["shared"] for r in rows["B0"]}
    for r in rows["B1"]:
        if r["neighbour_lag"]["B0"] == 0 and r["tick"] - 1 in shared:
            assert r["neighbour_rows"]["B0"] == shared[r["tick"] - 1], r
    # control unaffected: both power trajectories are the quiet run's
    for b in ("B0", "B1"):
        p_quiet = [r["power_kw"] for r in quiet["rows"][b]]
        p_attacked = [r["power_kw"] for r in rows[b]]
        assert len(p_quiet) == len(p_attacked) == ticks
        gap = max(abs(x - y) for x, y in zip(p_quiet, p_attacked, strict=True))
        lagged = sum(1 for r in rows[b] if any(v != 0 for v in r["neighbour_lag"].values()))
        print(f"fuzz {b}: max |ΔP| {gap:.3g} kW, {lagged} ticks with a late input; "
              f"rejected {attacked['summaries'][b]['rejected']}")
        assert gap < 1e-6 if lagged == 0 else gap < 1.0, (b, gap, lagged)
    reduction = max(p_quiet) - min(p_quiet)
    assert reduction > 20.0  # the event did move B1
    print("fuzz sent", sent, "total", total)
