"""Measurements played back from a CSV file (a BMS's trend log): the first step towards a real
building management system (BMS), behind the same :class:`~edge_agent.plant.base.Plant`
interface."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from edge_agent.clock.calendar import UTC, CampusCalendar
from edge_agent.config.units import parse_clock
from edge_agent.core.arrays import FloatArray
from edge_agent.plant.base import Measurement

DAY_S = 86400.0


class ReplayAdapter:
    """Measurements from a CSV file; commands are kept (``commands``) but change nothing.

    Columns (header required): ``time``, ``temperature_c``, ``power_kw``, ``ambient_c``.
    ``time`` is, for every row alike, a calendar instant (ISO 8601: with an offset, or the
    campus's local time), unix seconds, or a local time of day ``HH:MM[:SS]`` (the same day
    played back every day).  Values are interpolated linearly in time and held flat outside the
    file's span.  The ambient is the recorded outdoor air: a measurement (the weather the
    leader's feasibility takes, ``edge_agent/core/weather.py``).
    """

    COLUMNS = ("time", "temperature_c", "power_kw", "ambient_c")

    def __init__(self, path: str | Path, calendar: CampusCalendar = UTC) -> None:
        self.path = Path(path)
        self.calendar = calendar
        rows: list[tuple[float, float, float, float]] = []
        kinds: set[str] = set()
        with self.path.open(newline="") as handle:
            reader = csv.DictReader(handle)
            missing = [c for c in self.COLUMNS if c not in (reader.fieldnames or [])]
            if missing:
                raise ValueError(f"{self.path}: missing column(s) {', '.join(missing)}; "
                                 f"need {', '.join(self.COLUMNS)}")
            for line, row in enumerate(reader, start=2):
                try:
                    kind, t = self._time(row["time"].strip())
                    kinds.add(kind)
                    rows.append((t, float(row["temperature_c"]), float(row["power_kw"]),
                                 float(row["ambient_c"])))
                except (ValueError, AttributeError) as exc:
                    raise ValueError(f"{self.path}:{line}: {exc}") from None
        if not rows:
            raise ValueError(f"{self.path}: no measurements")
        if len(kinds) > 1:
            raise ValueError(f"{self.path}: time is either a time of day or an instant in "
                             "every row, not both")
        self.daily = kinds == {"time of day"}
        data = np.array(sorted(rows))
        if np.any(np.diff(data[:, 0]) <= 0):
            raise ValueError(f"{self.path}: times must be distinct")
        if not np.all(np.isfinite(data)):
            raise ValueError(f"{self.path}: every value must be a finite number")
        self._data: FloatArray = data
        self.commands: list[tuple[float, float]] = []

    def _time(self, text: str) -> tuple[str, float]:
        if ":" in text and "T" not in text and "-" not in text:
            return "time of day", parse_clock(text)
        if "T" in text or "-" in text[1:]:
            return "instant", self.calendar.parse(text, 0.0)
        return "instant", float(text)

    def _at(self, column: int, t: float) -> float:
        x = float(self.calendar.seconds_of_day(t)) if self.daily else t
        return float(np.interp(x, self._data[:, 0], self._data[:, column]))

    def read(self, campus_time_s: float) -> Measurement:
        return Measurement(temperature_c=self._at(1, campus_time_s),
                           power_kw=self._at(2, campus_time_s),
                           ambient_c=self._at(3, campus_time_s), ambient_measured=True)

    def command_ramp(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float,
                     accepted_kw: float | None = None, held: bool = False) -> None:
        self.commands.append((campus_time_s, ramp_kw_per_s))

    def true_temperature(self) -> float | None:
        return None

    def controlled_power(self) -> float | None:
        return None

    def release(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float) -> None:
        self.command_ramp(ramp_kw_per_s, campus_time_s, step_s)

    def close(self) -> None:
        pass
