"""OpenADR 2.0b ``LOAD_CONTROL`` signals → what the campus is asked, where they mean kW.

``LOAD_CONTROL`` instructs a load controller relative to its own operation (OpenADR 2.0b
Profile Specification, signal ``LOAD_CONTROL``; openleadr's ``enums.SIGNAL_TYPE``). For a
campus, whose one load is its main meter, three of its four types mean a campus power:

* ``x-loadControlCapacity``, 0.0–1.0: operate at that fraction of the load's maximum
  consumption capacity (1.0: all of it; 0: off). The campus's capacity is the sum of its
  buildings' rated power (n·P_rated of every row of the campus file), so the payload is an
  import limit of ``fraction × capacity`` kW: the reduction is the campus baseline's peak
  over the interval less that limit (as OpenADR 3's ``IMPORT_CAPACITY_LIMIT``).
* ``x-loadControlLevelOffset``, an integer: discrete levels relative to normal operation
  (0: normal). What a level is in kW is the utility program's to say: the policy's
  ``[signals] load_control_level_offsets_kw`` maps each level to the kW shed; a level it does
  not name is refused.
* ``x-loadControlPercentOffset``: the percentage change from normal operation; a reduction is
  negative (OpenADR's sign of a change), so −20 sheds 20 % of the campus baseline (its mean
  over the interval). A positive offset (consume more) is refused: the campus only sheds.

``x-loadControlSetpoint`` is a device's setpoint (a temperature, a state of charge), not a
campus power: refused, as any other type.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

LOAD_CONTROL = "LOAD_CONTROL"
CAPACITY = "x-loadControlCapacity"
LEVEL_OFFSET = "x-loadControlLevelOffset"
PERCENT_OFFSET = "x-loadControlPercentOffset"
SETPOINT = "x-loadControlSetpoint"
MAPPED = (CAPACITY, LEVEL_OFFSET, PERCENT_OFFSET)


class LoadControlRefusedError(ValueError):
    """A LOAD_CONTROL interval that does not mean a campus power (the reason)."""


def load_control_request(kind: str, payload: float, level_offsets_kw: Mapping[str, float],
                         capacity_kw: float | None, where: str) -> dict[str, Any]:
    """The request of one interval (``RequestInterval`` fields): ``reduce_kw``; or
    ``level_kw`` with ``level_kind="limit"``; or ``share`` with ``level_kind="share"``."""
    if kind == CAPACITY:
        return _capacity(payload, capacity_kw, where)
    if kind == LEVEL_OFFSET:
        return _level_offset(payload, level_offsets_kw, where)
    if kind == PERCENT_OFFSET:
        return _percent_offset(payload, where)
    if kind == SETPOINT:
        raise LoadControlRefusedError(f"{where}: LOAD_CONTROL/{SETPOINT} is a device setpoint "
                                      "(a temperature, a state of charge), not a campus power")
    raise LoadControlRefusedError(f"{where}: LOAD_CONTROL/{kind} not supported (only "
                                  + ", ".join(MAPPED) + ")")


def _capacity(fraction: float, capacity_kw: float | None, where: str) -> dict[str, Any]:
    if not 0.0 <= fraction <= 1.0:
        raise LoadControlRefusedError(f"{where}: {CAPACITY} must be 0.0 to 1.0 (a fraction of "
                                      f"the campus's capacity), got {fraction:g}")
    if capacity_kw is None or not math.isfinite(capacity_kw) or capacity_kw <= 0:
        raise LoadControlRefusedError(f"{where}: {CAPACITY}: the campus's capacity is unknown")
    return {"level_kw": round(fraction * capacity_kw, 3), "level_kind": "limit"}


def _level_offset(level: float, table: Mapping[str, float], where: str) -> dict[str, Any]:
    if level != int(level):
        raise LoadControlRefusedError(f"{where}: {LEVEL_OFFSET} must be an integer level, got "
                                      f"{level:g}")
    if not table:
        raise LoadControlRefusedError(f"{where}: {LEVEL_OFFSET} levels mean kW only by the "
                                      "program's table: set [signals] "
                                      "load_control_level_offsets_kw in the policy")
    key = str(int(level))
    if key not in table:
        raise LoadControlRefusedError(f"{where}: {LEVEL_OFFSET} {key} is not in [signals] "
                                      "load_control_level_offsets_kw (levels "
                                      + ", ".join(sorted(table, key=int)) + ")")
    return {"reduce_kw": float(table[key])}


def _percent_offset(percent: float, where: str) -> dict[str, Any]:
    if percent > 0:
        raise LoadControlRefusedError(f"{where}: {PERCENT_OFFSET} {percent:g} % asks for more "
                                      "load; this VEN only sheds (a reduction is negative)")
    if percent < -100.0:
        raise LoadControlRefusedError(f"{where}: {PERCENT_OFFSET} {percent:g} % is below "
                                      "-100 %")
    if percent == 0:
        return {"reduce_kw": 0.0}
    return {"share": -percent / 100.0, "level_kind": "share"}
