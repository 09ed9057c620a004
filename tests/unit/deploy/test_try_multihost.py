"""The lab's campus at real time runs where it is afternoon (deploy/try_multihost.py)."""

from __future__ import annotations

import tomllib
from datetime import UTC, datetime
from pathlib import Path

import pytest

from deploy.try_multihost import afternoon_zone, with_time_zone
from edge_agent.clock.calendar import CampusCalendar
from edge_agent.config.campus import DEFAULT_CAMPUS, load_campus


@pytest.mark.parametrize("utc", ["2026-12-24T05:41:00", "2026-07-15T16:00:00",
                                 "2026-03-01T23:59:00", "2026-03-01T00:31:00",
                                 "2026-03-01T04:29:00"])
def test_afternoon_zone_puts_the_lab_at_four_pm(utc: str) -> None:
    now = datetime.fromisoformat(utc).replace(tzinfo=UTC).timestamp()
    local = CampusCalendar(afternoon_zone(now)).local(now)
    minutes = local.hour * 60 + local.minute
    assert 15 * 60 + 30 <= minutes <= 16 * 60 + 30, (utc, afternoon_zone(now), local)


def test_with_time_zone_replaces_or_adds_the_top_level_entry(tmp_path: Path) -> None:
    text = DEFAULT_CAMPUS.read_text()
    changed = with_time_zone(text, "Etc/GMT-3")
    (tmp_path / "campus.toml").write_text(changed)
    campus = load_campus(tmp_path / "campus.toml")
    assert campus.time_zone == "Etc/GMT-3"
    assert campus.ids == load_campus(DEFAULT_CAMPUS).ids
    without = "\n".join(line for line in text.splitlines() if not line.startswith("time_zone"))
    assert tomllib.loads(with_time_zone(without, "Etc/GMT+8"))["time_zone"] == "Etc/GMT+8"
