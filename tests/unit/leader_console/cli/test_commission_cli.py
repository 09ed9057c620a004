"""`leader-console commission` on bad input: exit 2 and one line naming the file, row and
column, or what the fit lacks."""

from __future__ import annotations

from pathlib import Path

import pytest

from leader_console.cli import main

HEADER = "time_utc,zone_temperature_c,cooling_setpoint_c,facility_power_kw,outdoor_air_c\n"


def rows(minutes: int, setpoint: str = "24") -> str:
    return "".join(f"2026-07-13T{m // 60:02d}:{m % 60:02d}:00Z,24.0,{setpoint},100,30\n"
                   for m in range(minutes))


def run(tmp_path: Path, text: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    path = tmp_path / "b3.csv"
    path.write_text(text)
    code = main(["commission", "B3", "--trends", str(path)])
    return code, capsys.readouterr().err


def test_a_bad_value_is_one_line_with_row_and_column(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    code, err = run(tmp_path, HEADER + rows(2) + "2026-07-13T00:02:00Z,24.0,24,lots,30\n",
                    capsys)
    assert code == 2
    assert err.strip().endswith("b3.csv:4: facility_power_kw: 'lots' is not a number")
    assert err.count("\n") == 1


def test_no_whole_day_to_hold_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, err = run(tmp_path, HEADER + rows(120), capsys)
    assert code == 2
    assert "covers no whole local day to hold out" in err.splitlines()[-1]


def test_no_step_and_no_bump_says_what_is_missing(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    # two whole local days (the embedded campus is on Los Angeles time) of a flat setpoint
    text = HEADER + "".join(
        f"2026-07-{13 + m // 1440:02d}T{m % 1440 // 60:02d}:{m % 60:02d}:00Z,24.0,24,100,30\n"
        for m in range(3 * 1440))
    code, err = run(tmp_path, text, capsys)
    assert code == 2
    assert "no setpoint step or bump test in the fitted span" in err.splitlines()[-1]
    assert "add a bump test (setpoint +1 °C for 30 min)" in err
