"""The campus of virtual BMSes and an operator's workstation on it: a write at priority 8 over
an agent's setpoint for a while, then its release (tests/integration/test_bms_campus.py and
tests/benchmarks/bench_override.py)."""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from campus_time import iso
from support import Processes, start_router

from deploy.virtual_bms.campus import VirtualCampus, plan_campus, start_all
from deploy.virtual_bms.clients import BacnetClient
from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import DEFAULT_CAMPUS, CampusConfig
from edge_agent.net.session import free_port


@dataclass(frozen=True)
class BmsCampus:
    """A router and one running virtual BMS per building, the campus clock starting at the
    epoch: the agents are the caller's (``virtual.agent_arguments``)."""

    endpoint: str
    virtual: VirtualCampus
    epoch: float
    clock: CampusClock


def start_bms_campus(procs: Processes, campus: CampusConfig, run_dir: Path, scale: float,
                     start_s: float, heartbeat_s: float, warmup_s: float,
                     heartbeats: dict[str, str] | None = None) -> BmsCampus:
    """``heartbeats``: per building the kind of its DR heartbeat (default commandable)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    start_router(procs, [endpoint])
    virtual = plan_campus(campus, run_dir, heartbeat_s, heartbeats=heartbeats)
    epoch = time.time() + warmup_s
    start_all(virtual, lambda name, command: procs.start(name, command, stdout_pipe=True),
              DEFAULT_CAMPUS, scale, epoch, iso(start_s))
    return BmsCampus(endpoint, virtual, epoch, CampusClock(epoch, start_s, scale))


@dataclass(frozen=True)
class Override:
    """An operator's write at priority 8 on ``building`` from ``on`` to ``off`` (campus s):
    ``hold`` pins the setpoint where DR had it, else the building's own setpoint."""

    building: str
    on: float
    off: float
    hold: bool


async def sleep_until(clock: CampusClock, campus_s: float) -> None:
    await asyncio.sleep(max(0.0, clock.wall_time(campus_s) - time.time()))


async def override(c: BacnetClient, clock: CampusClock, port: int, o: Override,
                   seen: dict[str, Any]) -> None:
    """Write at 8 at ``o.on`` (the priority array read before and 3 campus minutes into it, in
    ``seen``), relinquish 8 at ``o.off``."""
    await sleep_until(clock, o.on)
    seen[f"{o.on}:before"] = await c.priority_array(port)
    value = await c.read(port, "analog-value,1", "present-value" if o.hold
                         else "relinquish-default")
    await c.write(port, "analog-value,1", float(value), 8)
    await sleep_until(clock, o.on + 180.0)
    seen[f"{o.on}:during"] = await c.priority_array(port)
    await sleep_until(clock, o.off)
    await c.write(port, "analog-value,1", None, 8)
