"""An operator's workstation on the virtual BMS: a write at priority 8 over an agent's setpoint
for a while, then its release (tests/integration/test_bms_campus.py and
tests/benchmarks/bench_override.py)."""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass
from typing import Any

from deploy.virtual_bms.clients import BacnetClient
from edge_agent.clock.campus_clock import CampusClock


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
