"""The physics of the virtual BMS: one building of eq. (1) under its own local thermostat.

A real building does not take a power command: its building management system (BMS) runs a
local loop that drives the TCL fleet so that the zone temperature follows the *effective*
setpoint (the highest-priority value of the setpoint's BACnet priority array).  This module is
that building, pure and clock-free, for ``deploy/virtual_bms/device.py``:

- the room and the fleet are eq. (1) of Saadabadi et al., "Human-in-the-Loop Distributed
  Control of Grid-Interactive Buildings for Demand Response Participation", integrated by the
  same :class:`edge_agent.core.thermal.ThermalPlant` as the simulated plant (exact over each
  sub-step, power clipped to 0 … n·rated and its ramp to ±ū);
- the thermostat is a PI loop on the zone temperature (cooling: warmer → more power),
  ``P_des = P_I + K_p (θ − θ_eff)``, ``dP_I/dt = (K_p/T_i)(θ − θ_eff)``, whose demand the fleet
  follows as fast as its ramp limit allows.  Not in the paper (it gives no local loop): the
  proportional band is the comfort band 2Δθ (``K_p = n·rated/(2Δθ)``) and ``T_i`` makes the
  closed loop critically damped (see :func:`thermostat_for`).  The integral does not wind up:
  it freezes while the fleet is at 0 or n·rated and the error pushes further out.

At the setpoint and in steady state the power is the paper's baseline n(θamb − θset)/(ηR).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from edge_agent.core.thermal import AmbientProfile, BuildingParameters, ThermalPlant


@dataclass(frozen=True)
class Thermostat:
    """The local PI loop's tuning."""

    gain_kw_per_c: float  # K_p
    integral_time_s: float  # T_i

    def __post_init__(self) -> None:
        if not (self.gain_kw_per_c > 0 and self.integral_time_s > 0
                and math.isfinite(self.gain_kw_per_c) and math.isfinite(self.integral_time_s)):
            raise ValueError(f"thermostat gains must be positive and finite: {self}")


def thermostat_for(params: BuildingParameters) -> Thermostat:
    """Full fleet power across the comfort band; ``T_i`` for a critically damped loop.

    Linearised, with g = ηK_p/n [kW/°C per TCL] the loop is
    ``C s² + (1/R + g) s + g/T_i = 0``; a double root needs ``T_i = 4 C g / (1/R + g)²``.
    """
    _one(params)
    gain = float(params.max_power[0] / (2.0 * params.tolerance[0]))
    g = float(params.cop[0]) * gain / float(params.tcl_count[0])
    conductance = 1.0 / float(params.resistance[0])
    integral_time = 4.0 * float(params.capacitance[0]) * g / (conductance + g) ** 2
    return Thermostat(gain, integral_time)


def _one(params: BuildingParameters) -> None:
    if len(params) != 1:
        raise ValueError(f"the virtual BMS models one building; got {len(params)}")


class ThermostatBuilding:
    """One building (a one-row :class:`BuildingParameters`) under its local thermostat."""

    MAX_SUBSTEP_S = 1.0

    def __init__(self, params: BuildingParameters, ambient: AmbientProfile, time_s: float,
                 thermostat: Thermostat | None = None) -> None:
        _one(params)
        self.params = params
        self.ambient = ambient
        self.thermostat = thermostat or thermostat_for(params)
        self.own_setpoint_c = float(params.setpoint[0])
        self.time_s = float(time_s)
        self.plant = ThermalPlant.at_setpoint(params, float(ambient(time_s)))
        self.integral_kw = float(self.plant.power[0])  # P_I: the baseline holds θ at θset

    @property
    def temperature_c(self) -> float:
        return float(self.plant.temperature[0])

    @property
    def power_kw(self) -> float:
        return float(self.plant.power[0])

    @property
    def ramp_limit_kw_per_s(self) -> float:
        return float(self.params.ramp_limit[0])

    def baseline_kw(self, time_s: float | None = None) -> float:
        t = self.time_s if time_s is None else time_s
        return float(self.params.counterfactual_power(float(self.ambient(t)))[0])

    def demand_kw(self, setpoint_c: float) -> float:
        """What the thermostat asks of the fleet now, before its limits."""
        return self.integral_kw + self.thermostat.gain_kw_per_c * (self.temperature_c
                                                                   - setpoint_c)

    def advance(self, until_s: float, setpoint_c: float) -> None:
        """Run the building from ``time_s`` to ``until_s`` with the effective setpoint held."""
        if not math.isfinite(setpoint_c):
            raise ValueError(f"setpoint must be finite; got {setpoint_c}")
        while self.time_s < until_s - 1e-9:
            h = min(self.MAX_SUBSTEP_S, until_s - self.time_s)
            self._substep(h, setpoint_c)

    def _substep(self, h: float, setpoint_c: float) -> None:
        error = self.temperature_c - setpoint_c
        demand = self.demand_kw(setpoint_c)
        saturated = ((demand >= float(self.params.max_power[0]) and error > 0)
                     or (demand <= 0.0 and error < 0))
        if not saturated:
            self.integral_kw += self.thermostat.gain_kw_per_c / self.thermostat.integral_time_s \
                * error * h
        ramp = np.array([(demand - self.power_kw) / h])
        self.plant.step(ramp, float(self.ambient(self.time_s + 0.5 * h)), h)
        self.time_s += h
