"""The BMS trend log that ``leader-console commission`` reads (docs/commissioning.md).

A CSV file, one row a minute, with exactly these columns (any order), as the EnergyPlus trend
generator writes them (docs/energyplus.md, "The trend log") and a BMS trend export can:

    time_utc             ISO 8601 instant in UTC with Z, e.g. 2026-07-13T07:00:00Z
    zone_temperature_c   floor-area-weighted mean zone temperature at time_utc [°C]
    cooling_setpoint_c   effective cooling setpoint for the minute from time_utc [°C]
    facility_power_kw    the main meter, mean over the minute before time_utc [kW]
    outdoor_air_c        outdoor dry-bulb at time_utc [°C]

Internally minute k runs from ``time[k]``: its setpoint and outdoor air are row k's, the zone
temperature at its end and its mean power are row k+1's.

Strict: a missing or unknown column, a time that is not an ISO 8601 UTC instant, times that do
not increase in whole minutes, or a value that is not a number is an error naming the row and
column.  An empty, non-finite (nan, inf) or implausible value is reported and its row skipped;
missing minutes are reported as gaps.  Skipped rows and gaps are never fitted: the trend is put
on a whole-minute grid with NaN there, and the fit uses only runs of valid minutes.
"""

from __future__ import annotations

import csv
import datetime as dt
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from edge_agent.core.arrays import FloatArray

STEP_S = 60.0
COLUMNS = ("time_utc", "zone_temperature_c", "cooling_setpoint_c", "facility_power_kw",
           "outdoor_air_c")
# plausible ranges: a value outside is a sensor fault, reported and skipped like a gap
PLAUSIBLE = {"zone_temperature_c": (0.0, 50.0), "cooling_setpoint_c": (5.0, 40.0),
             "facility_power_kw": (0.0, 1e6), "outdoor_air_c": (-40.0, 60.0)}


class TrendError(ValueError):
    """A trend log that cannot be used: one line naming the file, row and column."""


@dataclass(frozen=True)
class Trends:
    """The trend on a whole-minute grid: ``time[k] = start + 60 k``; NaN where not valid."""

    source: str
    time: FloatArray  # s of UTC, the start of each minute
    temperature: FloatArray
    setpoint: FloatArray
    power: FloatArray
    outdoor: FloatArray
    rows: int  # data rows in the file
    notes: list[str] = field(default_factory=list)  # what was skipped, and why

    @property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.temperature) & np.isfinite(self.setpoint) & \
            np.isfinite(self.power) & np.isfinite(self.outdoor)

    def window(self, start_s: float, end_s: float) -> Trends:
        keep = (self.time >= start_s) & (self.time < end_s)
        return Trends(self.source, self.time[keep], self.temperature[keep], self.setpoint[keep],
                      self.power[keep], self.outdoor[keep], int(np.sum(keep)), self.notes)

    def without(self, start_s: float, end_s: float) -> Trends:
        """The same grid with [start, end) marked not valid (a held-out day)."""
        drop = (self.time >= start_s) & (self.time < end_s)

        def cut(values: FloatArray) -> FloatArray:
            return np.where(drop, np.nan, values)
        return Trends(self.source, self.time, cut(self.temperature), cut(self.setpoint),
                      cut(self.power), cut(self.outdoor), self.rows, self.notes)


def parse_instant(text: str) -> float:
    if not text.endswith("Z"):
        raise ValueError(f"expected an ISO 8601 UTC time ending in Z; got {text!r}")
    try:
        instant = dt.datetime.fromisoformat(text[:-1] + "+00:00")
    except ValueError:
        raise ValueError(f"expected an ISO 8601 UTC time ending in Z; got {text!r}") from None
    return instant.timestamp()


def read_trends(path: Path) -> Trends:
    try:
        handle = path.open(newline="")
    except OSError as exc:
        raise TrendError(f"{path}: cannot read the trend log: {exc.strerror}") from None
    with handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            raise TrendError(f"{path}: empty file; expected the header {','.join(COLUMNS)}")
        names = [h.strip() for h in header]
        missing = [c for c in COLUMNS if c not in names]
        unknown = [c for c in names if c not in COLUMNS]
        if missing or unknown or len(names) != len(set(names)):
            raise TrendError(f"{path}:1: header: expected the columns {','.join(COLUMNS)}"
                             + (f"; missing {','.join(missing)}" if missing else "")
                             + (f"; unknown {','.join(unknown)}" if unknown else "")
                             + ("; a column twice" if len(names) != len(set(names)) else ""))
        index = [names.index(c) for c in COLUMNS]
        return _rows(path, reader, index)


def _rows(path: Path, reader: object, index: list[int]) -> Trends:
    times: list[float] = []
    values: list[list[float]] = []
    notes: list[str] = []
    skipped = 0
    for row in reader:  # type: ignore[attr-defined]
        line = reader.line_num  # type: ignore[attr-defined]
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(index):
            raise TrendError(f"{path}:{line}: expected {len(index)} values, got {len(row)}")
        cells = [row[i].strip() for i in index]
        try:
            t = parse_instant(cells[0])
        except ValueError as exc:
            raise TrendError(f"{path}:{line}: time_utc: {exc}") from None
        if times and t <= times[-1]:
            raise TrendError(f"{path}:{line}: time_utc: {cells[0]} does not come after the "
                             "row before (times must increase)")
        if (t - (times[-1] if times else t)) % STEP_S != 0.0:
            raise TrendError(f"{path}:{line}: time_utc: {cells[0]} is not a whole number of "
                             "minutes after the row before (1-min trends)")
        numbers: list[float] = []
        reason = None
        for name, cell in zip(COLUMNS[1:], cells[1:], strict=True):
            if not cell:
                reason = reason or f"{name} empty"
                numbers.append(math.nan)
                continue
            try:
                value = float(cell)
            except ValueError:
                raise TrendError(f"{path}:{line}: {name}: {cell!r} is not a number") from None
            low, high = PLAUSIBLE[name]
            if not math.isfinite(value):
                reason = reason or f"{name} = {cell}"
                value = math.nan
            elif not low <= value <= high:
                reason = reason or f"{name} = {cell} outside {low:g} … {high:g}"
                value = math.nan
            numbers.append(value)
        if reason is not None:  # the whole row: a faulty reading taints its neighbours
            numbers = [math.nan] * len(numbers)
            skipped += 1
            if skipped <= 5:
                notes.append(f"{path}:{line}: skipped ({reason})")
        times.append(t)
        values.append(numbers)
    if len(times) < 2:
        raise TrendError(f"{path}: fewer than two data rows")
    if skipped > 5:
        notes.append(f"{path}: {skipped} rows skipped in all (non-finite, empty or implausible)")
    return _gridded(str(path), np.array(times), np.array(values), notes)


def _gridded(source: str, times: FloatArray, values: FloatArray, notes: list[str]) -> Trends:
    steps = np.round((times - times[0]) / STEP_S).astype(np.intp)
    grid = np.full((int(steps[-1]) + 1, values.shape[1]), np.nan)
    grid[steps] = values
    jumps = np.flatnonzero(np.diff(steps) > 1)
    for k in jumps[:5]:
        start = dt.datetime.fromtimestamp(times[k] + STEP_S, dt.UTC)
        notes.append(f"{source}: gap of {int(steps[k + 1] - steps[k] - 1)} min from "
                     f"{start:%Y-%m-%dT%H:%MZ}")
    if len(jumps) > 5:
        notes.append(f"{source}: {len(jumps)} gaps in all")
    # minute k: θ at its end and its mean power are on the next row (module docstring)
    end_temperature = np.append(grid[1:, 0], np.nan)
    mean_power = np.append(grid[1:, 2], np.nan)
    return Trends(source, times[0] + STEP_S * np.arange(len(grid)), end_temperature,
                  grid[:, 1], mean_power, grid[:, 3], len(times), notes)
