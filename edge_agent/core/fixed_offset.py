"""The fixed setpoint offset (the ``fixed-offset`` mode): the common practice the controller is
compared with.  Beyond the paper, as a baseline: while the manager's plan commits a reduction,
every building's thermostat holds its setpoint raised by ``FIXED_OFFSET_C``, whatever the
commitment's size, with no coordination and no feedback on what the campus delivers; when the
plan ends the setpoints drop back at once (the snap-back rebound).

The thermostat of an eq. (1) building (a real BMS runs its own): each period it draws the power
that brings θ to its setpoint by the end of the period, within 0 … P̄ and the building's ramp
limit, from the same exact discretisation as :class:`~edge_agent.core.thermal.ThermalPlant`
(θ_{k+1} = θ∞ + (θ_k − θ∞)·e^{−h/τ}, θ∞ = θamb − g·P, τ = R·C, g = η·R/n).
"""

from __future__ import annotations

import numpy as np

from edge_agent.core.arrays import FloatArray
from edge_agent.core.controller import saturate
from edge_agent.core.thermal import BuildingParameters

FIXED_OFFSET_C = 1.1  # the offset of common practice, every building, for the event


class FixedOffsetThermostat:
    """u that makes the building's thermostat hold θset (+ offset while ``active``)."""

    def __init__(self, model: BuildingParameters, step_s: float,
                 offset_c: float = FIXED_OFFSET_C) -> None:
        self.model = model
        self.step_s = step_s
        self.offset_c = offset_c
        self._decay = np.exp(-step_s / model.time_constant)
        self._gain = model.kelvin_per_kw

    def ramp(self, temperature: FloatArray, power: FloatArray, ambient: FloatArray | float,
             active: bool) -> FloatArray:
        model, decay = self.model, self._decay
        setpoint = model.setpoint + (self.offset_c if active else 0.0)
        # the steady temperature, and so the power, that lands θ on the setpoint in one period
        steady = (setpoint - decay * temperature) / (1.0 - decay)
        wanted = np.clip((np.asarray(ambient) - steady) / self._gain, 0.0, model.max_power)
        return saturate((wanted - power) / self.step_s, model.ramp_limit)
