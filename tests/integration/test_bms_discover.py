"""``edge-agent points discover`` and ``points probe`` against the virtual BMS
(deploy/virtual_bms/device.py) over real BACnet/IP and Modbus TCP, and the same through a BBMD
from another IP subnet (two network namespaces).

On loopback: discover finds the device, its draft loads with points.py as written (every role
guessed right: the plain heartbeat without a priority array, the CDAB meter), probe prints the
values the BMS serves and writes nothing (priority arrays and the heartbeat unchanged).
Across subnets: a Who-Is broadcast from the agent's subnet finds nothing; registered as a foreign
device with the BMS's BBMD, discover finds the device, and an agent on the draft (it registers
before it starts) writes its setpoint at priority 10, seen by a probe through the BBMD, and
relinquishes it on SIGTERM.
"""

from __future__ import annotations

import asyncio
import re
import subprocess
import time
import tomllib
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from campus_time import at, iso
from pymodbus.client import AsyncModbusTcpClient
from support import PY, Processes, add_namespaces, processes, wait_for

from deploy.virtual_bms.campus import VIRTUAL_BMS, free_udp_port, ready
from deploy.virtual_bms.clients import BacnetClient, read_float32
from edge_agent.bms.points import load_points
from edge_agent.net.session import free_port

pytestmark = pytest.mark.integration

POINTS = [PY, "-m", "edge_agent.cli.agent", "points"]
SCALE = 1.0  # the building barely moves during the test: the values compared are the BMS's


def start_bms(procs: Processes, address: str, *extra: str, prefix: list[str] | None = None,
              epoch: float | None = None) -> int:
    modbus = free_port()
    process = procs.start("bms", [
        *VIRTUAL_BMS, "--building", "B3", "--bacnet-address", address,
        "--device-instance", "3003", "--modbus-port", str(modbus), "--time-scale", repr(SCALE),
        "--epoch", repr(time.time() if epoch is None else epoch), "--start", iso(at("16:00")),
        *extra], prefix=prefix, stdout_pipe=True)
    assert ready(process, 30.0), procs.log("bms")
    return modbus


def run(command: list[str], prefix: list[str] | None = None, timeout_s: float = 60.0
        ) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*(prefix or []), *command], capture_output=True, text=True,
                          timeout=timeout_s, check=False)


async def _device_state(bacnet: int, modbus: int) -> dict[str, object]:
    async with BacnetClient(free_udp_port()) as c:
        client = AsyncModbusTcpClient("127.0.0.1", port=modbus)
        await client.connect()
        try:
            return {"setpoint": await c.priority_array(bacnet, "analog-value,1"),
                    "heartbeat": float(await c.read(bacnet, "analog-value,2")),
                    "zone": float(await c.read(bacnet, "analog-input,1")),
                    "power": await read_float32(client, "little")}
        finally:
            client.close()


def _row(table: str, role: str) -> str:
    return next(line for line in table.splitlines() if line.startswith(role))


def test_discover_drafts_a_point_list_that_loads_and_probe_writes_nothing(
        tmp_path: Path) -> None:
    with processes(tmp_path) as procs:
        bacnet = free_udp_port()
        modbus = start_bms(procs, f"127.0.0.1/32:{bacnet}", "--heartbeat", "plain",
                           "--word-order", "little")
        draft = tmp_path / "B3.toml"
        found = run([*POINTS, "discover", "--bacnet-address", f"127.0.0.1:{bacnet}",
                     "--device-instance", "3003", "--local-address",
                     f"127.0.0.1/32:{free_udp_port()}", "--building", "B3",
                     "--max-offset", "2 degC", "--modbus", f"127.0.0.1:{modbus}",
                     "--out", str(draft)])
        assert found.returncode == 0, found.stderr
        assert "I-Am device 3003" in found.stderr
        points = load_points(draft)  # as written: no edit
        before = asyncio.run(_device_state(bacnet, modbus))
        probed = run([*POINTS, "probe", str(draft)])
        orders = run([*POINTS, "probe", "--modbus", f"127.0.0.1:{modbus}", "--register", "0",
                      "--count", "2"])
        after = asyncio.run(_device_state(bacnet, modbus))
    assert [z.object for z in points.zone_temperatures] == ["analog-input,1"]
    assert points.actuator.object == "analog-value,1" and points.actuator.units == "degC"
    assert points.heartbeat.object == "analog-value,2"
    assert points.heartbeat.priority_array is False  # the device's plain AV, as discovered
    meter = points.meters[0]
    assert (meter.protocol, meter.first_register, meter.word_order) == ("modbus", 0, "little")
    assert points.bacnet is not None and points.bacnet.device_instance == 3003

    assert probed.returncode == 0, probed.stdout + probed.stderr
    table = probed.stdout
    zone = float(re.findall(r"([\d.]+) degC", _row(table, "zone temperature"))[0])
    power = float(re.findall(r"([\d.]+) kW", _row(table, "power meter"))[0])
    zones = sorted([float(before["zone"]), float(after["zone"])])  # type: ignore[arg-type]
    powers = sorted([float(before["power"]), float(after["power"])])  # type: ignore[arg-type]
    assert zones[0] - 1e-3 <= zone <= zones[1] + 1e-3, (zone, zones)
    assert powers[0] * 0.999 <= power <= powers[1] * 1.001, (power, powers)
    assert "10: empty" in _row(table, "actuator") and "at priority 10" in _row(table, "actuator")
    assert "without a priority" in _row(table, "heartbeat")
    assert "nothing was written" in table
    # nothing was written: no slot taken, the plain heartbeat still at its initial 0
    assert before["setpoint"] == after["setpoint"] == [None] * 16
    assert before["heartbeat"] == after["heartbeat"] == 0.0

    assert orders.returncode == 0, orders.stderr
    cdab = float(_row(orders.stdout, "float32").split()[2])  # columns ABCD CDAB BADC DCBA
    assert powers[0] * 0.999 <= cdab <= powers[1] * 1.001, orders.stdout


# --- across IP subnets, through a BBMD ---------------------------------------------------
SITE, BMS_HOST = "10.78.1.2", "10.78.2.2"  # the agent's subnet, the BMS's subnet


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=False)


@pytest.fixture
def subnets() -> Iterator[dict[str, list[str]]]:
    """Two namespaces on two IP subnets joined by one routed veth link: the agent's
    (10.78.1.2/24) and the BMS's (10.78.2.2/24).  Unicast is routed between them; a broadcast
    stays on its own subnet."""
    tag = uuid.uuid4().hex[:6]
    names = {"site": f"dr-site-{tag}", "bms": f"dr-bms-{tag}"}
    created: list[str] = []
    try:
        add_namespaces(names.values(), created)
        site, bms = f"vs{tag}", f"vb{tag}"
        steps = [("link", "add", site, "type", "veth", "peer", "name", bms),
                 ("link", "set", site, "netns", names["site"]),
                 ("link", "set", bms, "netns", names["bms"]),
                 ("-n", names["site"], "addr", "add", f"{SITE}/24", "dev", site),
                 ("-n", names["bms"], "addr", "add", f"{BMS_HOST}/24", "dev", bms),
                 ("-n", names["site"], "link", "set", site, "up"),
                 ("-n", names["bms"], "link", "set", bms, "up"),
                 ("-n", names["site"], "link", "set", "lo", "up"),
                 ("-n", names["bms"], "link", "set", "lo", "up"),
                 ("-n", names["site"], "route", "add", "10.78.2.0/24", "dev", site),
                 ("-n", names["bms"], "route", "add", "10.78.1.0/24", "dev", bms)]
        for step in steps:
            result = _ip(*step)
            if result.returncode != 0:
                pytest.skip(f"cannot build the link: ip {' '.join(step)}: "
                            f"{result.stderr.strip()}")
        yield {k: ["ip", "netns", "exec", v] for k, v in names.items()}
    finally:
        for ns in created:
            _ip("netns", "del", ns)


def test_an_agent_on_another_subnet_reaches_the_bms_through_its_bbmd(
        tmp_path: Path, subnets: dict[str, list[str]]) -> None:
    site = subnets["site"]
    with processes(tmp_path) as procs:
        epoch = time.time()
        start_bms(procs, f"{BMS_HOST}/24:47808", "--bbmd", prefix=subnets["bms"], epoch=epoch)
        who_is = ["discover", "--bacnet-address", "*", "--who-is-range", "3003-3003",
                  "--local-address", f"{SITE}/24:47809", "--timeout", "1"]
        alone = run([*POINTS, *who_is], prefix=site)
        draft = tmp_path / "B3.toml"
        through = run([*POINTS, *who_is, "--bbmd", f"{BMS_HOST}:47808", "--ttl", "60 s",
                       "--building", "B3", "--max-offset", "2 degC", "--out", str(draft)],
                      prefix=site)
        assert through.returncode == 0, through.stderr
        points = load_points(draft)
        # the probe: another foreign device of the same BBMD (its own port)
        probe_file = tmp_path / "probe.toml"
        probe_file.write_text(draft.read_text().replace(f"{SITE}/24:47809", f"{SITE}/24:47810"))
        agent = procs.start("B3", [
            PY, "-m", "edge_agent.cli.agent", "--building", "B3", "--plant", "bms",
            "--points", str(draft), "--plant-state", str(tmp_path / "B3-plant.json"),
            "--zenoh-mode", "peer", "--listen", f"tcp/127.0.0.1:{free_port()}",
            "--time-scale", repr(SCALE), "--epoch", repr(epoch), "--start", iso(at("16:00"))],
            prefix=site)

        def slot() -> str | None:
            row = _row(run([*POINTS, "probe", str(probe_file)], prefix=site).stdout,
                       "actuator")
            return row if "10: holds" in row else None
        held = wait_for(slot, 40.0, f"the agent's write at 10\n{procs.log('B3')[-2000:]}")
        agent.terminate()
        assert agent.wait(15.0) == 0, procs.log("B3")
        released = run([*POINTS, "probe", str(probe_file)], prefix=site).stdout
    assert alone.returncode == 1 and "no device answered" in alone.stderr, alone.stderr
    assert "registered with BBMD 10.78.2.2:47808" in through.stderr, through.stderr
    assert "I-Am device 3003 at 10.78.2.2" in through.stderr, through.stderr  # port 47808
    assert points.bacnet is not None and points.bacnet.bbmd == f"{BMS_HOST}:47808"
    assert tomllib.loads(draft.read_text())["bacnet"]["ttl"] == "60 s"
    # the agent's write: the setpoint base (25 °C), moving at most 0.5 °C/min since
    assert abs(float(re.findall(r"10: holds ([\d.]+)", held)[0]) - 25.0) < 0.3, held
    assert "registered as a foreign device with BBMD 10.78.2.2:47808" in procs.log("B3")
    assert "10: empty" in _row(released, "actuator"), released
    assert "relinquished priority 10" in procs.log("B3"), procs.log("B3")
