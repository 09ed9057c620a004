"""Physical quantities at the configuration boundary.

Configuration files speak the paper's units (Table 1: kWh/°C, °C/kW, kW) and carry the unit
with every dimensional value, e.g. ``thermal_capacitance = "10.0 kWh/degC"``.  Each quantity
type below accepts the units of one dimension and converts them, once, to the units used
everywhere inside the code:

    time s, power kW, energy kJ (= kW·s), temperature °C, thermal capacitance kJ/°C,
    thermal resistance °C/kW, ramp rate kW/s.

A value in a unit of the wrong dimension ("15 kW" for a capacitance), a bare number for a
dimensional quantity or a number that overflows to infinity ("1e999 kWh/degC") is a validation
error; pydantic reports it with the field's path.
"""

from __future__ import annotations

import math
import re
from typing import Annotated

from pydantic import BeforeValidator

_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*([^\s\d].*?)?\s*$")

# factor to the internal unit, per accepted spelling
_DIMENSIONS: dict[str, dict[str, float]] = {
    "thermal capacitance": {
        "kWh/degC": 3600.0,
        "kWh/°C": 3600.0,
        "kWh/K": 3600.0,
        "kJ/degC": 1.0,
        "kJ/°C": 1.0,
        "kJ/K": 1.0,
        "MJ/K": 1000.0,
    },
    "thermal resistance": {"degC/kW": 1.0, "°C/kW": 1.0, "K/kW": 1.0, "K/W": 1000.0},
    "power": {"kW": 1.0, "W": 1e-3, "MW": 1e3},
    "temperature": {"degC": 1.0, "°C": 1.0},
    "temperature difference": {"degC": 1.0, "°C": 1.0, "K": 1.0},
    "ramp rate": {"kW/s": 1.0, "kW/min": 1.0 / 60.0, "kW/h": 1.0 / 3600.0, "MW/min": 1e3 / 60.0},
    "duration": {"s": 1.0, "min": 60.0, "h": 3600.0},
    "power per temperature": {"kW/degC": 1.0, "kW/°C": 1.0, "kW/K": 1.0, "W/K": 1e-3},
}


def parse_quantity(value: object, dimension: str) -> float:
    """Convert ``"<number> <unit>"`` of the given dimension to the internal unit."""
    units = _DIMENSIONS[dimension]
    if isinstance(value, bool) or not isinstance(value, str):
        raise ValueError(
            f"expected a {dimension} with its unit as a string, e.g. "
            f"'{1.0} {next(iter(units))}'; got {value!r}"
        )
    match = _QUANTITY.match(value)
    if match is None or match.group(2) is None:
        raise ValueError(f"expected '<number> <unit>' for a {dimension}; got {value!r}")
    number, unit = float(match.group(1)), match.group(2).strip()
    if not math.isfinite(number):
        raise ValueError(f"{value!r} is not a finite {dimension}")
    if unit not in units:
        raise ValueError(
            f"unit {unit!r} is not a unit of {dimension}; use one of {', '.join(units)}"
        )
    return number * units[unit]


def _quantity(dimension: str) -> BeforeValidator:
    return BeforeValidator(lambda value: parse_quantity(value, dimension))


Capacitance = Annotated[float, _quantity("thermal capacitance")]
Resistance = Annotated[float, _quantity("thermal resistance")]
Power = Annotated[float, _quantity("power")]
Temperature = Annotated[float, _quantity("temperature")]
TemperatureDelta = Annotated[float, _quantity("temperature difference")]
RampRate = Annotated[float, _quantity("ramp rate")]
Duration = Annotated[float, _quantity("duration")]
PowerPerTemperature = Annotated[float, _quantity("power per temperature")]


def parse_clock(value: object) -> float:
    """``"HH:MM"`` or ``"HH:MM:SS"`` → seconds after midnight of the campus day."""
    if not isinstance(value, str):
        raise ValueError(f"expected a time of day 'HH:MM' as a string; got {value!r}")
    parts = value.strip().split(":")
    if len(parts) not in (2, 3) or not all(p.isdigit() for p in parts):
        raise ValueError(f"expected a time of day 'HH:MM' or 'HH:MM:SS'; got {value!r}")
    hours, minutes, seconds = (int(p) for p in [*parts, "0"][:3])
    if hours > 47 or minutes > 59 or seconds > 59:
        raise ValueError(f"time of day out of range: {value!r}")
    return float(hours * 3600 + minutes * 60 + seconds)


def format_clock(seconds: float) -> str:
    total = round(seconds)
    return f"{total // 3600:02d}:{total % 3600 // 60:02d}:{total % 60:02d}"


ClockTime = Annotated[float, BeforeValidator(parse_clock)]
