"""What this agent last wrote at its priority, kept beside its plant state, and the claim of
that priority at start (beyond the paper).

Another writer at the DR priority (a second integration, an operator's tool) must not be
erased: at start the agent relinquishes a write at its priority only if it is its own earlier
write (a crash left it), and refuses to start otherwise (docs/integrator.md, "An exclusive
priority").  The record names the device it is about: a record of another device (a replaced
controller, a test's fresh virtual BMS) is no record.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from edge_agent.bms.device_io import DeviceError
from edge_agent.bms.points import Heartbeat, PointList, PointsError
from edge_agent.config.state import write_json_atomic


class OwnWrites:
    """Per BACnet object, the value this agent last wrote (None: nothing there of ours)."""

    def __init__(self, path: Path | None, device: str) -> None:
        self.path = path
        self.device = device
        self.values: dict[str, float] = self._load()

    def _load(self) -> dict[str, float]:
        if self.path is None or not self.path.exists():
            return {}
        try:
            data = json.loads(self.path.read_text())
        except (OSError, ValueError):
            return {}  # unreadable: no record, so a write at our priority is refused
        if not isinstance(data, dict) or data.get("device") != self.device or \
                not isinstance(data.get("writes"), dict):
            return {}
        return {str(obj): float(v) for obj, v in data["writes"].items()
                if isinstance(v, int | float) and math.isfinite(v)}

    def is_ours(self, obj: str, value: float, tolerance: float = 0.0) -> bool:
        """``value`` at our priority is what we last wrote there (a BMS may round it)."""
        recorded = self.values.get(obj)
        return recorded is not None and abs(recorded - value) <= tolerance + \
            1e-6 * max(1.0, abs(value))  # a BACnet Real holds 7 digits

    def record(self, obj: str, value: float) -> None:
        if self.values.get(obj) != value:
            self.values[obj] = value
            self._save()

    def forget(self, *objects: str) -> None:
        dropped = [self.values.pop(obj, None) for obj in objects]
        if any(v is not None for v in dropped):
            self._save()

    def _save(self) -> None:
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            write_json_atomic(self.path, {"schema_version": 1, "device": self.device,
                                          "writes": self.values})


def commanded(points: PointList) -> list[tuple[str, str]]:
    """(name, object) of what the agent writes at its priority: the actuator, and the
    heartbeat if it has a priority array."""
    beat = points.heartbeat
    return [*([(beat.name, beat.object)] if beat.priority_array else []),
            (points.actuator.name, points.actuator.object)]


def check_heartbeat(beat: Heartbeat, read_priority_array: Callable[[str], Any]) -> None:
    """The point list says whether the heartbeat has a priority array: the device agrees,
    else PointsError says what to change."""
    try:
        read_priority_array(beat.object)
        commandable = True
    except DeviceError as exc:
        if exc.reason != "device-error":
            raise
        commandable = False
    if commandable != beat.priority_array:
        fix = "set priority_array = false in [heartbeat]" if beat.priority_array else \
            "remove priority_array = false from [heartbeat]"
        raise PointsError(f"point {beat.name!r} ({beat.object}): the device says it has "
                          f"{'a' if commandable else 'no'} priority array: {fix}")


def claim(points: PointList, name: str, obj: str, slots: list[float | None],
          own: OwnWrites) -> bool:
    """Our priority on ``obj`` is ours alone: True if it holds our own earlier write (to be
    relinquished), False if it is empty; another writer's value raises PointsError (exit 2),
    naming the point, the value and the priority."""
    priority = points.actuator.priority
    stale = slots[priority - 1]
    if stale is None:
        return False
    resolution = points.actuator.resolution_in_units()
    tolerance = resolution if obj == points.actuator.object and resolution else 0.0
    if own.is_ours(obj, stale, tolerance):
        return True
    recorded = own.values.get(obj)
    raise PointsError(f"point {name!r} ({obj}): priority {priority} holds {stale:g}, which this "
                      f"agent did not write (its last write there: "
                      f"{'none' if recorded is None else f'{recorded:g}'}); another writer uses "
                      f"our priority: give the agent a priority of its own, or clear it at the "
                      f"BMS")
