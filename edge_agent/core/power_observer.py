"""A building's own-meter observer of its comfort state (the ``meter`` estimation modes).

Luenberger observer of eq. (3) on the building's own meter, with a bias state ŵ (beyond the
paper, docs/design.md):

    ε̂' = a ε̂ + b P + r + ŵ + l1 ν,   ŵ' = l2 ν,   ξ̂ = a ε̂ + b P + r + ŵ,   ν = ε − ε̂.

ŵ absorbs the model's offset (calibrated at start assuming the building is settled) and drifts
slowly (double pole at 1/meter_observer_time_constant), so that noise on ε barely reaches ξ̂.
"""

from __future__ import annotations

import numpy as np

from edge_agent.core.arrays import FloatArray
from edge_agent.core.thermal import BuildingParameters


class PowerObserver:
    """(ε̂, ξ̂) of each building of ``model`` from its measured ε and metered power."""

    def __init__(self, model: BuildingParameters, step_s: float, time_constant_s: float,
                 sensor_quantization: float = 0.0) -> None:
        """``sensor_quantization``: the temperature sensors' resolution [°C]."""
        self.model = model
        self._a, self._b = model.a, model.b  # eq. (4)'s coefficients (properties: once here)
        self.step_s = step_s
        omega = 1.0 / time_constant_s
        self.gains = (2.0 * omega, omega * omega)
        self._half_step = 0.5 * sensor_quantization / (2.0 * model.control_band)
        n = len(model)
        self.comfort_estimate = np.zeros(n)  # ε̂
        self.bias = np.zeros(n)  # ŵ
        self.samples = 0  # updates so far (the warm-up's gain 1/k)
        self.started = False

    def restore(self, comfort_index: FloatArray, bias: FloatArray, samples: int) -> None:
        """Resume after a restart: ε̂ from the current reading, ŵ and the count as saved."""
        self.comfort_estimate = np.asarray(comfort_index, dtype=np.float64).copy()
        self.bias = np.asarray(bias, dtype=np.float64).copy()
        self.samples = samples
        self.started = True

    def update(self, comfort: FloatArray, power: FloatArray, ambient: FloatArray | float
               ) -> tuple[FloatArray, FloatArray]:
        """One control period; returns (ε̂, ξ̂)."""
        a = self._a
        known = self._b * power + self.model.r(ambient)
        if not self.started:
            self.comfort_estimate = comfort.copy()
            self.bias = -(a * comfort + known)
        model_rate = a * self.comfort_estimate + known
        # A quantized reading only says that ε lies within ± half a step of it: correct ε̂
        # only by its distance from that interval (set-membership), so that the staircase
        # of a slowly warming room does not teach ŵ a fictitious bias.
        half_step = self._half_step
        nearest = np.minimum(np.maximum(self.comfort_estimate, comfort - half_step),
                             comfort + half_step)
        innovation = nearest - self.comfort_estimate
        l1, l2 = self.gains
        h = self.step_s
        # warm-up: until the observer's own gain takes over, ε̂ is the running mean of the
        # readings (gain 1/k), so a noisy first sample does not linger for hours
        correction = max(l1 * h, 1.0 / (self.samples + 1))
        self.comfort_estimate = self.comfort_estimate + h * (model_rate + self.bias) \
            + correction * innovation
        self.bias = self.bias + h * l2 * innovation
        self.started = True
        self.samples += 1
        return self.comfort_estimate, a * self.comfort_estimate + known + self.bias

    def counterfactual_power(self, ambient: FloatArray | float) -> FloatArray:
        """Power that holds the setpoint as the observer sees it: ξ̂ = 0 at ε = ½."""
        return np.asarray(-(self._a * 0.5 + self.model.r(ambient) + self.bias) / self._b)
