"""eq. (1) for one building as a :class:`~edge_agent.plant.base.Plant`, surviving restarts.

The same ``ThermalPlant`` the in-process simulator integrates; its physical state can be
checkpointed, so a restarted agent finds its building as it left it.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from edge_agent.clock.campus_clock import CAMPUS_TIME_RANGE
from edge_agent.config.state import write_json_atomic
from edge_agent.core.thermal import (
    AmbientProfile,
    BuildingParameters,
    TemperatureSensor,
    ThermalPlant,
)
from edge_agent.plant.base import Measurement, PlantStateError


class SimulatedPlant:
    """eq. (1) for one building: ``ThermalPlant`` of a one-building parameter subset, the
    campus's ambient profile, a ``TemperatureSensor`` with its own seeded generator.

    A real building does not vanish when its controller restarts.  With ``state_file`` the
    plant's physical state (temperature, power, the campus time they refer to) is checkpointed
    after every command (written to a temporary file, then renamed over the old one: a kill
    leaves the previous or the new checkpoint, never half of one) and restored on start.
    Whenever the plant is read or commanded later than the time its state refers to (the agent
    was down, or starts late), the building runs on with its power held (the actuators keep
    their last setting) and its room temperature follows eq. (1) over the gap.
    """

    SUBSTEP_S = 5.0  # of the gap's integration (ambient at each sub-step's middle)

    def __init__(self, params: BuildingParameters, ambient: AmbientProfile,
                 sensor: TemperatureSensor, initial_time_s: float, seed: int = 0,
                 state_file: Path | None = None) -> None:
        if len(params) != 1:
            raise ValueError(f"SimulatedPlant models one building; got {len(params)}")
        self.params = params
        self.ambient = ambient
        self.sensor = sensor
        # the sensor noise's generator, made at the first noisy reading: numpy.random costs
        # an agent 2.6 MB, and most sensors are noiseless (the same draws either way)
        self._seed = seed
        self._rng: np.random.Generator | None = None
        self.plant = ThermalPlant.at_setpoint(params, float(ambient(initial_time_s)))
        self.time_s = initial_time_s  # the campus time the plant's state refers to
        self.state_file = state_file
        self.restored_from: dict[str, float] | None = None
        if state_file is not None and state_file.exists():
            self.restored_from = self._load(state_file)
            self.plant.temperature = np.array([self.restored_from["temperature_c"]])
            self.plant.power = np.array([self.restored_from["power_kw"]])
            self.time_s = min(self.restored_from["campus_time_s"], initial_time_s)

    @staticmethod
    def _load(path: Path) -> dict[str, float]:
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise PlantStateError(f"{path}: cannot read the plant state: {exc}") from None
        if not isinstance(data, dict):
            raise PlantStateError(f"{path}: a JSON object expected")
        ranges = {"campus_time_s": CAMPUS_TIME_RANGE, "temperature_c": (-50.0, 80.0),
                  "power_kw": (0.0, 1e5)}
        values: dict[str, float] = {}
        for name, (low, high) in ranges.items():
            value = data.get(name)
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value) or not low <= value <= high:
                raise PlantStateError(f"{path}: field {name!r} = {value!r} is not a number "
                                      f"in [{low:g}, {high:g}]")
            values[name] = float(value)
        return values

    def _checkpoint(self) -> None:
        assert self.state_file is not None
        write_json_atomic(self.state_file, {"campus_time_s": self.time_s,
                                            "temperature_c": float(self.plant.temperature[0]),
                                            "power_kw": float(self.plant.power[0])})

    def _advance_to(self, campus_time_s: float) -> None:
        """Power held, the room follows eq. (1) from ``self.time_s`` to ``campus_time_s``."""
        hold = np.zeros(1)
        while self.time_s < campus_time_s - 1e-6:
            step = min(self.SUBSTEP_S, campus_time_s - self.time_s)
            self.plant.step(hold, self.ambient(self.time_s + 0.5 * step), step)
            self.time_s += step

    def _noise_generator(self) -> np.random.Generator | None:
        if self.sensor.noise > 0 and self._rng is None:
            self._rng = np.random.default_rng(self._seed)
        return self._rng

    def read(self, campus_time_s: float) -> Measurement:
        self._advance_to(campus_time_s)
        measured = self.sensor.read(self.plant.temperature, self._noise_generator())
        return Measurement(temperature_c=float(measured[0]), power_kw=float(self.plant.power[0]),
                           ambient_c=float(self.ambient(campus_time_s)))

    def command_ramp(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float,
                     accepted_kw: float | None = None, held: bool = False) -> None:
        self._advance_to(campus_time_s)
        self.plant.step(np.array([ramp_kw_per_s]), self.ambient(campus_time_s + 0.5 * step_s),
                        step_s)
        self.time_s = max(self.time_s, campus_time_s + step_s)
        if self.state_file is not None:
            self._checkpoint()

    def true_temperature(self) -> float | None:
        return float(self.plant.temperature[0])

    def controlled_power(self) -> float | None:
        return None

    def release(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float) -> None:
        self.command_ramp(ramp_kw_per_s, campus_time_s, step_s)

    def close(self) -> None:
        pass
