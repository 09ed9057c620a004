"""``virtual-bms --physics energyplus`` over real BACnet/IP and Modbus TCP, paced at 120x.

A real EnergyPlus run (ASHRAE 90.1 small office, Denver TMY3, Wednesday 2026-07-15, from
13:50 local daylight time) behind the same objects as the eq. (1) BMS: the relinquish
default is the building's own occupied cooling setpoint (about 23.9 degC), the zone holds it,
a +2 degC write at the DR priority (with a live heartbeat) raises every zone's setpoint and
cuts the meter's power, the release gives the schedule back, and EnergyPlus keeps up with the
campus clock.
"""

from __future__ import annotations

import asyncio
import signal
import time
from pathlib import Path
from typing import Any

import pytest
from pymodbus.client import AsyncModbusTcpClient
from support import Processes, processes

from deploy.virtual_bms.campus import VIRTUAL_BMS, free_udp_port, ready
from deploy.virtual_bms.clients import BacnetClient, read_float32
from edge_agent.net.session import free_port

# EnergyPlus runs flat out on a core (its warm-up and catch-up): beside a campus at 200x it
# made a fifth of the agents' inputs late, and the campus beside it slowed its pacing
pytestmark = [pytest.mark.integration, pytest.mark.exclusive]

SCALE = 120.0  # two campus minutes per wall second


def start_bms(procs: Processes, tmp_path: Path) -> tuple[int, int]:
    bacnet, modbus = free_udp_port(), free_port()
    command = [*VIRTUAL_BMS, "--physics", "energyplus", "--model", "office_small",
               "--weather", "denver", "--date", "2026-07-15", "--building", "E1",
               "--bacnet-address", f"127.0.0.1/32:{bacnet}", "--device-instance", "3101",
               "--modbus-port", str(modbus), "--time-scale", repr(SCALE),
               "--epoch", repr(time.time()), "--start", "2026-07-15T13:50:00-06:00",
               "--heartbeat-timeout", "3", "--run-dir", str(tmp_path / "eplus"),
               "--campus", str(tmp_path / "no-such-campus.toml")]  # never read
    process = procs.start("bms-E1", command, stdout_pipe=True)
    assert ready(process, 120.0), procs.log("bms-E1")
    return bacnet, modbus


async def _exercise(bacnet: int, modbus: int) -> dict[str, Any]:
    seen: dict[str, Any] = {}
    meter = AsyncModbusTcpClient("127.0.0.1", port=modbus)
    await meter.connect()
    try:
        async with BacnetClient(free_udp_port()) as c:
            seen["default"] = float(await c.read(bacnet, "analog-value,1",
                                                 "relinquish-default"))
            seen["zone0"] = float(await c.read(bacnet, "analog-input,1"))
            seen["outdoor"] = float(await c.read(bacnet, "analog-input,3"))
            powers = []
            for _ in range(4):  # 6 campus minutes on the building's own schedule
                powers.append(await read_float32(meter))
                await asyncio.sleep(0.75)
            seen["power_own"] = sum(powers) / len(powers)
            seen["power0_bacnet"] = float(await c.read(bacnet, "analog-input,10"))
            await c.write(bacnet, "analog-value,1", seen["default"] + 2.0, 10)
            n = await c.beat(bacnet, 6.0, 1)  # 12 campus minutes at +2 degC
            seen["dr_effective"] = float(await c.read(bacnet, "analog-value,1"))
            seen["dr_zone"] = float(await c.read(bacnet, "analog-input,1"))
            seen["dr_power"] = await read_float32(meter)
            await c.write(bacnet, "analog-value,1", None, 10)
            await c.beat(bacnet, 1.0, n)
            seen["released_effective"] = float(await c.read(bacnet, "analog-value,1"))
    finally:
        meter.close()
    return seen


def test_energyplus_building_behind_bacnet_and_modbus(tmp_path: Path) -> None:
    with processes(tmp_path) as procs:
        bacnet, modbus = start_bms(procs, tmp_path)
        seen = asyncio.run(_exercise(bacnet, modbus))
        process = procs.children["bms-E1"]
        process.send_signal(signal.SIGTERM)
        assert process.wait(15.0) == 0, procs.log("bms-E1")
        log = procs.log("bms-E1")
    # the building's own occupied cooling setpoints (75 degF in most of the floor area),
    # held by its own HVAC
    assert 23.8 < seen["default"] < 24.1, seen
    assert seen["zone0"] == pytest.approx(seen["default"], abs=0.3), seen
    assert 25.0 < seen["outdoor"] < 38.0, seen  # a Denver July afternoon
    assert 8.0 < seen["power_own"] < 20.0, seen  # ~12 kW, the small office at 14:00
    assert seen["power0_bacnet"] == pytest.approx(seen["power_own"], rel=0.2)
    assert seen["dr_effective"] == pytest.approx(seen["default"] + 2.0, abs=1e-3)
    assert seen["dr_zone"] > seen["default"] + 1.0, seen  # the zones float up to it
    assert seen["dr_power"] < seen["power_own"] - 1.0, seen  # cooling sheds
    assert seen["released_effective"] == pytest.approx(seen["default"], abs=0.05)
    lag = float(log.split(" campus s behind")[0].rsplit(", ", 1)[1])
    # paced: never ahead; behind by at most the one-minute hold and the compute of the step
    # under way (0.25 wall s at most here: 30 campus s; 64 s was seen on a loaded CI host)
    assert 0.0 <= lag < 60.0 + 0.25 * SCALE, log
    assert "EnergyPlus office_small in denver, 5 conditioned zones" in log
