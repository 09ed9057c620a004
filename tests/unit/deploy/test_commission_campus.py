"""deploy.energyplus.commission_campus: the bump tests it asks for, the file it writes, its
one-line errors (commissioning on EnergyPlus runs: tests/integration/test_commission_energyplus.py).
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import pytest

from deploy.energyplus.campus_plant import ENERGYPLUS_CAMPUS
from deploy.energyplus.commission_campus import bumps, main, with_header
from edge_agent.config.campus import load_campus


def test_one_bump_a_day_at_the_local_time() -> None:
    assert bumps(dt.date(2026, 7, 8), 3, "14:00") == [
        "2026-07-08T14:00/30min/+1", "2026-07-09T14:00/30min/+1", "2026-07-10T14:00/30min/+1"]


def test_the_header_and_description_say_commissioned_and_the_file_loads(tmp_path: Path) -> None:
    text = with_header(ENERGYPLUS_CAMPUS.read_text(), "# COMMISSIONED here\n")
    assert text.startswith("# COMMISSIONED here\nschema_version = 1\n")
    assert "ESTIMATED" not in text and "rows estimated" not in text
    assert "rows commissioned from their trend logs" in text
    out = tmp_path / "campus.toml"
    out.write_text(text)
    assert load_campus(out).ids == load_campus(ENERGYPLUS_CAMPUS).ids


def test_the_committed_commissioned_campus_loads_and_says_so() -> None:
    path = ENERGYPLUS_CAMPUS.with_name("campus-energyplus-commissioned.toml")
    text = path.read_text()
    assert "COMMISSIONED" in text and text.count("# FITTED") >= 6 * 5
    assert load_campus(path).ids == load_campus(ENERGYPLUS_CAMPUS).ids


def test_too_few_days_is_one_line_and_exit_2(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--out", str(tmp_path / "x.toml"), "--days", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--days must be at least 2" in err[0]
    assert not (tmp_path / "x.toml").exists()
