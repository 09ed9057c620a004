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
