"""deploy/virtual_bms/device.py over real BACnet/IP and Modbus TCP on loopback, with plain clients.

The objects and units of the point-list contract, the priority array (a DR write at 10, an
operator's override at 8 and its release), the meters (Modbus FLOAT32 in both word orders, the
BACnet AI), the thermostat (power follows the effective setpoint, not a power command), the
heartbeat watchdog, and a clean stop on SIGTERM.
"""

from __future__ import annotations

import asyncio
import itertools
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
from campus_time import at, iso
from pymodbus.client import AsyncModbusTcpClient
from support import PY, Processes, processes

from deploy.virtual_bms.campus import VIRTUAL_BMS, free_udp_port, ready
from deploy.virtual_bms.clients import BacnetClient, read_float32
from deploy.virtual_bms.points import BmsEndpoints, render_point_list
from edge_agent.config.campus import CampusConfig
from edge_agent.net.session import free_port

pytestmark = pytest.mark.integration

TIMEOUT_S = 2.0  # the watchdog's, wall seconds
SCALE = 60.0


def start_bms(procs: Processes, building: str, *extra: str, epoch: float | None = None
              ) -> tuple[int, int]:
    bacnet, modbus = free_udp_port(), free_port()
    command = [*VIRTUAL_BMS, "--building", building,
               "--bacnet-address", f"127.0.0.1/32:{bacnet}", "--device-instance", "3003",
               "--modbus-port", str(modbus), "--time-scale", repr(SCALE),
               "--epoch", repr(time.time() if epoch is None else epoch),
               "--start", iso(at("16:00")),
               "--heartbeat-timeout", repr(TIMEOUT_S), *extra]
    process = procs.start(f"bms-{building}", command, stdout_pipe=True)
    assert ready(process, 30.0), procs.log(f"bms-{building}")
    return bacnet, modbus


async def _exercise(bacnet: int, modbus: int) -> dict[str, object]:
    seen: dict[str, object] = {}
    meter = AsyncModbusTcpClient("127.0.0.1", port=modbus)
    await meter.connect()
    try:
        async with BacnetClient(free_udp_port()) as c:
            seen["zone"] = float(await c.read(bacnet, "analog-input,1"))
            seen["zone_units"] = str(await c.read(bacnet, "analog-input,1", "units"))
            seen["setpoint_units"] = str(await c.read(bacnet, "analog-value,1", "units"))
            seen["default"] = float(await c.read(bacnet, "analog-value,1",
                                                 "relinquish-default"))
            seen["power_units"] = str(await c.read(bacnet, "analog-input,10", "units"))
            seen["power0_modbus"] = await read_float32(meter)
            seen["power0_bacnet"] = float(await c.read(bacnet, "analog-input,10"))
            seen["slots0"] = await c.priority_array(bacnet)
            # DR: 1 °C up at priority 10, with a live heartbeat, 3 s wall = 3 min campus
            await c.write(bacnet, "analog-value,1", 26.0, 10)
            n = await c.beat(bacnet, 3.0)
            seen["dr_effective"] = float(await c.read(bacnet, "analog-value,1"))
            seen["dr_power"] = await read_float32(meter)
            # an operator overrides at 8: it wins, slot 10 is kept
            await c.write(bacnet, "analog-value,1", 24.0, 8)
            n = await c.beat(bacnet, 0.6, n)
            seen["override_effective"] = float(await c.read(bacnet, "analog-value,1"))
            seen["override_slots"] = await c.priority_array(bacnet)
            await c.write(bacnet, "analog-value,1", None, 8)
            n = await c.beat(bacnet, 0.6, n)
            seen["released_effective"] = float(await c.read(bacnet, "analog-value,1"))
            # the agent "dies": no more beats; the watchdog releases 10 after TIMEOUT_S
            silent = time.monotonic()
            while (await c.priority_array(bacnet))[9] is not None:
                assert time.monotonic() - silent < TIMEOUT_S + 3.0, "watchdog did not trip"
                await asyncio.sleep(0.1)
            seen["released_after_s"] = time.monotonic() - silent
            seen["watchdog_effective"] = float(await c.read(bacnet, "analog-value,1"))
            seen["heartbeat_slots"] = await c.priority_array(bacnet, "analog-value,2")
            power_at_release = await read_float32(meter)
            await asyncio.sleep(2.0)
            seen["power_recovering"] = (power_at_release, await read_float32(meter))
    finally:
        meter.close()
    return seen


@pytest.mark.exclusive  # asserts on wall-clock timing
def test_priority_array_meters_and_watchdog(tmp_path: Path) -> None:
    with processes(tmp_path) as procs:
        bacnet, modbus = start_bms(procs, "B3")
        seen = asyncio.run(_exercise(bacnet, modbus))
        process = procs.children["bms-B3"]
        process.send_signal(signal.SIGTERM)
        assert process.wait(5.0) == 0
        log = procs.log("bms-B3")
    baseline = 70 * (30.0 - 25.0) / (2.5 * 1.0)  # B3 at 16:00: n(θamb − θset)/(ηR) = 140 kW
    assert seen["zone"] == pytest.approx(25.0, abs=0.01)
    assert seen["zone_units"] == seen["setpoint_units"] == "degrees-celsius"
    assert seen["power_units"] == "kilowatts"
    assert seen["default"] == 25.0
    assert seen["power0_modbus"] == pytest.approx(baseline, abs=0.5)
    assert seen["power0_bacnet"] == pytest.approx(seen["power0_modbus"], abs=0.5)
    assert seen["slots0"] == [None] * 16
    assert seen["dr_effective"] == 26.0
    # K_p = 87.5 kW/°C: the thermostat sheds ~87 kW at ū = 35 kW/min, ~2.5 campus minutes
    assert baseline - 95.0 < float(seen["dr_power"]) < baseline - 70.0  # type: ignore[arg-type]
    assert seen["override_effective"] == 24.0
    slots = seen["override_slots"]
    assert isinstance(slots, list) and slots[7] == 24.0 and slots[9] == 26.0
    assert seen["released_effective"] == 26.0
    assert TIMEOUT_S - 0.5 < float(seen["released_after_s"]) < TIMEOUT_S + 1.5  # type: ignore[arg-type]
    assert seen["watchdog_effective"] == 25.0  # the building's own setpoint again
    assert seen["heartbeat_slots"] == [None] * 16
    before, after = seen["power_recovering"]  # type: ignore[misc]
    assert after > before + 20.0  # heading back to baseline at the ramp limit
    assert log.count("watchdog:") == 1, log
    assert "stopped at" in log


async def _units_and_word_order(bacnet: int, modbus: int) -> tuple[float, str, float, float]:
    meter = AsyncModbusTcpClient("127.0.0.1", port=modbus)
    await meter.connect()
    try:
        async with BacnetClient(free_udp_port()) as c:
            return (float(await c.read(bacnet, "analog-input,1")),
                    str(await c.read(bacnet, "analog-input,1", "units")),
                    float(await c.read(bacnet, "analog-value,1", "relinquish-default")),
                    await read_float32(meter, "little"))
    finally:
        meter.close()


def test_fahrenheit_and_little_word_order(tmp_path: Path) -> None:
    with processes(tmp_path) as procs:
        bacnet, modbus = start_bms(procs, "B0", "--fahrenheit", "--word-order", "little")
        zone, units, default, power = asyncio.run(_units_and_word_order(bacnet, modbus))
    assert zone == pytest.approx(77.0, abs=0.02) and default == pytest.approx(77.0)
    assert units == "degrees-fahrenheit"
    assert power == pytest.approx(100 * 5.0 / (2.5 * 1.5), abs=0.5)  # B0's baseline


def test_unknown_building_is_a_one_line_error(tmp_path: Path) -> None:
    result = subprocess.run([*VIRTUAL_BMS, "--building", "B9", "--bacnet-address",
                             "127.0.0.1/32:1", "--device-instance", "1", "--modbus-port", "1"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "no building 'B9'" in result.stderr and "Traceback" not in result.stderr


@pytest.mark.parametrize("heartbeat", ["plain", "binary"])
def test_an_agent_drives_each_heartbeat_and_the_watchdog_releases_it(
        tmp_path: Path, campus_config: CampusConfig, heartbeat: str) -> None:
    """A BMS whose heartbeat is a plain analog value (no priority array) or a binary value:
    the agent writes the setpoint at 10 through it, and once SIGKILLed the BMS's watchdog
    releases priority 10 within its timeout (the agent had nothing to say)."""
    with processes(tmp_path) as procs:
        epoch = time.time()  # one campus clock for the BMS and the agent
        bacnet, modbus = start_bms(procs, "B3", "--heartbeat", heartbeat, epoch=epoch)
        points = tmp_path / "B3.toml"
        points.write_text(render_point_list(
            campus_config.building("B3"),
            BmsEndpoints(bacnet_port=bacnet, device_instance=3003,
                         agent_bacnet_port=free_udp_port(), modbus_port=modbus),
            TIMEOUT_S, heartbeat=heartbeat))
        agent = procs.start("B3", [
            PY, "-m", "edge_agent.cli.agent", "--building", "B3", "--plant", "bms",
            "--points", str(points), "--plant-state", str(tmp_path / "B3-plant.json"),
            "--zenoh-mode", "peer", "--listen", f"tcp/127.0.0.1:{free_port()}",
            "--time-scale", repr(SCALE), "--epoch", repr(epoch), "--start", iso(at("16:00"))])
        slots = asyncio.run(_watch_release(bacnet, agent, heartbeat))
        log = procs.log("bms-B3")
    assert slots["following"][9] is not None, procs.log("B3")  # the agent's write at 10
    assert slots["beats"] >= 3, slots  # the heartbeat changed, tick after tick
    assert TIMEOUT_S - 0.5 < slots["released_after_s"] < TIMEOUT_S + 1.5, slots
    assert slots["released"] == [None] * 16
    assert log.count("watchdog:") == 1, log


async def _watch_release(bacnet: int, agent: subprocess.Popen[bytes], heartbeat: str
                         ) -> dict[str, Any]:
    beat_object = "binary-value,2" if heartbeat == "binary" else "analog-value,2"
    seen: dict[str, Any] = {"beats": 0}
    async with BacnetClient(free_udp_port()) as c:
        deadline = time.monotonic() + 30.0
        values = []
        # a tick is 83 ms at 60x: sample faster than the binary value toggles
        while time.monotonic() < deadline and len(values) < 40:
            slots = await c.priority_array(bacnet, "analog-value,1")
            if slots[9] is not None:
                values.append(str(await c.read(bacnet, beat_object)))
            await asyncio.sleep(0.02)
        seen["following"] = slots
        seen["beats"] = sum(1 for a, b in itertools.pairwise(values) if a != b)
        agent.kill()  # no relinquish: the watchdog's job
        agent.wait()
        killed = time.monotonic()
        while time.monotonic() - killed < TIMEOUT_S + 5.0:
            slots = await c.priority_array(bacnet, "analog-value,1")
            if slots[9] is None:
                break
            await asyncio.sleep(0.05)
        seen["released_after_s"] = time.monotonic() - killed
        seen["released"] = slots
    return seen
