"""``edge-agent --plant bms`` as a process against real BACnet/Modbus servers on loopback: it
writes at its priority and beats the heartbeat every tick, and on SIGTERM/SIGINT it hands the
building back (Null at its priority); bad point lists and unit mismatches exit 2 in one line."""

from __future__ import annotations

import signal
import time
from pathlib import Path

import pytest
from bms_devices import BacnetObjects, bms_devices
from campus_time import at, iso
from support import PY, processes

from edge_agent.bms.own_writes import OwnWrites
from edge_agent.net.session import free_port

pytestmark = pytest.mark.integration

SETPOINT, HEARTBEAT = "analog-value,1", "analog-value,2"


def agent_command(points: Path, *extra: str) -> list[str]:
    return [PY, "-m", "edge_agent.cli.agent", "--building", "B3", "--plant", "bms", "--points",
            str(points), "--zenoh-mode", "peer", "--listen", f"tcp/127.0.0.1:{free_port()}",
            "--time-scale", "20", "--epoch", repr(time.time()), "--start", iso(at("16:00")),
            *extra]


def wait_for(condition: object, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():  # type: ignore[operator]
            return True
        time.sleep(0.05)
    return False


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_agent_writes_beats_and_relinquishes_on_stop(tmp_path: Path, signum: int) -> None:
    with bms_devices(tmp_path) as devices, processes(tmp_path) as procs:
        devices.bacnet.command(SETPOINT, 22.0, 10)  # left by a crashed predecessor...
        state = tmp_path / "B3-plant.json"  # ... which recorded it beside its plant state
        OwnWrites(state.with_name(state.name + ".bms-writes"),
                  f"{devices.bacnet.address}#{devices.bacnet.instance}").record(SETPOINT, 22.0)
        agent = procs.start("B3", agent_command(devices.points_file, "--plant-state",
                                                str(state)))
        bacnet = devices.bacnet
        # a tick every 0.25 s: the heartbeat counts up, our slot holds base + offset
        assert wait_for(lambda: (bacnet.priority_array(HEARTBEAT)[9] or 0) >= 4, 20.0), \
            procs.log("B3")
        slots = bacnet.priority_array(SETPOINT)
        assert slots[9] is not None and abs(slots[9] - 25.0) <= 2.0  # within ±max_offset
        assert [p for p, v in enumerate(slots) if v is not None] == [9]
        beat = bacnet.priority_array(HEARTBEAT)[9]
        assert wait_for(lambda: bacnet.priority_array(HEARTBEAT)[9] != beat, 2.0)
        sent = time.monotonic()
        agent.send_signal(signum)
        code = agent.wait(10)
        stopped = time.monotonic() - sent
        log = procs.log("B3")
        assert code == 0, log
        # the loop stops within a second, the relinquish round takes one device timeout at
        # most (0.5 s): 3 s leaves room for a loaded 2-core VM (measured up to 2.4 s)
        assert stopped < 3.0, (stopped, log)
        assert bacnet.priority_array(SETPOINT) == [None] * 16  # the BMS has it back
        assert bacnet.present_value(SETPOINT) == 25.0  # its own schedule
        assert bacnet.priority_array(HEARTBEAT) == [None] * 16
        assert "left from a previous run: relinquished" in log


def test_another_writer_at_its_priority_exits_2_writing_nothing(tmp_path: Path) -> None:
    with bms_devices(tmp_path) as devices, processes(tmp_path) as procs:
        devices.bacnet.command(SETPOINT, 22.0, 10)  # not this agent's: no record of it
        agent = procs.start("B3", agent_command(devices.points_file, "--plant-state",
                                                str(tmp_path / "B3-plant.json")))
        assert agent.wait(30) == 2
        errors = [line for line in procs.log("B3").splitlines() if " ERROR " in line]
        assert len(errors) == 1 and "Traceback" not in procs.log("B3"), procs.log("B3")
        assert "point 'zone-setpoint' (analog-value,1): priority 10 holds 22, which this " \
            "agent did not write" in errors[0], errors[0]
        assert devices.bacnet.priority_array(SETPOINT)[9] == 22.0  # left alone
        assert devices.bacnet.priority_array(HEARTBEAT) == [None] * 16  # never beaten


def test_unit_mismatch_exits_2_naming_the_point(tmp_path: Path) -> None:
    with bms_devices(tmp_path, BacnetObjects(zone_units="degF")) as devices, \
            processes(tmp_path) as procs:
        agent = procs.start("B3", agent_command(devices.points_file))
        assert agent.wait(30) == 2
        errors = [line for line in procs.log("B3").splitlines() if " ERROR " in line]
        assert len(errors) == 1, procs.log("B3")
        assert "point 'zone-1' (analog-input,1)" in errors[0]
        assert "degrees-fahrenheit" in errors[0]
        assert "Traceback" not in procs.log("B3")


def test_point_list_checked_against_the_campus(tmp_path: Path) -> None:
    with bms_devices(tmp_path) as devices, processes(tmp_path) as procs:
        # B3's comfort tolerance is 2 °C: a 3 °C offset would leave the comfort band
        devices.write_points(actuator={
            "name": "zone-setpoint", "kind": "setpoint-offset", "object": SETPOINT,
            "priority": 10, "units": "degC", "max_offset": "3 degC", "max_rate": "1 degC/min"})
        agent = procs.start("B3", agent_command(devices.points_file))
        assert agent.wait(30) == 2
        assert "actuator.max_offset: 3 °C exceeds B3's comfort tolerance" in procs.log("B3")
        bare = procs.start("B3c", [PY, "-m", "edge_agent.cli.agent", "--building", "B3", "--plant",
                                   "bms"])
        assert bare.wait(30) == 2
        assert "--plant bms needs --points FILE" in procs.log("B3c")
        assert devices.bacnet.priority_array(SETPOINT) == [None] * 16  # nothing written
