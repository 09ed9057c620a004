"""Eq. (1) of the paper under the BMS's own thermostat: what a setpoint trend makes a building do.

The building is eq. (1) with the HVAC power P as input, discretised exactly as
:class:`edge_agent.core.thermal.ThermalPlant` does (zero-order hold of the minute's mean power):

    θ_{k+1} = θ∞ + (θ_k − θ∞)·d,   θ∞ = θamb − g·P,   d = exp(−h/τ),

with τ = R·C and g = η·R/n, the only two combinations of (η, R, C, n) that (θ, P, θamb)
identify (docs/commissioning.md, "Identifiability").  In a trend log the BMS's thermostat,
not the controller, chooses P: it draws what brings θ to the setpoint by the end of the minute,
within 0 … P̄ (beyond the paper: an ideal thermostat, no deadband).  The meter sees P plus the
base load B (local hour), which no setpoint moves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from edge_agent.core.arrays import FloatArray

STEP_S = 60.0


@dataclass(frozen=True)
class Dynamics:
    time_constant_s: float  # τ = R·C
    gain: float  # g = η·R/n [°C/kW]: the steady temperature drop per kW of HVAC power
    max_power_kw: float  # P̄ = n·rated
    # f: the share of a setpoint step that the floor-area-weighted zone temperature follows.
    # 1 when every zone is held on the setpoint that moves (an office); less in a building
    # whose zones run different schedules (a hotel's guest rooms, a school in summer), where
    # the zones in setback float whatever the setpoint.  The fit needs it, and so does the
    # controller: through an offset of at most Δθ the zones reach only f·Δθ, the row's
    # ``setpoint_reach`` (BuildingParameters.control_band).
    participation: float = 1.0


@dataclass(frozen=True)
class Response:
    temperature: FloatArray  # θ at the end of each minute
    hvac_power: FloatArray  # P, the minute's mean


def thermostat_response(dynamics: Dynamics, setpoint: FloatArray, outdoor: FloatArray,
                        start_temperature: float) -> Response:
    """θ and P minute by minute from θ(0⁻) = ``start_temperature``: each minute P brings θ
    to that minute's setpoint if it can, else it is clipped at 0 or P̄."""
    decay = math.exp(-STEP_S / dynamics.time_constant_s)
    gain, top = dynamics.gain, dynamics.max_power_kw
    temperature: list[float] = []
    power: list[float] = []
    theta = start_temperature
    # plain floats: the fit calls this thousands of times, numpy scalars cost 5× more
    for sp, ambient in zip(setpoint.tolist(), outdoor.tolist(), strict=True):
        # the steady state that lands θ exactly on the setpoint, and the power it takes
        target = (sp - decay * theta) / (1.0 - decay)
        p = min(max((ambient - target) / gain, 0.0), top)
        steady = ambient - gain * p
        theta = steady + (theta - steady) * decay
        temperature.append(theta)
        power.append(p)
    return Response(np.array(temperature), np.array(power))


def measured_hvac_power(dynamics: Dynamics, temperature: FloatArray, outdoor: FloatArray,
                        start_temperature: float) -> FloatArray:
    """The power eq. (1) must have drawn, minute by minute, for θ to go from each minute's
    start to the measured θ at its end (the exact inverse of the step above), within 0 … P̄:
    the HVAC power of a building that holds what it held, whatever its setpoint trend says."""
    decay = math.exp(-STEP_S / dynamics.time_constant_s)
    start = np.concatenate([[start_temperature], temperature[:-1]])
    steady = (temperature - decay * start) / (1.0 - decay)
    return np.asarray(np.clip((outdoor - steady) / dynamics.gain, 0.0, dynamics.max_power_kw))
