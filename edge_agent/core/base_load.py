"""The part of a building's facility meter that eq. (1) does not describe (beyond the paper).

Eq. (1) describes the HVAC power P only; a facility meter also sees lights, plugs and fans
that no setpoint moves.  The campus file's ``base_load`` (a constant, or a weekday and a weekend
profile of 24 hourly levels in the campus's time zone plus an outdoor-air term β·(θamb − θset),
β one slope or one per local hour) is subtracted from the meter where a BMS plant turns the
reading into the model's power, so that the rest of the maths stays eq. (1)
(docs/commissioning.md).  Held flat within each local hour, as the commissioning fit has it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edge_agent.clock.calendar import UTC, CampusCalendar
from edge_agent.config.campus import HOURS_PER_DAY, BaseLoadProfile, BuildingConfig, HourlySlopes
from edge_agent.core.arrays import FloatArray

SATURDAY = 5  # date.weekday(): Monday 0 … Sunday 6


@dataclass(frozen=True)
class BaseLoad:
    """``table[0]`` weekdays, ``table[1]`` weekends, by local hour [kW]; ``slopes`` β the
    same way [kW/°C]."""

    table: FloatArray  # shape (2, 24)
    slopes: FloatArray  # shape (2, 24)
    setpoint_c: float = 0.0
    calendar: CampusCalendar = UTC

    @classmethod
    def of_building(cls, building: BuildingConfig, calendar: CampusCalendar = UTC) -> BaseLoad:
        load = building.base_load
        if isinstance(load, BaseLoadProfile):
            beta = load.outdoor_air
            slopes = np.array([beta.weekday, beta.weekend], dtype=np.float64) \
                if isinstance(beta, HourlySlopes) else np.full((2, HOURS_PER_DAY), beta)
            return cls(np.array([load.weekday, load.weekend], dtype=np.float64), slopes,
                       building.setpoint, calendar)
        return cls(np.full((2, HOURS_PER_DAY), float(load)), np.zeros((2, HOURS_PER_DAY)),
                   building.setpoint, calendar)

    @property
    def is_zero(self) -> bool:
        return not (np.any(self.table) or np.any(self.slopes))

    def __call__(self, t: float, ambient_c: float) -> float:
        """The base load [kW] at campus instant ``t`` (s of UTC) and outdoor air ``ambient_c``."""
        if self.is_zero:
            return 0.0
        local = self.calendar.local(t)
        cell = (int(local.weekday() >= SATURDAY), local.hour)
        return float(self.table[cell] + self.slopes[cell] * (ambient_c - self.setpoint_c))
