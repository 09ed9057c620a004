"""Hosts with a clock off or another campus file: dashboard events and status notes."""

from __future__ import annotations

import time

from edge_agent.config.campus import load_campus
from edge_agent.net.wire import BuildingState, Decoder
from leader_console.campus.health import HostHealth
from leader_console.campus.link import CampusView
from leader_console.campus.status import campus_status, render_status
from leader_console.planning.counterfactual import CampusCounterfactual

OURS, THEIRS = "0123456789abcdef", "fedcba9876543210"


def _state(sender: str, tick: int, wall: float, digest: str = OURS) -> bytes:
    return BuildingState(
        sender=sender, seq=tick, tick=tick, campus_time_s=57600.0 + 5 * tick, wall_time_s=wall,
        comfort_index=0.5, comfort_rate=0.0, input_effect=0.0, temperature_c=25.0,
        power_kw=100.0, ramp_kw_per_s=0.0, measured_comfort_index=0.5,
        rejected={"campus": 3} if sender == "B4" else {}, campus_digest=digest).encode()


def test_clock_and_campus_events_and_status_notes() -> None:
    campus = load_campus()
    decoder = Decoder(campus_digest=OURS)
    health = HostHealth(decoder)
    view = CampusView()
    for tick in range(3):
        now = time.time()
        for b in ("B0", "B1", "B2", "B4"):
            message = decoder.decode_building(
                _state(b, tick, now + (0.6 if b == "B2" else 0.0)), BuildingState,
                f"dr/{campus.name}/building/{b}/state", campus.ids)
            assert message is not None
            view.states[b] = message
        assert decoder.decode_building(_state("B3", tick, now, THEIRS), BuildingState,
                                       f"dr/{campus.name}/building/B3/state", campus.ids) is None
    events = health.events()
    assert len(events) == 2 and events[0].startswith("clock of B2 off by +0.")
    assert events[1].startswith(f"B3 runs another campus file (digest {THEIRS}")
    assert health.events() == []  # once, on the change
    status = campus_status(campus, view, CampusCounterfactual.from_config(campus), decoder)
    rows = {r["building"]: r for r in status["buildings"]}
    assert rows["B2"]["clock_flagged"] and 0.5 < rows["B2"]["clock_offset_s"] <= 0.6
    assert not rows["B1"]["clock_flagged"] and rows["B3"]["other_campus_digest"] == THEIRS
    text = render_status(status, None)
    lines = {line.split()[0]: line for line in text.splitlines()[2:-1]}
    assert "CLOCK OFF +0." in lines["B2"] and "CAMPUS FILE DIFFERS" in lines["B3"]
    assert "rejects campus 3" in lines["B4"]
    assert "CLOCK" not in lines["B1"] and "CAMPUS" not in lines["B1"]
