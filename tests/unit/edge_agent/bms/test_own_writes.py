"""The record of this agent's own writes (edge_agent/bms/own_writes.py): kept per device,
survives a restart, and an unreadable or foreign record is no record."""

from __future__ import annotations

import json
from pathlib import Path

from edge_agent.bms.own_writes import OwnWrites

DEVICE = "127.0.0.1/32:47813#3003"


def test_a_record_survives_a_restart_and_names_its_device(tmp_path: Path) -> None:
    path = tmp_path / "state" / "B3.bms-writes"
    writes = OwnWrites(path, DEVICE)
    writes.record("analog-value,1", 24.25)
    writes.record("analog-value,2", 7.0)
    again = OwnWrites(path, DEVICE)
    assert again.values == {"analog-value,1": 24.25, "analog-value,2": 7.0}
    assert again.is_ours("analog-value,1", 24.25 + 1e-7)  # as a BACnet Real holds it
    assert not again.is_ours("analog-value,1", 24.5)
    assert again.is_ours("analog-value,1", 24.5, tolerance=0.28)  # a BMS that rounds
    assert not again.is_ours("analog-value,3", 24.25)  # never written there
    again.forget("analog-value,2", "analog-value,9")
    assert OwnWrites(path, DEVICE).values == {"analog-value,1": 24.25}
    assert OwnWrites(path, "127.0.0.1/32:47999#3003").values == {}  # another device


def test_an_unreadable_record_is_no_record(tmp_path: Path) -> None:
    path = tmp_path / "B3.bms-writes"
    path.write_text("{half a file")
    assert OwnWrites(path, DEVICE).values == {}
    path.write_text(json.dumps({"device": DEVICE, "writes": {"analog-value,1": "NaN", "x": 1}}))
    assert OwnWrites(path, DEVICE).values == {"x": 1.0}
    assert OwnWrites(None, DEVICE).values == {}
