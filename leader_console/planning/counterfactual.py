"""The model's counterfactual: each building's power that holds its setpoint at the campus
ambient (as the agents show theirs), and its sum: what status, the recorder and the launcher
compare the campus power with (the utility's settlement baseline is another thing:
``leader_console/settlement/baseline.py``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edge_agent.config.campus import CampusConfig
from edge_agent.core.arrays import FloatArray
from edge_agent.core.thermal import AmbientProfile, BuildingParameters


@dataclass(frozen=True)
class CampusCounterfactual:
    params: BuildingParameters
    ambient: AmbientProfile

    @classmethod
    def from_config(cls, campus: CampusConfig) -> CampusCounterfactual:
        return cls(BuildingParameters.from_config(campus.buildings),
                   AmbientProfile.of_campus(campus))

    def per_building_kw(self, t: float) -> FloatArray:
        """(n,) at campus time ``t``."""
        power = self.params.counterfactual_power(float(self.ambient(t)))
        return np.asarray(power, dtype=np.float64)

    def total_kw(self, t: float) -> float:
        return float(np.sum(self.per_building_kw(t)))
