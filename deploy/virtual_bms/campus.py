"""The BMS side of a local campus: one virtual BMS per building, and each agent's point list.

Used by ``deploy/launch.py --plant virtual-bms`` and by the tests: pick free loopback ports
(BACnet/IP over UDP, Modbus over TCP), render each building's point list into the run directory,
start one ``deploy/virtual_bms/device.py`` per building on the run's campus clock and wait for each
one's ``READY`` line.  Starting and stopping stay with the caller (its own process table, stopped
by PID).
"""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from deploy.virtual_bms.points import BmsEndpoints, render_point_list
from edge_agent.config.campus import CampusConfig
from edge_agent.net.session import free_port

VIRTUAL_BMS = [sys.executable, "-m", "deploy.virtual_bms.device"]  # virtual-bms
DEVICE_INSTANCE_BASE = 3000  # building index i → BACnet device 3000 + i
Starter = Callable[[str, list[str]], "subprocess.Popen[bytes]"]


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port nothing is bound to right now (BACnet/IP is UDP)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class VirtualCampus:
    """Where each building's virtual BMS listens and where its point list is."""

    endpoints: dict[str, BmsEndpoints]
    point_lists: dict[str, Path]
    heartbeat_timeout_s: float
    # per building, its BMS's DR heartbeat: commandable (default), plain or binary
    heartbeats: dict[str, str] = field(default_factory=dict)

    def agent_arguments(self, building: str) -> list[str]:
        return ["--plant", "bms", "--points", str(self.point_lists[building])]


def plan_campus(campus: CampusConfig, run_dir: Path, heartbeat_timeout_s: float,
                word_order: str = "big", heartbeats: dict[str, str] | None = None,
                outdoor_air: bool = False, energyplus: bool = False) -> VirtualCampus:
    """Free ports for every building; its point list written to ``run_dir/points/<id>.toml``.
    ``heartbeats``: per building the kind of its DR heartbeat (default commandable);
    ``outdoor_air``: with the BMS's outdoor-air sensor; ``energyplus``: EnergyPlus
    buildings (their local loops tuned for them)."""
    kinds = {b.id: (heartbeats or {}).get(b.id, "commandable") for b in campus.buildings}
    points_dir = run_dir / "points"
    points_dir.mkdir(parents=True, exist_ok=True)
    endpoints: dict[str, BmsEndpoints] = {}
    paths: dict[str, Path] = {}
    used: set[int] = set()
    for index, building in enumerate(campus.buildings):
        ports = [_fresh(free_udp_port, used), _fresh(free_udp_port, used),
                 _fresh(free_port, used)]
        endpoints[building.id] = BmsEndpoints(
            bacnet_port=ports[0], device_instance=DEVICE_INSTANCE_BASE + index,
            agent_bacnet_port=ports[1], modbus_port=ports[2], word_order=word_order)
        paths[building.id] = points_dir / f"{building.id}.toml"
        paths[building.id].write_text(render_point_list(building, endpoints[building.id],
                                                        heartbeat_timeout_s,
                                                        heartbeat=kinds[building.id],
                                                        outdoor_air=outdoor_air,
                                                        energyplus=energyplus))
    return VirtualCampus(endpoints, paths, heartbeat_timeout_s, kinds)


def _fresh(pick: Callable[[], int], used: set[int]) -> int:
    """A free port not handed out already in this run (the OS may offer one twice)."""
    for _ in range(100):
        port = pick()
        if port not in used:
            used.add(port)
            return port
    raise RuntimeError("no free port")


def bms_command(virtual: VirtualCampus, building: str, campus_file: Path, time_scale: float,
                epoch: float, start: str, extra: Sequence[str] = ()) -> list[str]:
    e = virtual.endpoints[building]
    return [*VIRTUAL_BMS, "--campus", str(campus_file),
            "--building", building, "--bacnet-address", e.bacnet_address,
            "--device-instance", str(e.device_instance), "--modbus-port", str(e.modbus_port),
            "--word-order", e.word_order, "--heartbeat-timeout", repr(virtual.heartbeat_timeout_s),
            "--heartbeat", virtual.heartbeats.get(building, "commandable"),
            "--time-scale", repr(time_scale), "--epoch", repr(epoch), "--start", start,
            *extra]


def start_all(virtual: VirtualCampus, start: Starter, campus_file: Path, time_scale: float,
              epoch: float, start_clock: str, timeout_s: float = 30.0,
              extra: Callable[[str], list[str]] | None = None,
              stop: threading.Event | None = None) -> dict[str, subprocess.Popen[bytes]]:
    """Start every building's BMS (``start(name, command)`` must pipe its stdout; ``extra``:
    more arguments of a building's, e.g. its ``--physics``), then wait for all of them to
    print READY; RuntimeError names the first that did not, or says ``stop`` was set first."""
    started = {b: start(f"bms-{b}", bms_command(virtual, b, campus_file, time_scale, epoch,
                                                start_clock, extra(b) if extra else []))
               for b in virtual.endpoints}
    deadline = time.monotonic() + timeout_s
    for building, process in started.items():  # started together: one deadline for all
        if not ready(process, max(1.0, deadline - time.monotonic()), stop):
            raise RuntimeError(f"the virtual BMS of {building} did not start "
                               f"(exit code {process.poll()})")
    return started


def ready(process: subprocess.Popen[bytes], timeout_s: float,
          stop: threading.Event | None = None) -> bool:
    """True once the process printed a line starting with READY on its piped stdout;
    RuntimeError if ``stop`` is set while waiting."""
    if process.stdout is None:
        raise ValueError("the process's stdout must be a pipe")
    line: list[bytes] = []
    reader = threading.Thread(target=lambda: line.append(process.stdout.readline()  # type: ignore[union-attr]
                                                         ), daemon=True)
    reader.start()
    deadline = time.monotonic() + timeout_s
    while reader.is_alive() and time.monotonic() < deadline:
        reader.join(min(0.2, max(0.0, deadline - time.monotonic())))
        if stop is not None and stop.is_set():
            raise RuntimeError("stopped while the virtual BMSs were starting")
    return bool(line) and line[0].startswith(b"READY")
