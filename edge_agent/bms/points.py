"""A building's point list (TOML): which BMS points an agent reads and writes, and how.

Modelled on VOLTTRON's driver registry (one entry per point: name, address, units, writable,
priority), validated strictly like the campus file: unknown keys, a missing device section, a
Modbus point with a BACnet object (or the reverse) and values of the wrong dimension are errors
naming the field's path (``points.toml: power_meter.word_order: ...``).  See docs/integrator.md.

Units live at the boundary.  A point's ``units`` is what the *device* speaks (°F, W, BTU/h,
tons of refrigeration...); :func:`to_si` converts a raw value once into the units used inside
(°C, kW) and :func:`from_si` converts a command back.  Limits in the file carry their unit
("2 degC", "0.5 degC/min", "10 %/min") and are stored in internal units (°C, °C/s, %/s).
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from edge_agent.config.toml_file import read_toml
from edge_agent.config.units import Duration, PowerPerTemperature
from edge_agent.plant.base import PlantConfigError

BTU_PER_HOUR_KW = 0.29307107e-3  # 1 BTU/h in kW
TON_KW = 3.5168525  # 1 ton of refrigeration (12 000 BTU/h) in kW

TemperatureUnits = Literal["degC", "degF"]
PowerUnits = Literal["W", "kW", "BTU/h", "ton"]

# internal unit per unit of the device: value_si = raw * factor (+ offset for °F)
_POWER_FACTOR: dict[str, float] = {"W": 1e-3, "kW": 1.0, "BTU/h": BTU_PER_HOUR_KW, "ton": TON_KW}
# BACnet EngineeringUnits names (as bacpypes3 prints them) of each unit a point may declare
BACNET_UNITS: dict[str, str] = {
    "degC": "degrees-celsius", "degF": "degrees-fahrenheit", "W": "watts", "kW": "kilowatts",
    "BTU/h": "btus-per-hour", "ton": "tons-refrigeration", "percent": "percent"}


def to_si(value: float, units: str) -> float:
    """A device value in ``units`` → °C (temperatures), kW (power), % (percent)."""
    if units == "degF":
        return (value - 32.0) * 5.0 / 9.0
    if units in _POWER_FACTOR:
        return value * _POWER_FACTOR[units]
    return value  # degC, kW, percent


def from_si(value: float, units: str) -> float:
    """Inverse of :func:`to_si`: an internal value → the device's ``units``."""
    if units == "degF":
        return value * 9.0 / 5.0 + 32.0
    if units in _POWER_FACTOR:
        return value / _POWER_FACTOR[units]
    return value


_QUANTITY = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S.*?)\s*$")
_DELTA = {"degC": 1.0, "K": 1.0, "degF": 5.0 / 9.0}
_TEMPERATURE_RATE = {f"{u}/{t}": f / s for u, f in _DELTA.items()
                     for t, s in (("s", 1.0), ("min", 60.0), ("h", 3600.0))}
_PERCENT_RATE = {"%/s": 1.0, "%/min": 1.0 / 60.0, "%/h": 1.0 / 3600.0}


def _parser(table: dict[str, float], dimension: str) -> Callable[[object], float]:
    def parse(value: object) -> float:
        match = _QUANTITY.match(value) if isinstance(value, str) else None
        if match is None:
            raise ValueError(f"expected a {dimension} with its unit as a string, e.g. "
                             f"'1 {next(iter(table))}'; got {value!r}")
        unit = match.group(2)
        if unit not in table:
            raise ValueError(f"unit {unit!r} is not a unit of {dimension}; use one of "
                             f"{', '.join(table)}")
        return float(match.group(1)) * table[unit]
    return parse


def _quantity(table: dict[str, float], dimension: str) -> BeforeValidator:
    return BeforeValidator(_parser(table, dimension))


TemperatureDelta = Annotated[float, _quantity(_DELTA, "temperature difference")]
TemperatureRate = Annotated[float, _quantity(_TEMPERATURE_RATE, "temperature rate")]
PercentRate = Annotated[float, _quantity(_PERCENT_RATE, "percentage rate")]
Timeout = Annotated[Duration, Field(gt=0, le=30)]
Name = Annotated[str, Field(pattern=r"^[A-Za-z0-9_.-]{1,64}$")]
BacnetObject = Annotated[str, Field(pattern=r"^[a-z][a-z-]*,\d{1,7}$",
                                    description="bacpypes3 'type,instance', e.g. analog-value,1")]
# bacpypes3 Address syntax for BACnet/IP: host[/prefix][:port]
BacnetAddress = Annotated[str, Field(pattern=r"^[0-9A-Za-z.:-]+(/\d{1,2})?(:\d{1,5})?$")]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


HostPort = Annotated[str, Field(pattern=r"^[0-9A-Za-z.-]+:\d{1,5}$",
                                 description="a BBMD's host:port, e.g. 10.0.0.1:47808")]
# a foreign device's registration lifetime (BACnet's Unsigned16 seconds)
RegistrationLifetime = Annotated[Duration, Field(ge=30, le=65535)]


class BacnetDevice(_Strict):
    address: BacnetAddress
    device_instance: int = Field(ge=0, le=4194302)
    local_address: BacnetAddress
    timeout: Timeout = 1.0
    # BACnet/IP across IP subnets (ASHRAE 135 Annex J): the agent registers as a foreign
    # device with this BBMD, renewed every ``ttl`` (the BBMD keeps it ttl + 30 s)
    bbmd: HostPort | None = None
    ttl: RegistrationLifetime = 900.0


class ModbusDevice(_Strict):
    host: str = Field(min_length=1, max_length=253)
    port: int = Field(default=502, ge=1, le=65535)
    unit_id: int = Field(default=1, ge=0, le=255)
    timeout: Timeout = 1.0


class Point(_Strict):
    """One readable point: a BACnet object's presentValue or a Modbus register (pair)."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    name: Name
    protocol: Literal["bacnet", "modbus"]
    object: BacnetObject | None = None  # bacnet
    # modbus: the first register's address (``register`` in the file; the attribute name
    # ``register`` belongs to pydantic's ABC base)
    first_register: int | None = Field(default=None, ge=0, le=65535, alias="register")
    register_kind: Literal["input", "holding"] = "input"
    data_type: Literal["int16", "uint16", "int32", "uint32", "float32", "int64", "uint64",
                       "float64"] = "float32"
    word_order: Literal["big", "little"] = "big"  # which 16-bit word comes first
    byte_order: Literal["big", "little"] = "big"  # within each word
    scale: float = Field(default=1.0, allow_inf_nan=False)
    # modbus: a register holding a power-of-ten exponent (int16, SunSpec's "_SF"):
    # value = raw · scale · 10^sf, read with the value
    scale_factor_register: int | None = Field(default=None, ge=0, le=65535)

    @model_validator(mode="after")
    def _addressed(self) -> Point:
        if self.protocol == "bacnet":
            if self.object is None:
                raise ValueError("a bacnet point needs `object` (e.g. 'analog-input,1')")
            if self.first_register is not None or self.scale_factor_register is not None:
                raise ValueError("`register` and `scale_factor_register` are for modbus "
                                 "points; this one is bacnet")
        else:
            if self.first_register is None:
                raise ValueError("a modbus point needs `register`")
            if self.object is not None:
                raise ValueError("`object` is for bacnet points; this one is modbus")
        if self.scale == 0:
            raise ValueError("scale: must not be 0")
        return self


class ZoneTemperature(Point):
    units: TemperatureUnits
    weight: float = Field(default=1.0, gt=0, allow_inf_nan=False)


class OutdoorAir(Point):
    """The building's outdoor-air temperature: the campus's weather where a BMS measures it
    (the leader's preview and feasibility take it over the campus file's profile)."""

    units: TemperatureUnits


class PowerMeter(Point):
    units: PowerUnits
    # the building's power is the sum of its meters, each with its sign: -1 for a meter of
    # what the building exports (PV) or of a load that is not the building's
    sign: Literal[1, -1] = 1


class Actuator(_Strict):
    """A commandable BACnet object the agent writes at ``priority`` (and only there).

    ``setpoint-offset``: the zone setpoint; the agent writes the BMS's own setpoint (what it
    would run without our priority: :mod:`edge_agent.bms.setpoint_base`) plus an offset within
    ±``max_offset``, moving at most ``max_rate``.  ``demand-limit``: a chiller/RTU limit in
    percent within [``min_limit``, ``max_limit``], moving at most ``max_rate``.
    """

    name: Name
    kind: Literal["setpoint-offset", "demand-limit"]
    protocol: Literal["bacnet"] = "bacnet"
    object: BacnetObject
    priority: int = Field(ge=1, le=16)
    units: Literal["degC", "degF", "percent"]
    max_offset: TemperatureDelta | None = Field(default=None, gt=0)
    max_rate: float | None = Field(default=None, gt=0)  # °C/s or %/s, parsed below
    min_limit: float = Field(default=0.0, ge=0, le=100)
    max_limit: float = Field(default=100.0, ge=0, le=100)
    # the local loop (edge_agent/bms/actuation.py); None: designed from the building's model
    gain: float | None = Field(default=None, gt=0, allow_inf_nan=False,
                               description="°C per kW (setpoint-offset) or % per kW")
    integral_time: Annotated[Duration, Field(gt=0)] = 10.0
    # what the consensus controller takes as the building's P: the meter (the paper's, and the
    # default), or the local loop's reference, in cascade (beyond the paper): for a building
    # whose meter jumps or lags (staged DX, a meter read once a minute), so that the
    # controller does not answer its own building's compressor staging
    # (docs/integrator.md, "From the controller's ramp to a BMS point")
    controller_power: Literal["meter", "reference"] = "meter"
    # setpoint-offset only: the kW the building sheds per °C of setpoint once it has settled (a
    # bump test's last minutes); the offset then starts from (P_seed − P_ref)/it and the PI
    # trims (beyond the paper), as the demand limit's 100·P_ref/rated does.  None: PI alone
    feedforward: Annotated[PowerPerTemperature, Field(gt=0)] | None = None
    # the feedforward follows P_ref through a first-order lag of this time constant: the
    # settled shed per °C is reached only as the building settles, and a faster move of P_ref
    # asks the building's kick (tens of times the settled figure) for that much more
    # (docs/integrator.md, "Tuning")
    feedforward_time: Annotated[Duration, Field(gt=0)] = 300.0
    # the steps the BMS stores a written value in (e.g. "0.5 degF", "1 %"): a present value
    # within it of our write is our write, not an override; None: exactly our write
    resolution: float | None = Field(default=None, gt=0)  # °C or %, parsed below

    @model_validator(mode="before")
    @classmethod
    def _rate_units(cls, data: Any) -> Any:
        percent = isinstance(data, dict) and data.get("kind") == "demand-limit"
        for name, table in (("max_rate", (_PERCENT_RATE, "percentage rate") if percent
                             else (_TEMPERATURE_RATE, "temperature rate")),
                            ("resolution", ({"%": 1.0}, "percentage") if percent
                             else (_DELTA, "temperature difference"))):
            if isinstance(data, dict) and data.get(name) is not None:
                try:
                    data = {**data, name: _parser(*table)(data[name])}
                except ValueError as exc:
                    raise ValueError(f"{name}: {exc}") from None
        return data

    def resolution_in_units(self) -> float | None:
        """``resolution`` in the point's own units (°F steps for a degF setpoint)."""
        if self.resolution is None:
            return None
        return self.resolution * 9.0 / 5.0 if self.units == "degF" else self.resolution

    @model_validator(mode="after")
    def _kind(self) -> Actuator:
        if self.kind == "setpoint-offset":
            if self.units == "percent":
                raise ValueError("units: a setpoint-offset actuator is in degC or degF")
            if self.max_offset is None or self.max_rate is None:
                raise ValueError("a setpoint-offset actuator needs max_offset and max_rate")
        else:
            if self.units != "percent":
                raise ValueError("units: a demand-limit actuator is in percent")
            if self.max_offset is not None:
                raise ValueError("max_offset: only for setpoint-offset actuators")
            if self.feedforward is not None:
                raise ValueError("feedforward: only for setpoint-offset actuators (a demand "
                                 "limit's is 100·P_ref/rated)")
            if self.min_limit >= self.max_limit:
                raise ValueError("min_limit must be below max_limit")
            if self.max_rate is None:
                raise ValueError("a demand-limit actuator needs max_rate (e.g. '10 %/min')")
        return self


class Heartbeat(_Strict):
    """The point the BMS's watchdog watches: an analog value the agent counts up every tick,
    or a binary value it toggles.  ``priority_array``: the object is commandable (written at
    the agent's priority and relinquished on exit); false: a plain writable value, written
    without a priority, nothing to relinquish.  Checked against the device at start."""

    name: Name
    protocol: Literal["bacnet"] = "bacnet"
    object: BacnetObject
    priority_array: bool = True
    timeout: Annotated[Duration, Field(gt=0)] = 30.0  # the BMS's watchdog (documentation)

    @field_validator("object")
    @classmethod
    def _writable(cls, value: str) -> str:
        if value.split(",")[0] not in ("analog-value", "analog-output", "binary-value",
                                       "binary-output"):
            raise ValueError(f"a heartbeat is an analog or binary value or output (e.g. "
                             f"'analog-value,2'), not {value}")
        return value

    @property
    def toggles(self) -> bool:
        return self.object.startswith("binary-")


def _listed(value: Any) -> Any:
    return [value] if isinstance(value, dict) else value


class PointList(_Strict):
    schema_version: Literal[1]
    building: Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")]
    bacnet: BacnetDevice | None = None
    modbus: ModbusDevice | None = None
    zone_temperatures: list[ZoneTemperature] = Field(min_length=1, max_length=64)
    # one meter (a ``[power_meter]`` table), or several (``[[power_meter]]``) summed with
    # their signs; a single table is read as a list of one
    power_meter: Annotated[list[PowerMeter], BeforeValidator(_listed),
                           Field(min_length=1, max_length=16)]
    actuator: Actuator
    heartbeat: Heartbeat
    outdoor_air: OutdoorAir | None = None

    @property
    def meters(self) -> list[PowerMeter]:
        return self.power_meter

    @property
    def outdoor(self) -> list[OutdoorAir]:
        return [] if self.outdoor_air is None else [self.outdoor_air]

    @model_validator(mode="after")
    def _devices(self) -> PointList:
        points: list[tuple[str, str]] = [
            *((f"zone_temperatures[{k}]", p.protocol)
              for k, p in enumerate(self.zone_temperatures)),
            *((f"power_meter[{k}]" if len(self.meters) > 1 else "power_meter", m.protocol)
              for k, m in enumerate(self.meters)),
            ("actuator", self.actuator.protocol), ("heartbeat", self.heartbeat.protocol),
            *([("outdoor_air", self.outdoor_air.protocol)] if self.outdoor_air else [])]
        for where, protocol in points:
            if getattr(self, protocol) is None:
                raise ValueError(f"{where}: protocol {protocol!r} but no [{protocol}] device "
                                 "section")
        names = [p.name for p in [*self.zone_temperatures, *self.meters, *self.outdoor]] + [
            self.actuator.name, self.heartbeat.name]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"duplicate point name {', '.join(duplicates)}")
        if self.actuator.object == self.heartbeat.object:
            raise ValueError("heartbeat.object: must not be the actuator's object")
        return self

    def weights(self) -> list[float]:
        """The zone temperatures' weights, normalised to sum 1."""
        total = sum(p.weight for p in self.zone_temperatures)
        return [p.weight / total for p in self.zone_temperatures]


class PointsError(PlantConfigError):
    """A point list that cannot be used; the message names the file and the field's path."""


def _location(loc: tuple[int | str, ...]) -> str:
    path = ""
    for part in loc:
        path += f"[{part}]" if isinstance(part, int) else f".{part}" if path else str(part)
    return path


def _message(error: dict[str, object]) -> str:
    text = str(error["msg"])
    return text.removeprefix("Value error, ")


def parse_points(data: dict[str, object], source: str = "points") -> PointList:
    single = isinstance(data.get("power_meter"), dict)  # its errors: power_meter.<field>

    def location(loc: tuple[Any, ...]) -> str:
        if single and loc[:2] == ("power_meter", 0):
            loc = ("power_meter", *loc[2:])
        return _location(loc)
    try:
        return PointList.model_validate(data)
    except ValidationError as exc:
        lines = [": ".join(part for part in (source, location(tuple(e["loc"])),
                                             _message(dict(e))) if part)
                 for e in exc.errors(include_url=False)]
        raise PointsError("\n".join(lines)) from None


def load_points(path: str | Path) -> PointList:
    data = read_toml(path, "point list", PointsError)
    return parse_points(data, str(path))
