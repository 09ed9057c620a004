"""Forecast files of the outdoor temperature: CSV, or EPW (the format of building simulation).

    time,temperature_c                     CSV: ISO 8601 instants (with an offset, or local
    2026-07-15T14:00,33.5                  times of the campus), °C
    2026-07-15T15:00,34.0

EPW (EnergyPlus weather): the LOCATION line's time zone (hours from UTC, standard time), then
hourly rows of year, month, day, hour 1–24 (the hour ending), minute, source, dry-bulb °C, …;
a typical-year file (TMY: rows of mixed years) is laid onto ``year``.  Every value is checked
(finite, within the campus file's ambient range); an error names the file and the line.
"""

from __future__ import annotations

import csv
import datetime as dt
import itertools
import math
from pathlib import Path

from edge_agent.clock.calendar import CampusCalendar
from edge_agent.config.campus import AMBIENT_RANGE_C


class WeatherFileError(ValueError):
    """A forecast file that cannot be used; the message names the file and the line."""


def _checked(value: str, where: str) -> float:
    try:
        number = float(value)
    except ValueError:
        raise WeatherFileError(f"{where}: not a temperature: {value!r}") from None
    low, high = AMBIENT_RANGE_C
    if not math.isfinite(number) or not low <= number <= high:
        raise WeatherFileError(f"{where}: {value} °C is outside {low:g} … {high:g} °C")
    return number


Series = tuple[list[float], list[float]]  # (campus instants, °C), in time order


def read_csv(path: Path, calendar: CampusCalendar) -> Series:
    """(campus instants, °C) of a CSV forecast."""
    times, temps = [], []
    with path.open(newline="") as handle:
        reader = csv.DictReader(handle)
        if reader.fieldnames is None or not {"time", "temperature_c"} <= set(reader.fieldnames):
            raise WeatherFileError(f"{path}: expected the columns time,temperature_c")
        for line, row in enumerate(reader, start=2):
            where = f"{path}:{line}"
            try:
                times.append(calendar.parse(row["time"], 0.0))
            except ValueError as exc:
                raise WeatherFileError(f"{where}: {exc}") from None
            temps.append(_checked(row["temperature_c"], where))
    return _sorted(path, times, temps)


def read_epw(path: Path, year: int) -> Series:
    """(campus instants, °C) of an EPW file's dry-bulb temperature, on ``year`` if typical."""
    lines = path.read_text(errors="replace").splitlines()
    if not lines or not lines[0].startswith("LOCATION"):
        raise WeatherFileError(f"{path}: not an EPW file (no LOCATION line first)")
    try:
        zone_h = float(lines[0].split(",")[8])
    except (IndexError, ValueError):
        raise WeatherFileError(f"{path}:1: no time zone in the LOCATION line") from None
    rows = [(n, line.split(",")) for n, line in enumerate(lines, start=1)
            if line[:1].isdigit() and line.count(",") > 6]
    if not rows:
        raise WeatherFileError(f"{path}: no data rows")
    years = {int(fields[0]) for _, fields in rows}
    standard = dt.timezone(dt.timedelta(hours=zone_h))
    times, temps = [], []
    for n, fields in rows:
        where = f"{path}:{n}"
        try:
            on = year if len(years) > 1 else int(fields[0])
            month, day, hour = int(fields[1]), int(fields[2]), int(fields[3])
            if month == 2 and day == 29 and not _leap(on):
                continue
            start = dt.datetime(on, month, day, tzinfo=standard)
        except ValueError as exc:
            raise WeatherFileError(f"{where}: {exc}") from None
        times.append((start + dt.timedelta(hours=hour)).timestamp())  # the hour ending
        temps.append(_checked(fields[6], where))
    return _sorted(path, times, temps)


def _leap(year: int) -> bool:
    return year % 4 == 0 and (year % 100 != 0 or year % 400 == 0)


def _sorted(path: Path, times: list[float], temps: list[float]) -> Series:
    if not times:
        raise WeatherFileError(f"{path}: no values")
    pairs = sorted(zip(times, temps, strict=True))
    if any(b[0] <= a[0] for a, b in itertools.pairwise(pairs)):
        raise WeatherFileError(f"{path}: two values for the same instant")
    return [p[0] for p in pairs], [p[1] for p in pairs]


def read_weather_file(path: Path, calendar: CampusCalendar, year: int) -> Series:
    """A forecast file by its suffix (``.epw``, else CSV); WeatherFileError if unusable."""
    if not path.is_file():
        raise WeatherFileError(f"{path}: no such weather file")
    try:
        return read_epw(path, year) if path.suffix.lower() == ".epw" else read_csv(path, calendar)
    except (OSError, UnicodeDecodeError) as exc:
        raise WeatherFileError(f"{path}: cannot read it: {exc}") from None
