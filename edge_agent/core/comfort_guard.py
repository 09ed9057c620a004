"""The comfort guard (beyond the paper, docs/failsafe.md): past the band plus a guard margin the
occupants win over demand response, until the room is back inside the band (hysteresis)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from edge_agent.core.arrays import FloatArray
from edge_agent.core.thermal import BuildingParameters


class ComfortGuard:
    """Per building: +1 (cool at full ramp) above band + guard until back inside the band,
    −1 (heat) below band − guard likewise, 0 while DR is in charge."""

    def __init__(self, model: BuildingParameters) -> None:
        self.high = model.setpoint + model.tolerance
        self.low = model.setpoint - model.tolerance
        self.margin = model.guard
        self._trip_high, self._trip_low = self.high + self.margin, self.low - self.margin
        self.state = np.zeros(len(model), dtype=np.int8)

    def update(self, temperature: FloatArray) -> NDArray[np.int8]:
        state = self.state
        hot, cold = temperature > self._trip_high, temperature < self._trip_low
        if not (hot.any() or cold.any() or state.any()):
            return state  # nobody guarded and nobody trips (nearly every tick): all 0 still
        state = np.where(hot, 1, state)
        state = np.where(cold, -1, state)
        state = np.where((state == 1) & (temperature <= self.high), 0, state)
        state = np.where((state == -1) & (temperature >= self.low), 0, state)
        self.state = state.astype(np.int8)
        return self.state
