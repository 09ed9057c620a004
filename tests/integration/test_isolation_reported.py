"""A building cut off from every live source says so in its power reading (issue 20 item 5).

One real agent process (B3, whose only in-neighbour is B1) behind a real router; the test's own
zenoh session plays B1: following for 10 ticks, then not following (an override, following =
0) for 15, then following again.  While B3 has no live source it returns to its baseline
(``isolated``) and its ``PowerReading`` on ``building/B3/power`` says ``following = false``, so
that the campus meter lists it and the leader counts it out at once (edge_agent/core/
non_following.py) instead of summing a building that no longer sheds.

Beside it, with the test also playing the leader B0's state, a ``leader-console start`` sees
B2, B4 and B5 absent (no liveliness token, no state) and previews the plan without them,
saying so (the fake leader never confirms the plan: exit 6).
"""

from __future__ import annotations

import json
import subprocess
import threading
import time
from pathlib import Path

import pytest
import zenoh
from campus_time import at, iso
from support import PY, processes, start_router

from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import CampusConfig
from edge_agent.net import keys
from edge_agent.net.session import ZenohOptions, close_session, free_port
from edge_agent.net.wire import BuildingState, Decoder, PowerReading

pytestmark = pytest.mark.integration

TICKS = 40
SCALE = 25.0  # 5 s periods in 200 ms
CUT = range(10, 25)  # B1's ticks (from B3's first) published with following = 0


def test_an_isolated_building_reports_it_does_not_follow(tmp_path: Path,
                                                        campus_config: CampusConfig) -> None:
    began = time.monotonic()
    campus, h = campus_config.name, campus_config.control.step
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    start = at("15:00")
    record = tmp_path / "B3.jsonl"
    heard: dict[int, bool] = {}
    lock = threading.Lock()
    decoder = Decoder()
    console: list[subprocess.CompletedProcess[str]] = []

    def start_a_plan() -> None:
        console.append(subprocess.run(
            [PY, "-m", "leader_console.cli", "start", "--no-recovery", "--reduce", "100kW",
             "--start", "15:30", "--for", "10min", "--yes", "--ack-timeout", "1",
             "--wait", "20", "--log", str(tmp_path / "decisions.jsonl"), "--zenoh-mode",
             "client", "--connect", endpoint], capture_output=True, text=True, timeout=60.0,
            stdin=subprocess.DEVNULL))

    def on_power(sample: zenoh.Sample) -> None:
        reading = decoder.decode(sample.payload.to_bytes(), PowerReading, str(sample.key_expr),
                                 expected_sender="B3")
        if reading is not None:
            with lock:
                heard[reading.tick] = reading.following

    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        # the epoch once the router runs: on a loaded machine its start took seconds of the 5
        clock = CampusClock(epoch=time.time() + 5.0, origin_s=start, time_scale=SCALE)
        procs.start("B3", [PY, "-m", "edge_agent.cli.agent", "--building", "B3", "--mode",
                           "meter", "--time-scale", repr(SCALE), "--epoch", repr(clock.epoch),
                           "--start", iso(start), "--duration", repr(TICKS * h),
                           "--zenoh-mode", "client", "--connect", endpoint,
                           "--record", str(record)])
        session = zenoh.open(ZenohOptions(mode="client", connect=[endpoint]).build())
        try:
            subscriber = session.declare_subscriber(keys.building_power(campus, "B3"), on_power)
            first = CampusClock.tick_at(start, h)
            asking = threading.Thread(target=start_a_plan, daemon=True)
            for j in range(-1, TICKS):  # B1's tick first + j, published after B3's tick
                k = first + j
                t = clock.tick_time(k, h)
                clock.sleep_until(t + 0.3 * h)
                session.put(keys.building_state(campus, "B1"), BuildingState(
                    sender="B1", seq=j + 1, tick=k, campus_time_s=t, wall_time_s=time.time(),
                    comfort_index=0.5, comfort_rate=0.0, input_effect=0.0,
                    following=0.0 if j in CUT else 1.0, temperature_c=23.0, power_kw=300.0,
                    ramp_kw_per_s=0.0, measured_comfort_index=0.5).encode())
                session.put(keys.building_state(campus, "B0"), BuildingState(
                    sender="B0", seq=j + 1, tick=k, campus_time_s=t, wall_time_s=time.time(),
                    comfort_index=0.5, comfort_rate=0.0, input_effect=0.0, temperature_c=25.0,
                    power_kw=200.0, ramp_kw_per_s=0.0, measured_comfort_index=0.5,
                    plan_version=-1, commitment_kw=0.0).encode())
                if j == 0:
                    asking.start()
            assert procs.children["B3"].wait(20) == 0, procs.log("B3")[-2000:]
            asking.join(60.0)
            subscriber.undeclare()
        finally:
            close_session(session)
    rows = {r["tick"]: r for r in map(json.loads, record.read_text().splitlines())}
    isolated = sorted(k - first for k, r in rows.items() if r["isolated"])
    print(f"B3 isolated at ticks {isolated[0]}..{isolated[-1]} ({len(isolated)}); power "
          f"readings heard {len(heard)}; wall {time.monotonic() - began:.0f} s")
    # B3 at tick k uses B1's state of k - 1: isolated over B1's cut shifted by one tick
    assert isolated == [j + 1 for j in CUT]
    for k in rows:
        if k in heard and k - 1 in rows:
            # the reading of tick k says what B3 was at tick k - 1: isolated, not following
            assert heard[k] is (not rows[k - 1]["isolated"]), (k - first, heard[k])
    assert sum(1 for k in heard if not heard[k]) >= len(CUT) - 2
    assert sum(1 for k in heard if heard[k]) >= TICKS - len(CUT) - 5
    (ran,) = console
    assert ran.returncode == 6, ran.stdout + ran.stderr  # published, never confirmed
    assert "absent     B2, B4, B5: no liveliness token and no state" in ran.stdout, ran.stdout
    shares = next(line for line in ran.stdout.splitlines() if line.startswith("15:30"))
    share = dict(zip(("B0", "B1", "B2", "B3", "B4", "B5"),
                     (float(v) for v in shares.split()[-6:]), strict=True))
    assert share["B2"] == share["B4"] == share["B5"] == 0.0, shares
    # the three carry the 100 kW by their 1/|b_i| (5.76, 10.368, 3.024 MW·s of Table 1): on the
    # first stage the slope term dominates
    for b, flex in (("B0", 5.76), ("B1", 10.368), ("B3", 3.024)):
        assert abs(share[b] - 100.0 * flex / 19.152) < 0.03 * 100.0 * flex / 19.152, shares
