"""The campus file (``deploy/campus.toml``): buildings, graph, ambient, control design, sensors.

Validated strictly once at load: unknown keys, values without units or in units of the wrong
dimension, non-finite numbers (``inf``, ``nan``, ``"1e999 kWh/degC"``), non-physical values
and a graph without a spanning tree rooted at the leader are errors naming the field's path.
Temperatures must be plausible for a building on Earth: setpoints within
SETPOINT_RANGE_C (5 … 40 °C), ambient within AMBIENT_RANGE_C (−40 … 60 °C).  After validation
every number is in internal units (see :mod:`edge_agent.config.units`).
"""

from __future__ import annotations

import itertools
from collections import deque
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    field_validator,
    model_validator,
)

from edge_agent.clock.calendar import CampusCalendar, zone
from edge_agent.config.toml_file import read_toml
from edge_agent.config.units import (
    Capacitance,
    ClockTime,
    Duration,
    Power,
    PowerPerTemperature,
    RampRate,
    Resistance,
    Temperature,
    TemperatureDelta,
)

# The paper's campus (Table 1) ships inside the package, so that an installed wheel runs with no
# checkout; deploy/campus.toml is a link to it (one source).  pip installs packages unzipped, so
# the resource is a real file whose path child processes can be given.
DEFAULT_CAMPUS = Path(str(resources.files("edge_agent").joinpath("data", "campus.toml")))

SETPOINT_RANGE_C = (5.0, 40.0)
AMBIENT_RANGE_C = (-40.0, 60.0)

Identifier = Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")]


class _Strict(BaseModel):
    # TOML has inf and nan literals: no non-finite number may reach the maths
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


HOURS_PER_DAY = 24


_UNION_TAGS = ("one", "table")


def _one_or_table(value: object) -> str:
    """Which side of a "value, or a table by local hour" field: so that an error names that
    side's problem only, not both."""
    return _UNION_TAGS[1] if isinstance(value, dict | BaseModel) else _UNION_TAGS[0]


class HourlySlopes(_Strict):
    """The outdoor-air term's slope β by local hour: ``weekday[h]``, ``weekend[h]``."""

    weekday: list[PowerPerTemperature] = Field(min_length=HOURS_PER_DAY,
                                               max_length=HOURS_PER_DAY)
    weekend: list[PowerPerTemperature] = Field(min_length=HOURS_PER_DAY,
                                               max_length=HOURS_PER_DAY)


class BaseLoadProfile(_Strict):
    """The part of the facility meter that eq. (1) does not describe, by local hour (beyond
    the paper): B = ``weekday[h]`` (Monday–Friday) or ``weekend[h]`` (Saturday, Sunday) at local
    hour h of the campus's time zone (0 = 00:00–01:00), plus β·(θamb − θset), where β
    (``outdoor_air``) is one slope or a table of them by local hour like the levels.

    ``leader-console commission`` fits it from a trend log (docs/commissioning.md).  Levels and
    slopes may be negative: they carry the difference between eq. (1)'s single node, fitted on
    the DR time scale, and the building's envelope, gains and schedules."""

    note: str = ""
    weekday: list[Power] = Field(min_length=HOURS_PER_DAY, max_length=HOURS_PER_DAY)
    weekend: list[Power] = Field(min_length=HOURS_PER_DAY, max_length=HOURS_PER_DAY)
    outdoor_air: Annotated[
        Annotated[PowerPerTemperature, Tag("one")] | Annotated[HourlySlopes, Tag("table")],
        Discriminator(_one_or_table)] = Field(
        default=0.0, description="kW per °C of outdoor air above the setpoint: '-2 kW/degC', "
                                 "or { weekday = [24 slopes], weekend = [24 slopes] }")


class BuildingConfig(_Strict):
    """One row of the paper's Table 1, plus the ramp limit of its TCL fleet."""

    id: Identifier
    description: str = ""
    cop: float = Field(gt=0, description="performance coefficient η (cooling, > 0)")
    comfort_tolerance: Annotated[TemperatureDelta, Field(gt=0)] = Field(
        description="Δθ: half-width of the comfort band"
    )
    setpoint: Annotated[Temperature, Field(ge=SETPOINT_RANGE_C[0], le=SETPOINT_RANGE_C[1])]
    thermal_resistance: Annotated[Resistance, Field(gt=0)]
    thermal_capacitance: Annotated[Capacitance, Field(gt=0)]
    tcl_count: int = Field(gt=0)
    rated_power_per_tcl: Annotated[Power, Field(gt=0)]
    ramp_limit: Annotated[RampRate, Field(gt=0)] = Field(description="ū: max |dP/dt|")
    # beyond the paper: eq. (1)'s zone is one node that follows every setpoint move; a real
    # building's floor-area-weighted zone temperature may follow only part of one (zones in
    # setback, or on their own schedules, float whatever the setpoint).  The controller then
    # reaches only setpoint_reach·Δθ of its band through a setpoint offset of at most Δθ, and
    # its comfort index spans that reach (docs/design.md, "Setpoint reach").
    setpoint_reach: float = Field(
        default=1.0, gt=0, le=1, description="f: the share of a setpoint move that the "
                                             "weighted zone temperature follows (1: all)")
    comfort_guard: Annotated[TemperatureDelta, Field(gt=0)] = Field(
        default=1.0, description="hard limit beyond the band edge: past it, protecting the "
                                 "occupants overrides DR (beyond the paper)")
    # beyond the paper: eq. (1) has no term for lights, plugs and fans, which the facility
    # meter also sees; the BMS plant subtracts this from the meter reading, so what the
    # controller sees is eq. (1)'s P.  0 (the paper's mode): the meter is the HVAC power.
    base_load: Annotated[
        Annotated[Power, Field(ge=0), Tag("one")] | Annotated[BaseLoadProfile, Tag("table")],
        Discriminator(_one_or_table)] = Field(
        default=0.0, description="non-HVAC load on the meter: '120 kW', or a table "
                                 "{ weekday = [24 powers], weekend = [24 powers] } by local hour")

    @property
    def max_power_kw(self) -> float:
        return self.tcl_count * self.rated_power_per_tcl


class EdgeConfig(_Strict):
    """``to`` receives ``from``'s measurements (the paper's a_ij > 0 with i = to, j = from)."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True,
                              allow_inf_nan=False)
    source: Identifier = Field(alias="from")
    target: Identifier = Field(alias="to")
    weight: float = Field(default=1.0, gt=0)


class GraphConfig(_Strict):
    note: str = ""
    edges: list[EdgeConfig] = Field(min_length=1)


class AmbientPoint(_Strict):
    time: ClockTime
    temperature: Annotated[Temperature, Field(ge=AMBIENT_RANGE_C[0], le=AMBIENT_RANGE_C[1])]


class AmbientConfig(_Strict):
    """Outdoor temperature: piecewise-linear through the points, held flat outside them."""

    note: str = ""
    profile: list[AmbientPoint] = Field(min_length=1)

    @model_validator(mode="after")
    def _increasing(self) -> AmbientConfig:
        times = [p.time for p in self.profile]
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise ValueError("ambient.profile: times must be strictly increasing")
        return self


class HolidayConfig(_Strict):
    """Whose public holidays the campus keeps (the ``holidays`` package): never similar days
    of a settlement baseline."""

    country: str = Field(pattern=r"^[A-Z]{2}$", description="ISO 3166-1 alpha-2, e.g. US")
    subdivision: str | None = Field(default=None, pattern=r"^[A-Z0-9]{1,3}$",
                                    description="state or province, e.g. CA")


class ControlConfig(_Strict):
    """Design choices of the observer and controller (see docs/design.md)."""

    step: Annotated[Duration, Field(gt=0, le=60)] = 5.0
    rate_time_constant: Annotated[Duration, Field(gt=0)] = Field(
        default=60.0, description="fast pole −1/τ of each building's consensus loop (ξ)"
    )
    comfort_time_constant: Annotated[Duration, Field(gt=0)] = Field(
        default=1800.0, description="slow pole −1/τ of each building's consensus loop (ε)"
    )
    switching_gain_fraction: float = Field(
        default=0.05, gt=0, lt=1,
        description="ρ_i as a fraction of ū_i; eq. (16) needs it below min ū / max ū "
                    "(checked against the buildings)"
    )
    observer_k1: float = Field(default=1.5, gt=0, description="κ1 = k1·√L (Levant)")
    observer_k2: float = Field(default=1.1, gt=1, description="κ2 = k2·L (Levant)")
    perturbation_share: float = Field(
        default=1.0,
        gt=0,
        description="L as a share of the worst case |b_i|·d_i·(ū_i + max ū_j) (Lemma 1)",
    )
    meter_observer_time_constant: Annotated[Duration, Field(gt=0)] = 7200.0
    lowpass_time_constant: Annotated[Duration, Field(gt=0)] = 30.0
    campus_loop_time_constant: Annotated[Duration, Field(gt=0)] = 600.0
    campus_loop_authority: float = Field(default=0.3, ge=0, le=1)


class SensorConfig(_Strict):
    temperature_noise: Annotated[TemperatureDelta, Field(ge=0)] = 0.0
    temperature_quantization: Annotated[TemperatureDelta, Field(ge=0)] = 0.0


class CampusConfig(_Strict):
    schema_version: Literal[1]
    name: Identifier
    description: str = ""
    leader: Identifier
    # the campus's IANA time zone: local days and times of plans, schedules, the ambient
    # profile, the meter history and settlement (edge_agent/clock/calendar.py)
    time_zone: str = "UTC"
    holidays: HolidayConfig | None = None
    buildings: list[BuildingConfig] = Field(min_length=1)
    graph: GraphConfig
    ambient: AmbientConfig
    control: ControlConfig = ControlConfig()
    sensors: SensorConfig = SensorConfig()

    @field_validator("time_zone")
    @classmethod
    def _known_zone(cls, name: str) -> str:
        zone(name)  # ValueError naming it
        return name

    @model_validator(mode="after")
    def _consistent(self) -> CampusConfig:
        ids = [b.id for b in self.buildings]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise ValueError(f"buildings: duplicate id {', '.join(duplicates)}")
        if self.leader not in ids:
            raise ValueError(f"leader: {self.leader!r} is not one of the buildings {ids}")
        seen: set[tuple[str, str]] = set()
        for k, edge in enumerate(self.graph.edges):
            where = f"graph.edges[{k}]"
            for end in (edge.source, edge.target):
                if end not in ids:
                    raise ValueError(f"{where}: unknown building {end!r}")
            if edge.source == edge.target:
                raise ValueError(f"{where}: self-loop on {edge.source!r}")
            if edge.target == self.leader:
                raise ValueError(
                    f"{where}: the leader {self.leader!r} follows the manager's plan, "
                    "it takes no input from other buildings"
                )
            if (edge.source, edge.target) in seen:
                raise ValueError(f"{where}: duplicate edge {edge.source} -> {edge.target}")
            seen.add((edge.source, edge.target))
        _check_switching_gain(self.buildings, self.control.switching_gain_fraction)
        pairs = [(e.source, e.target) for e in self.graph.edges]
        unreachable = _unreachable(self.leader, ids, pairs)
        if unreachable:
            raise ValueError(
                f"graph.edges: no spanning tree rooted at {self.leader}: "
                f"{', '.join(unreachable)} cannot be reached from it (Assumption 1)"
            )
        return self

    @property
    def ids(self) -> list[str]:
        return [b.id for b in self.buildings]

    @property
    def calendar(self) -> CampusCalendar:
        return CampusCalendar(self.time_zone)

    def building(self, building_id: str) -> BuildingConfig:
        for b in self.buildings:
            if b.id == building_id:
                return b
        raise KeyError(f"no building {building_id!r} in campus {self.name!r}; have {self.ids}")


def _check_switching_gain(buildings: list[BuildingConfig], fraction: float) -> None:
    """eq. (16): ρ_max < v̄ = min ū_i.  With ρ_i = f·ū_i that is f < min ū / max ū."""
    slowest = min(buildings, key=lambda b: b.ramp_limit)
    fastest = max(buildings, key=lambda b: b.ramp_limit)
    bound = slowest.ramp_limit / fastest.ramp_limit
    if fraction >= bound:
        raise ValueError(
            f"control.switching_gain_fraction: {fraction:g} violates eq. (16), ρ_max < min ū_i: "
            f"with ρ_i = f·ū_i it needs f < min ū / max ū = {bound:.3f} "
            f"({slowest.id} {slowest.ramp_limit * 60:g} kW/min, "
            f"{fastest.id} {fastest.ramp_limit * 60:g} kW/min)")


def _unreachable(root: str, ids: list[str], edges: list[tuple[str, str]]) -> list[str]:
    children: dict[str, list[str]] = {i: [] for i in ids}
    for source, target in edges:
        children[source].append(target)
    reached, queue = {root}, deque([root])
    while queue:
        for child in children[queue.popleft()]:
            if child not in reached:
                reached.add(child)
                queue.append(child)
    return [i for i in ids if i not in reached]


class ConfigError(Exception):
    """A campus file that cannot be used; the message names each offending field."""


def _format_location(data: object, loc: tuple[int | str, ...]) -> str:
    path = ""
    node = data
    for part in loc:
        if isinstance(part, int):
            path += f"[{part}]"
            node = node[part] if isinstance(node, list) and part < len(node) else None
            if isinstance(node, dict) and "id" in node:
                path += f"({node['id']})"
        elif part in _UNION_TAGS and not (isinstance(node, dict) and part in node):
            continue  # which side of a union pydantic tried: not a key of the file
        else:
            path += f".{part}" if path else str(part)
            node = node.get(part) if isinstance(node, dict) else None
    return path or "campus"


def parse_campus(data: dict[str, object], source: str = "campus") -> CampusConfig:
    try:
        return CampusConfig.model_validate(data)
    except ValidationError as exc:
        lines = [
            f"  {_format_location(data, tuple(err['loc']))}: {err['msg']}"
            for err in exc.errors(include_url=False)
        ]
        raise ConfigError(f"{source}: invalid campus configuration\n" + "\n".join(lines)) from None


def load_campus(path: str | Path = DEFAULT_CAMPUS) -> CampusConfig:
    data = read_toml(path, "campus file (--campus FILE)", ConfigError)
    return parse_campus(data, str(path))
