"""Tuning the setpoint-offset loop from a building's step response (beyond the paper).

The local loop (:mod:`edge_agent.bms.actuation`) moves a setpoint offset so that the meter
follows P_ref.  What it acts on is the building's own thermostat, whose answer to a setpoint
step is not a first-order lag but a *kick*: the HVAC stops (or runs flat out) at once while the
zones drift to the new setpoint, then settles at the steady change.  In the EnergyPlus medium
office a +1 °C step sheds 39 kW in its first minutes and 26 kW after four; in the stand-alone
retail building 25 kW, then 4 kW (docs/integrator.md, "Tuning the local loop").  A meter read
once a minute and a BMS that lags it add a dead time θ of a minute or two.

For such a plant the loop's crossover is set by the kick K_hf [kW/°C], not by the steady gain:
an integral rate K_p/T_i above about 1/(2·K_hf·θ) rings at the period of the dead time, as the
eq. (1) virtual BMS's tuning (T_i = 10 s, for a meter read every tick) did on EnergyPlus
buildings (the office's meter swung 225 ↔ 335 kW every five minutes before any event).  So:

    K_p = PROPORTIONAL_SHARE / K_hf,    K_p / T_i = INTEGRAL_SHARE / (K_hf · θ)

(loop gain ¼ at the kick, and the integral's crossover at half the dead time's, a phase
margin of about 60°).  The steady error then dies away on the time scale K_hf·θ/(INTEGRAL_SHARE
· K_ss): a few minutes for an office, longer for a building whose kick is much larger than its
steady change; the campus loop carries the rest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

PROPORTIONAL_SHARE = 0.25
INTEGRAL_SHARE = 0.5


@dataclass(frozen=True)
class LoopTuning:
    gain_c_per_kw: float  # K_p: °C of setpoint offset per kW of power error
    integral_time_s: float  # T_i


def setpoint_loop_tuning(kick_kw_per_c: float, dead_time_s: float) -> LoopTuning:
    """The rule above, for a building that sheds ``kick_kw_per_c`` in the first minutes of a
    1 °C setpoint step, read with ``dead_time_s`` of delay."""
    if not (kick_kw_per_c > 0 and dead_time_s > 0 and math.isfinite(kick_kw_per_c * dead_time_s)):
        raise ValueError(f"the kick ({kick_kw_per_c!r} kW/°C) and the dead time "
                         f"({dead_time_s!r} s) must be positive and finite")
    gain = PROPORTIONAL_SHARE / kick_kw_per_c
    return LoopTuning(gain, gain * kick_kw_per_c * dead_time_s / INTEGRAL_SHARE)


def eq1_kick_kw_per_c(kw_per_c: float, time_constant_s: float, period_s: float) -> float:
    """The kick of eq. (1) under an ideal thermostat (the commissioning fit's): what it sheds in
    the first ``period_s`` of a 1 °C step, (1/g)/(1 − exp(−h/τ)).  Against a +1 °C bump it is
    an upper bound (the retail building's row says 127 kW/°C, EnergyPlus 25: its equipment
    cannot drop more than it draws), but not against a small move, which the equipment can
    follow in full: EnergyPlus answers ±0.1 °C with 311–434 kW/°C in the first minute.  A loop
    tuned from it can cycle; it then detunes itself (:mod:`edge_agent.bms.oscillation`)."""
    return kw_per_c / -math.expm1(-period_s / time_constant_s)
