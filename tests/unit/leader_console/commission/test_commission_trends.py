"""The trend log reader: strict one-line errors naming the row and column; gaps and non-finite
values reported and skipped, never fitted; the generator's minute convention."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from leader_console.commission.bump import find_bumps
from leader_console.commission.trends import TrendError, read_trends

HEADER = "time_utc,zone_temperature_c,cooling_setpoint_c,facility_power_kw,outdoor_air_c\n"


def write(tmp_path: Path, rows: list[str], header: str = HEADER) -> Path:
    path = tmp_path / "trends.csv"
    path.write_text(header + "".join(r + "\n" for r in rows))
    return path


def minute(k: int, temperature: str = "24.0", setpoint: str = "24", power: str = "100",
           outdoor: str = "30") -> str:
    return f"2026-07-13T{7 + k // 60:02d}:{k % 60:02d}:00Z,{temperature},{setpoint},{power}," \
           f"{outdoor}"


def test_reads_rows_onto_the_minute_grid(tmp_path: Path) -> None:
    trends = read_trends(write(tmp_path, [minute(0, power="90"), minute(1, "24.5", power="95"),
                                          minute(2, "24.7")]))
    assert trends.rows == 3
    np.testing.assert_allclose(np.diff(trends.time), 60.0)
    # minute k: θ at its end and its mean power are row k+1's (docs/energyplus.md)
    np.testing.assert_allclose(trends.temperature[:2], [24.5, 24.7])
    np.testing.assert_allclose(trends.power[:2], [95.0, 100.0])
    assert np.isnan(trends.power[2]) and trends.valid.tolist() == [True, True, False]


@pytest.mark.parametrize(("rows", "header", "message"), [
    ([], HEADER.replace("outdoor_air_c", "oat"),
     "trends.csv:1: header: expected the columns time_utc,zone_temperature_c,cooling_setpoint_c,"
     "facility_power_kw,outdoor_air_c; missing outdoor_air_c; unknown oat"),
    ([minute(0), minute(1, "warm")], HEADER,
     "trends.csv:3: zone_temperature_c: 'warm' is not a number"),
    ([minute(0).replace("Z", "+02:00")], HEADER,
     "trends.csv:2: time_utc: expected an ISO 8601 UTC time ending in Z; "
     "got '2026-07-13T07:00:00+02:00'"),
    ([minute(1), minute(0)], HEADER,
     "trends.csv:3: time_utc: 2026-07-13T07:00:00Z does not come after the row before "
     "(times must increase)"),
    ([minute(0), minute(1).replace(":00Z", ":30Z")], HEADER,
     "trends.csv:3: time_utc: 2026-07-13T07:01:30Z is not a whole number of minutes after the "
     "row before (1-min trends)"),
    ([minute(0), minute(1) + ",1"], HEADER, "trends.csv:3: expected 5 values, got 6"),
    ([], "", "trends.csv: empty file; expected the header"),
])
def test_bad_input_is_one_line_naming_row_and_column(tmp_path: Path, rows: list[str],
                                                     header: str, message: str) -> None:
    with pytest.raises(TrendError) as error:
        read_trends(write(tmp_path, rows, header))
    text = str(error.value)
    assert "\n" not in text
    assert text.split("/")[-1].startswith(message), text


def test_non_finite_and_gaps_are_reported_and_skipped(tmp_path: Path) -> None:
    rows = [minute(0), minute(1, "nan"), minute(2, power="inf"), minute(3, outdoor=""),
            minute(4, outdoor="99"), minute(5), minute(9), minute(10)]
    trends = read_trends(write(tmp_path, rows))
    notes = "\n".join(trends.notes)
    assert "trends.csv:3: skipped (zone_temperature_c = nan)" in notes
    assert "trends.csv:4: skipped (facility_power_kw = inf)" in notes
    assert "trends.csv:5: skipped (outdoor_air_c empty)" in notes
    assert "trends.csv:6: skipped (outdoor_air_c = 99 outside -40 … 60)" in notes
    assert "gap of 3 min from 2026-07-13T07:06Z" in notes
    assert len(trends.time) == 11
    # a minute is valid only where its row and the next (θ at its end, its power) are
    assert trends.valid.tolist() == [False] * 9 + [True, False]
    assert np.all(np.isnan(trends.temperature[[0, 1, 2, 3, 5, 6, 7]]))
    assert trends.temperature[4] == 24.0


def test_a_bump_is_found_and_a_night_setup_is_not() -> None:
    setpoint = np.full(600, 24.0)
    setpoint[100:130] = 25.0  # a bump: +1 °C for 30 min, back to 24
    setpoint[400:] = 26.7  # the schedule's setup for the night: never back
    (bump,) = find_bumps(setpoint)
    assert (bump.start, bump.end, bump.duration_s()) == (100, 130, 1800.0)
    np.testing.assert_allclose(bump.size_c, 1.0)
