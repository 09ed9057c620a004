"""The base of a setpoint offset (edge_agent/bms/setpoint_base.py): the highest non-null slot
below ours, else the relinquish default; plausible setpoints; the slew of every write."""

from __future__ import annotations

import pytest

from edge_agent.bms.setpoint_base import SetpointBase, base_without, implausible_setpoint, slew


def slots(**at: float) -> list[float | None]:
    array: list[float | None] = [None] * 16
    for name, value in at.items():
        array[int(name[1:]) - 1] = value
    return array


def test_the_base_is_the_highest_slot_below_ours() -> None:
    assert base_without(slots(p14=23.0, p16=21.0), 10, 26.0) == SetpointBase(23.0, "priority 14")
    # ours (10) and above (an operator at 8) are not the base
    assert base_without(slots(p8=20.0, p10=27.0), 10, 26.0) == \
        SetpointBase(26.0, "relinquish default")
    assert base_without(slots(p11=22.5), 10, 0.0).value == 22.5
    assert base_without(slots(), 16, 25.0).source == "relinquish default"


@pytest.mark.parametrize(("value", "problem"), [
    (24.0, None), (10.0, None), (35.0, None),
    (0.0, "0.0 °C is outside 10–35 °C"), (35.5, "35.5 °C is outside 10–35 °C"),
])
def test_plausible_setpoints(value: float, problem: str | None) -> None:
    assert implausible_setpoint(value) == problem


def test_slew_limits_every_step() -> None:
    assert slew(26.0, 23.0, 0.05) == pytest.approx(23.05)
    assert slew(20.0, 23.0, 0.05) == pytest.approx(22.95)
    assert slew(23.01, 23.0, 0.05) == 23.01
