"""ReplayAdapter: measurements from a CSV behind the Plant interface."""

from __future__ import annotations

from pathlib import Path

import pytest

from edge_agent.plant.base import Plant
from edge_agent.plant.replay import ReplayAdapter


def test_replay_adapter(tmp_path: Path) -> None:
    path = tmp_path / "bms.csv"
    path.write_text("time,temperature_c,power_kw,ambient_c\n"
                    "16:00,24.0,200,30\n16:10,24.5,150,30.5\n")
    adapter = ReplayAdapter(path)
    assert isinstance(adapter, Plant)
    mid = adapter.read(16 * 3600 + 300)
    assert (mid.temperature_c, mid.power_kw, mid.ambient_c) == (24.25, 175.0, 30.25)
    assert adapter.read(0).power_kw == 200.0
    adapter.command_ramp(-0.2, 57600.0, 5.0)
    assert adapter.commands == [(57600.0, -0.2)] and adapter.true_temperature() is None
    (tmp_path / "bad.csv").write_text("time,temperature_c\n1,2\n")
    with pytest.raises(ValueError, match="missing column"):
        ReplayAdapter(tmp_path / "bad.csv")
