"""A building's fault on the wire and in the console: BuildingState.fault, status notes."""

from __future__ import annotations

import json
import time
from typing import Any

import pytest

from edge_agent.config.campus import CampusConfig
from edge_agent.net.wire import BuildingState, Decoder
from leader_console.campus.link import CampusView
from leader_console.campus.status import campus_status, render_status
from leader_console.planning.counterfactual import CampusCounterfactual

KEY = "dr/c/building/B3/state"


def state(**changes: Any) -> BuildingState:
    base: dict[str, Any] = dict(
        sender="B3", seq=3, tick=7, campus_time_s=57600.0, wall_time_s=1.7e9,
        comfort_index=0.51, comfort_rate=1e-5, input_effect=-2e-7, following=1.0,
        temperature_c=24.3, power_kw=221.0, ramp_kw_per_s=-0.4, measured_comfort_index=0.5)
    return BuildingState(**{**base, **changes})


def test_fault_round_trips_and_bad_ones_are_refused() -> None:
    decoder = Decoder()
    message = decoder.decode(state(fault="override", following=0.0).encode(), BuildingState,
                             KEY, expected_sender="B3")
    assert message is not None and message.fault == "override"
    assert decoder.decode(state(seq=4, tick=8).encode(), BuildingState, KEY)
    for bad in ("x" * 33, "", "DROP TABLE", "time\nout", 7):
        data = {**json.loads(state(seq=9, tick=9).encode()), "fault": bad}
        assert decoder.decode(json.dumps(data).encode(), BuildingState, KEY) is None
    assert decoder.counts()["schema"] == 5


@pytest.mark.parametrize(("fault", "following", "note"), [
    ("override", 0.0, "OVERRIDE: not following, BMS in control"),
    ("timeout", 1.0, "TIMEOUT: holding"), (None, 1.0, None)])
def test_status_notes_show_the_fault(campus_config: CampusConfig, fault: str | None,
                                     following: float, note: str | None) -> None:
    view = CampusView()
    view.states["B3"] = state(fault=fault, following=following)
    view.arrived["B3"] = time.time()
    view.alive.add("B3")
    text = render_status(campus_status(campus_config, view,
                                       CampusCounterfactual.from_config(campus_config)), None)
    line = next(row for row in text.splitlines() if row.startswith("B3 "))
    if note is None:
        assert "OVERRIDE" not in line and "HOLDING" not in line.upper()
    else:
        assert line.endswith(note)
