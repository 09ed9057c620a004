"""ReplayAdapter: measurements from a CSV behind the Plant interface."""

from __future__ import annotations

from pathlib import Path

import pytest
from campus_time import CALENDAR, at

from edge_agent.plant.base import Plant
from edge_agent.plant.replay import ReplayAdapter


def test_times_of_day_play_back_every_day(tmp_path: Path) -> None:
    path = tmp_path / "bms.csv"
    path.write_text("time,temperature_c,power_kw,ambient_c\n"
                    "16:00,24.0,200,30\n16:10,24.5,150,30.5\n")
    adapter = ReplayAdapter(path, CALENDAR)
    assert isinstance(adapter, Plant)
    mid = adapter.read(at("16:05"))
    assert (mid.temperature_c, mid.power_kw, mid.ambient_c) == (24.25, 175.0, 30.25)
    assert mid.ambient_measured  # a trend log's outdoor air is a measurement
    assert adapter.read(at("16:05") + 86400.0) == mid  # the next day too
    assert adapter.read(at("09:00")).power_kw == 200.0  # held flat before the span
    adapter.command_ramp(-0.2, at("16:00"), 5.0)
    assert adapter.commands == [(at("16:00"), -0.2)] and adapter.true_temperature() is None


def test_calendar_instants_local_with_an_offset_or_unix(tmp_path: Path) -> None:
    path = tmp_path / "trend.csv"
    path.write_text("time,temperature_c,power_kw,ambient_c\n"
                    "2026-07-15T16:00,24.0,200,30\n"
                    f"{at('16:10'):.0f},24.5,150,30.5\n"
                    "2026-07-15T16:20:00-07:00,25.0,100,31\n")
    adapter = ReplayAdapter(path, CALENDAR)
    assert adapter.read(at("16:15")).power_kw == 125.0
    assert adapter.read(at("16:15") + 86400.0).power_kw == 100.0  # one day, not repeated


@pytest.mark.parametrize(("body", "message"), [
    ("time,temperature_c\n1,2\n", "missing column"),
    ("time,temperature_c,power_kw,ambient_c\n16:00,24,200,30\n"
     "2026-07-15T16:10,24,200,30\n", "not both"),
    ("time,temperature_c,power_kw,ambient_c\n16:00,24,nan,30\n", "finite"),
    ("time,temperature_c,power_kw,ambient_c\n4pm:00,24,200,30\n", "trend.csv:2:"),
    ("time,temperature_c,power_kw,ambient_c\n", "no measurements"),
])
def test_bad_files_are_one_line_with_the_file(tmp_path: Path, body: str, message: str) -> None:
    path = tmp_path / "trend.csv"
    path.write_text(body)
    with pytest.raises(ValueError, match=message):
        ReplayAdapter(path, CALENDAR)
