"""Forecast files: CSV and EPW, every value checked, errors naming the file and the line."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import pytest
from campus_time import CALENDAR, at

from edge_agent.config.weather_file import WeatherFileError, read_weather_file


def test_csv_with_local_times_and_offsets(tmp_path: Path) -> None:
    path = tmp_path / "forecast.csv"
    path.write_text("time,temperature_c\n2026-07-15T17:00,34.5\n"
                    "2026-07-15T16:00:00-07:00,35.0\n")
    times, temps = read_weather_file(path, CALENDAR, 2026)
    assert times == [at("16:00"), at("17:00")]  # sorted; PDT is UTC−7
    assert temps == [35.0, 34.5]


@pytest.mark.parametrize(("body", "message"), [
    ("when,temp\n", "expected the columns time,temperature_c"),
    ("time,temperature_c\n2026-07-15T16:00,hot\n", "forecast.csv:2: not a temperature"),
    ("time,temperature_c\n2026-07-15T16:00,nan\n", "forecast.csv:2: nan °C is outside"),
    ("time,temperature_c\n2026-07-15T16:00,95\n", "forecast.csv:2: 95 °C is outside"),
    ("time,temperature_c\n2026-07-15T16:00,30\n2026-07-15T16:00,31\n",
     "two values for the same instant"),
    ("time,temperature_c\n2026-03-08T02:30,20\n", "forecast.csv:2:"),  # no such local time
    ("time,temperature_c\n", "no values"),
])
def test_csv_errors_name_the_file_and_the_line(tmp_path: Path, body: str, message: str) -> None:
    path = tmp_path / "forecast.csv"
    path.write_text(body)
    with pytest.raises(WeatherFileError, match=message.replace("(", r"\(")):
        read_weather_file(path, CALENDAR, 2026)


def epw(rows: list[tuple[int, int, int, int, float]], zone_h: float = -8.0) -> str:
    header = [f"LOCATION,Riverside,CA,USA,TMY3,722869,33.95,-117.45,{zone_h},250.0"]
    header += ["DESIGN CONDITIONS,0", "TYPICAL/EXTREME PERIODS,0", "GROUND TEMPERATURES,0",
               "HOLIDAYS/DAYLIGHT SAVINGS,No,0,0,0", "COMMENTS 1,test", "COMMENTS 2,test",
               "DATA PERIODS,1,1,Data,Sunday, 1/ 1,12/31"]
    return "\n".join(header + [f"{y},{m},{d},{h},60,?9?9?9,{t},10.0,50,98000"
                               for y, m, d, h, t in rows]) + "\n"


def test_epw_hours_end_in_standard_time_and_a_typical_year_is_laid_onto_the_year(
        tmp_path: Path) -> None:
    path = tmp_path / "riverside.epw"
    # a TMY file: rows of mixed years; hour 17 ends at 17:00 PST = 18:00 PDT
    path.write_text(epw([(1991, 7, 15, 16, 33.0), (2004, 7, 15, 17, 34.0),
                         (1999, 2, 29, 1, 10.0)]))
    times, temps = read_weather_file(path, CALENDAR, 2026)  # 2026: no 29 February
    assert times == [at("17:00"), at("18:00")]
    assert temps == [33.0, 34.0]
    assert CALENDAR.day_of(times[0]) == dt.date(2026, 7, 15)


def test_epw_errors(tmp_path: Path) -> None:
    path = tmp_path / "bad.epw"
    path.write_text("time,temperature_c\n")
    with pytest.raises(WeatherFileError, match="not an EPW file"):
        read_weather_file(path, CALENDAR, 2026)
    path.write_text(epw([(2026, 7, 15, 16, 200.0)]))
    with pytest.raises(WeatherFileError, match=r"bad.epw:9: 200.0 °C is outside"):
        read_weather_file(path, CALENDAR, 2026)
    with pytest.raises(WeatherFileError, match="no such weather file"):
        read_weather_file(tmp_path / "missing.csv", CALENDAR, 2026)
