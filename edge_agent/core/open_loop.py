"""The open-loop equal-fraction baseline (the ``open-loop`` mode): every building cuts R*/N
from its calibrated baseline, ramp-limited, without feedback — what DR without coordination
delivers, for comparison."""

from __future__ import annotations

import numpy as np

from edge_agent.core.arrays import FloatArray
from edge_agent.core.controller import saturate
from edge_agent.core.thermal import BuildingParameters


class OpenLoopBaseline:
    """P → P_cal + ΔP̂_base(θamb) − R*/N, with (P_cal, θamb) read at the first step."""

    def __init__(self, model: BuildingParameters, campus_size: int, step_s: float) -> None:
        self.model = model
        self.campus_size = campus_size
        self.step_s = step_s
        self.calibration = np.zeros((len(model), 2))  # (P, θamb) at start
        self.calibrated = False

    def ramp(self, power: FloatArray, ambient: FloatArray | float, commitment_kw: float
             ) -> FloatArray:
        if not self.calibrated:
            self.calibration = np.stack([power, np.broadcast_to(ambient, power.shape)], axis=1)
            self.calibrated = True
        baseline = self.calibration[:, 0] + self.model.kw_per_kelvin * (
            ambient - self.calibration[:, 1])
        target = baseline - commitment_kw / self.campus_size
        return saturate((target - power) / self.step_s, self.model.ramp_limit)
