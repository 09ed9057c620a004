"""B3 excluded on the event's date over its virtual BMS: its priority slot stays empty throughout.

A campus of five simulated buildings and B3 on its own virtual BMS (BACnet/IP and Modbus TCP on
loopback, ``deploy/virtual_bms``), with the router and the campus meter, at 60x from 15:30 to
16:10 of the reference day; the leader follows Scenario A of its own (``--scenario A``, 300 kW
from 16:00).  The manager excludes B3 for the day before its agent starts
(``leader-console exclude B3 --on 2026-07-15``: the leader's plan, now without B3).
A test-side BACnet client, as an operator's workstation would, reads B3's setpoint priority
array and heartbeat from the moment its agent starts to the end of the run: the DR priority
(10) is never written (every read Null, the agent never engaged its local loop), while the
agent's heartbeat keeps counting (it is alive, so the BMS's watchdog never acts).
"""

from __future__ import annotations

import asyncio
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from campus_time import at, iso
from support import PY, console_runner, processes, start_router, wait_for

from deploy.virtual_bms.campus import bms_command, free_udp_port, plan_campus, ready
from deploy.virtual_bms.clients import BacnetClient
from deploy.virtual_bms.points import DR_PRIORITY
from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import DEFAULT_CAMPUS, load_campus
from edge_agent.core.modes import DEFAULT_MODE
from edge_agent.net.session import free_port

# exclusive: a BMS agent's ticks beside seven processes (test_bms_campus.py's reasons)
pytestmark = [pytest.mark.integration, pytest.mark.exclusive]

SCALE = 60.0
START, END = at("15:30"), at("16:10")  # 30 s of wall time before the event: the command
WARMUP_S = 20.0  # eight processes import zenoh, numpy, bacpypes3 on a loaded host
HEARTBEAT_S = 4.0  # the virtual BMS's watchdog timeout, wall s


async def _watch(port: int, stop: threading.Event, ready: threading.Event,
                 seen: dict[str, Any]) -> None:
    """B3's DR slot and heartbeat, read over BACnet until ``stop`` (before its BMS answers,
    a read fails and is tried again)."""
    async with BacnetClient(free_udp_port()) as client:
        ready.set()
        while not stop.is_set():
            try:
                slots = await client.priority_array(port)
                beat = float(await client.read(port, "analog-value,2"))
            except Exception:  # the device not up yet (or a lost datagram): next round
                await asyncio.sleep(0.1)
                continue
            seen["reads"] += 1
            seen["first"] = seen.get("first") or time.time()
            seen["last"] = time.time()
            if slots[DR_PRIORITY - 1] is not None:
                seen["written"].append((time.time(), slots[DR_PRIORITY - 1]))
            seen["beats"].add(beat)
            await asyncio.sleep(0.1)


def test_b3_excluded_on_the_event_date_leaves_its_bms_slot_empty(tmp_path: Path) -> None:
    began = time.monotonic()
    config = load_campus()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log_path = tmp_path / "decisions.jsonl"
    virtual = plan_campus(config, tmp_path, HEARTBEAT_S)
    seen: dict[str, Any] = {"reads": 0, "written": [], "beats": set()}
    errors: list[BaseException] = []
    stop, watching = threading.Event(), threading.Event()

    def watch() -> None:
        try:
            asyncio.run(_watch(virtual.endpoints["B3"].bacnet_port, stop, watching, seen))
        except BaseException as exc:  # reported after the run
            errors.append(exc)
            watching.set()

    # the operator's BACnet client first: on a loaded host it took 25 s to start
    watcher = threading.Thread(target=watch, daemon=True)
    watcher.start()
    assert watching.wait(60.0) and not errors, errors
    clock = CampusClock(epoch=time.time() + WARMUP_S, origin_s=START, time_scale=SCALE)
    common = ["--time-scale", repr(SCALE), "--epoch", repr(clock.epoch),
              "--start", iso(START), "--duration", repr(END - START),
              "--campus", str(DEFAULT_CAMPUS)]
    zenoh = ["--zenoh-mode", "client", "--connect", endpoint]

    console = console_runner(log_path, zenoh)

    def agent(building: str) -> list[str]:
        return [PY, "-m", "edge_agent.cli.agent", *common, "--building", building, "--mode",
                DEFAULT_MODE, *zenoh, "--record", str(tmp_path / f"{building}.jsonl"),
                *(virtual.agent_arguments(building) if building == "B3" else []),
                *(["--scenario", "A"] if building == config.leader else [])]

    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        bms = procs.start("bms-B3", bms_command(virtual, "B3", DEFAULT_CAMPUS, SCALE,
                                                clock.epoch, iso(START)), stdout_pipe=True)
        assert ready(bms, 30.0), procs.log("bms-B3")
        procs.start("meter", [PY, "-m", "edge_agent.cli.meter", *common, *zenoh])
        for building in (b for b in config.ids if b != "B3"):
            procs.start(building, agent(building))
        clock.sleep_until(at("15:31"))
        ran = console("exclude", "B3", "--on", "2026-07-15", "--reason", "exams", "--yes")
        assert ran.returncode == 0, ran.stdout + ran.stderr
        assert "plan v1 accepted by B0: 2026-07-15 16:00 PDT → 300 kW" in ran.stdout, ran.stdout
        assert "excluded   B3 excluded" in ran.stdout  # previewed without it
        wait_for(lambda: seen["reads"] > 0, 10.0, "the first BACnet read of B3's slots")
        b3_started = time.time()
        procs.start("B3", agent("B3"))  # its agent joins late, on the excluded day
        assert b3_started < clock.wall_time(at("16:00")), "B3 started after the event began"
        procs.wait_ok([*config.ids, "meter"], 120.0)
        stop.set()
        watcher.join(10.0)
        bms_log = procs.log("bms-B3")
        agent_log = procs.log("B3")
    wall = time.monotonic() - began
    print(f"{seen['reads']} reads of B3's priority array, {len(seen['written'])} with priority "
          f"{DR_PRIORITY} written; {len(seen['beats'])} heartbeat values; wall {wall:.0f} s")
    assert not errors, errors
    # read from before B3's agent started to after the event, at least every ~0.5 s
    assert seen["first"] < b3_started and seen["last"] > clock.wall_time(END)
    assert seen["reads"] >= (seen["last"] - seen["first"]) / 0.5
    assert seen["written"] == [], seen["written"][:5]
    assert "excluded today: not following" in agent_log
    assert "following, P_ref seeded" not in agent_log  # the local loop never took the slot
    # nothing to hand back: not even a Null at exit on the slot it never wrote
    assert "relinquished priority" not in agent_log.replace(
        f"relinquished priority {DR_PRIORITY} of analog-value,2", "")
    assert len(seen["beats"]) > 10  # the heartbeat kept running
    assert "watchdog: heartbeat unchanged" not in bms_log
