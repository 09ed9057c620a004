"""Where an edge agent's measurements come from and where its commands go.

:class:`Plant` is the whole interface a building needs: read the room temperature, the
building's metered power and the outdoor temperature at the start of a control period, then
command the ramp u = dP/dt for that period.  :class:`SimulatedPlant` is the paper's eq. (1) for
one building (the same ``ThermalPlant`` the in-process simulator integrates);
:class:`ReplayAdapter` plays back a CSV of measurements, the first step towards a real building
management system (BMS).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from edge_agent.thermal import AmbientProfile, BuildingParameters, TemperatureSensor, ThermalPlant
from edge_agent.units import parse_clock

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Measurement:
    temperature_c: float  # room, as the sensor reads it
    power_kw: float  # the building's meter
    ambient_c: float  # outdoor


@runtime_checkable
class Plant(Protocol):
    """One building as the agent sees it."""

    def read(self, campus_time_s: float) -> Measurement:
        """Measurements at the start of the period beginning at ``campus_time_s``."""
        ...

    def command_ramp(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float) -> None:
        """Hold u = dP/dt for the period [campus_time_s, campus_time_s + step_s)."""
        ...

    def true_temperature(self) -> float | None:
        """The true room temperature if the plant is simulated, else None."""
        ...


class SimulatedPlant:
    """eq. (1) for one building: ``ThermalPlant`` of a one-building parameter subset, the
    campus's ambient profile, a ``TemperatureSensor`` with its own seeded generator."""

    def __init__(self, params: BuildingParameters, ambient: AmbientProfile,
                 sensor: TemperatureSensor, initial_time_s: float, seed: int = 0) -> None:
        if len(params) != 1:
            raise ValueError(f"SimulatedPlant models one building; got {len(params)}")
        self.params = params
        self.ambient = ambient
        self.sensor = sensor
        self.rng = np.random.default_rng(seed)
        self.plant = ThermalPlant.at_setpoint(params, float(ambient(initial_time_s)))

    def read(self, campus_time_s: float) -> Measurement:
        measured = self.sensor.read(self.plant.temperature, self.rng)
        return Measurement(temperature_c=float(measured[0]), power_kw=float(self.plant.power[0]),
                           ambient_c=float(self.ambient(campus_time_s)))

    def command_ramp(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float) -> None:
        self.plant.step(np.array([ramp_kw_per_s]), self.ambient(campus_time_s + 0.5 * step_s),
                        step_s)

    def true_temperature(self) -> float | None:
        return float(self.plant.temperature[0])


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
