"""Measurements played back from a CSV file: the first step towards a real building
management system (BMS), behind the same :class:`~edge_agent.plant.simulated.Plant` interface."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from edge_agent.config.units import parse_clock
from edge_agent.core.arrays import FloatArray
from edge_agent.plant.base import Measurement


class ReplayAdapter:
    """Measurements from a CSV file; commands are kept (``commands``) but change nothing.

    Columns (header required): ``time`` (seconds after midnight, or HH:MM[:SS]),
    ``temperature_c``, ``power_kw``, ``ambient_c``.  Values are interpolated linearly in time
    and held flat outside the file's span.
    """

    COLUMNS = ("time", "temperature_c", "power_kw", "ambient_c")

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        rows: list[tuple[float, float, float, float]] = []
        with self.path.open(newline="") as handle:
            reader = csv.DictReader(handle)
            missing = [c for c in self.COLUMNS if c not in (reader.fieldnames or [])]
            if missing:
                raise ValueError(f"{self.path}: missing column(s) {', '.join(missing)}; "
                                 f"need {', '.join(self.COLUMNS)}")
            for line, row in enumerate(reader, start=2):
                try:
                    when = row["time"].strip()
                    t = parse_clock(when) if ":" in when else float(when)
                    rows.append((t, float(row["temperature_c"]), float(row["power_kw"]),
                                 float(row["ambient_c"])))
                except (ValueError, AttributeError) as exc:
                    raise ValueError(f"{self.path}:{line}: {exc}") from None
        if not rows:
            raise ValueError(f"{self.path}: no measurements")
        data = np.array(sorted(rows))
        if np.any(np.diff(data[:, 0]) <= 0):
            raise ValueError(f"{self.path}: times must be distinct")
        self._data: FloatArray = data
        self.commands: list[tuple[float, float]] = []

    def _at(self, column: int, t: float) -> float:
        return float(np.interp(t, self._data[:, 0], self._data[:, column]))

    def read(self, campus_time_s: float) -> Measurement:
        return Measurement(temperature_c=self._at(1, campus_time_s),
                           power_kw=self._at(2, campus_time_s),
                           ambient_c=self._at(3, campus_time_s))

    def command_ramp(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float) -> None:
        self.commands.append((campus_time_s, ramp_kw_per_s))

    def true_temperature(self) -> float | None:
        return None

    def release(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float) -> None:
        self.command_ramp(ramp_kw_per_s, campus_time_s, step_s)

    def close(self) -> None:
        pass
