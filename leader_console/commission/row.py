"""The campus-file row a fit commissions, with where each value comes from.

Eq. (1) has n·rated, η, R and C; (θ, P, θamb) identify only τ = R·C and g = η·R/n
(docs/commissioning.md, "Identifiability").  The rest is fixed by stated conventions:

- η (cop): ASSUMED, ``--cop`` (default the paper's 2.5); it changes no prediction.
- n (tcl_count): ASSUMED, P̄ / ``--unit-size`` rounded (default the paper's 5 kW units).
- rated_power_per_tcl = P̄ / n, R = g·n/η, C = τ/R: FITTED (from τ, g, P̄ and the conventions).
- setpoint, ramp_limit, setpoint_reach, base_load: FITTED; comfort_tolerance: ASSUMED, the
  manager's choice.
"""

from __future__ import annotations

import datetime as dt
import re
from dataclasses import dataclass

import numpy as np

from edge_agent.core.arrays import FloatArray
from leader_console.commission.fit import Fit
from leader_console.commission.trends import STEP_S, Trends

DEFAULT_COP = 2.5  # the paper's Table 1, every building
DEFAULT_UNIT_KW = 5.0  # the paper's Table 1 rated_power_per_tcl
DEFAULT_TOLERANCE_C = 1.0


@dataclass(frozen=True)
class Conventions:
    cop: float = DEFAULT_COP
    unit_kw: float = DEFAULT_UNIT_KW
    tolerance_c: float = DEFAULT_TOLERANCE_C


@dataclass(frozen=True)
class Row:
    building: str
    cop: float
    tolerance_c: float
    setpoint_c: float
    resistance: float  # °C/kW
    capacitance: float  # kJ/°C
    tcl_count: int
    rated_kw: float
    ramp_kw_per_s: float
    base_table: FloatArray  # (2, 24)
    base_slopes: FloatArray  # (2, 24) β by local hour
    weekend_assumed: bool
    unit_kw: float


def ramp_limit(trends: Trends, hour: FloatArray) -> float:
    """ū: the largest |ΔP|/Δt of the meter between two valid minutes of the same local hour
    (a base-load step falls on the hour: it is not the HVAC's ramp)."""
    valid = trends.valid[1:] & trends.valid[:-1] & (hour[1:] == hour[:-1])
    steps = np.abs(np.diff(trends.power))[valid]
    return float(np.max(steps)) / STEP_S if len(steps) else 0.0


def build_row(building: str, fit: Fit, trends: Trends, hour: FloatArray,
              conventions: Conventions) -> Row:
    dynamics = fit.dynamics
    n = max(1, round(dynamics.max_power_kw / conventions.unit_kw))
    resistance = dynamics.gain * n / conventions.cop
    table, assumed = fit.base.table, fit.base.weekend_assumed
    return Row(building, conventions.cop, conventions.tolerance_c, fit.held_c,
               resistance, dynamics.time_constant_s / resistance, n, dynamics.max_power_kw / n,
               max(ramp_limit(trends, hour), 1e-6), table, fit.base.slopes, assumed,
               conventions.unit_kw)


def _span(trends: Trends) -> str:
    valid = trends.time[trends.valid]
    first = dt.datetime.fromtimestamp(float(valid[0]), dt.UTC)
    last = dt.datetime.fromtimestamp(float(valid[-1]) + STEP_S, dt.UTC)
    return f"{first:%Y-%m-%dT%H:%MZ} … {last:%Y-%m-%dT%H:%MZ}"


def _hours(values: FloatArray, unit: str = "kW", digits: int = 1) -> str:
    return ", ".join(f'"{v:.{digits}f} {unit}"' for v in values)


def _slopes(slopes: FloatArray, hours_own: int, weekend_note: str) -> str:
    """``outdoor_air``: one slope if every hour has the same, else the table by local hour."""
    if np.all(slopes == slopes[0, 0]):
        return f'outdoor_air = "{slopes[0, 0]:.3f} kW/degC"\n'
    return f"""
[buildings.base_load.outdoor_air]  # FITTED: beta by local hour ({hours_own} of 48 its own)
weekday = [{_hours(slopes[0], "kW/degC", 2)}]
weekend = [{_hours(slopes[1], "kW/degC", 2)}]  # {weekend_note}
"""


def _reach(share: float) -> str:
    """f for the row: two decimals, within the campus file's (0, 1]."""
    return f"{min(max(share, 0.01), 1.0):.2f}"


def _g(value: float, digits: int = 4) -> str:
    return f"{value:.{digits}g}"


def row_toml(row: Row, fit: Fit, trends: Trends, held_out: str = "") -> str:
    """The ``[[buildings]]`` table, each value's provenance in a comment."""
    bumps = ", ".join(
        f"{dt.datetime.fromtimestamp(float(trends.time[b.start]), dt.UTC):%Y-%m-%dT%H:%MZ} "
        f"+{b.size_c:.2g} °C for {b.duration_s() / 60:g} min" for b in fit.bumps) or \
        "none (the schedule's setpoint steps: weakly identified, see docs/commissioning.md)"
    source = f"{trends.source},\n# {_span(trends)}, {fit.rows_fitted} valid 1-min rows" + \
        (f"; held out, not fitted: {held_out}" if held_out else "")
    tau, gain = fit.dynamics.time_constant_s, fit.dynamics.gain
    weekend_note = "ASSUMED: no weekend in the log, the weekday profile" if row.weekend_assumed \
        else "FITTED"
    return f"""\
# Commissioned by `leader-console commission {row.building}` from {source}.
# Dynamics FITTED (scipy least_squares, discretised eq. (1) under the BMS thermostat) on the
# responses to: {bumps}.
# Identified: tau = R*C = {tau / 60:.3g} min, g = cop*R/tcl_count = {_g(gain)} degC/kW
# (1/g = {_g(1 / gain)} kW per degC of zone temperature); the weighted zone temperature follows
# {fit.dynamics.participation:.2f} of a setpoint step; cop and tcl_count are conventions.
[[buildings]]
id = "{row.building}"
description = "commissioned from {trends.source.split('/')[-1]}"
cop = {row.cop:g}  # ASSUMED (--cop): not identifiable, only cop*R/tcl_count is
comfort_tolerance = "{row.tolerance_c:g} degC"  # ASSUMED (--tolerance): the manager's choice
setpoint = "{row.setpoint_c:.1f} degC"  # FITTED: the zone temperature held 10-18 h local
thermal_resistance = "{_g(row.resistance, 5)} degC/kW"  # FITTED: g*tcl_count/cop
thermal_capacitance = "{_g(row.capacitance / 3600.0, 5)} kWh/degC"  # FITTED: tau/R
tcl_count = {row.tcl_count}  # ASSUMED: capacity / {row.unit_kw:g} kW units (--unit-size)
rated_power_per_tcl = "{_g(row.rated_kw, 5)} kW"  # FITTED: eq. (1)'s HVAC capacity / tcl_count
ramp_limit = "{_g(row.ramp_kw_per_s * 60.0, 4)} kW/min"  # FITTED: max |dP/dt| within an hour
setpoint_reach = {_reach(fit.dynamics.participation)}  # FITTED: the zones' share of a setpoint step

[buildings.base_load]  # FITTED: meter - eq. (1)'s HVAC power, least squares on the log
note = "by local hour of the campus time zone, plus outdoor_air * (outdoor air - setpoint)"
weekday = [{_hours(row.base_table[0])}]
weekend = [{_hours(row.base_table[1])}]  # {weekend_note}
{_slopes(row.base_slopes, fit.base.own_slopes, weekend_note)}"""


_BUILDING_BLOCK = re.compile(r"^\[\[buildings\]\]\s*$", re.M)
_ANY_TABLE = re.compile(r"^\[(?!buildings\.)[^\]]*\]\]?\s*$", re.M)


def campus_with_row(campus_text: str, building: str, row_text: str) -> str:
    """The campus file's text with ``building``'s ``[[buildings]]`` table replaced by
    ``row_text`` (or appended to the buildings if the campus has no such building)."""
    starts = [m.start() for m in _BUILDING_BLOCK.finditer(campus_text)]
    for start in starts:
        body = campus_text[start:]
        end_match = _ANY_TABLE.search(body, pos=len("[[buildings]]"))
        end = start + (end_match.start() if end_match else len(body))
        block = campus_text[start:end]
        if re.search(rf'^id\s*=\s*"{re.escape(building)}"', block, re.M):
            return campus_text[:start] + row_text + "\n" + campus_text[end:]
    if not starts:
        return campus_text + "\n" + row_text
    last = starts[-1]
    end_match = _ANY_TABLE.search(campus_text, pos=last + len("[[buildings]]"))
    end = end_match.start() if end_match else len(campus_text)
    return campus_text[:end] + row_text + "\n" + campus_text[end:]

