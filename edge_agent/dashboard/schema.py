"""The dashboard's schema: Rerun entity paths, the snapshots logged into them, their styles.

Declared here once: every agent's live stream (:mod:`edge_agent.dashboard.stream`), the console's
and its offline recording use the same paths, on one timeline and with one application id, so
that one viewer (or one merged ``.rrd``) shows the whole campus (docs/design.md, "The dashboard").
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rerun as rr  # imported here, not first in a worker thread (imports hold the GIL)
from numpy.typing import NDArray

APPLICATION_ID = "campus_dr"
TIMELINE = "campus_time"
ROOT = "campus"

COMFORT_MEASURED = "comfort/measured"
COMFORT_ESTIMATE = "comfort/estimate"
COMFORT_TRUE = "comfort/true"  # offline simulation only: the plant's true ε
TEMPERATURE = "temperature"
BAND_LOW = "band/low"
BAND_HIGH = "band/high"
POWER = "power"
BASELINE = "baseline"
RAMP = "ramp"
COMPONENTS = ("comfort", "rate")  # the two coordinates of δ, δ̂ and the plan: ε and ξ
CONSENSUS_ERROR = tuple(f"consensus/error/{c}" for c in COMPONENTS)
CONSENSUS_ESTIMATE = tuple(f"consensus/estimate/{c}" for c in COMPONENTS)
OBSERVER_ERROR = tuple(f"observer/error/{c}" for c in COMPONENTS)
NEIGHBOURS = "neighbours"
EVENTS = "events"

CAMPUS_POWER = f"{ROOT}/power"
CAMPUS_BASELINE = f"{ROOT}/baseline"
CAMPUS_REDUCTION = f"{ROOT}/reduction"
CAMPUS_COMMITMENT = f"{ROOT}/commitment"
CAMPUS_EFFECTIVE = f"{ROOT}/effective_commitment"  # R* + the campus-meter loop's correction
CAMPUS_PLAN = tuple(f"{ROOT}/plan/{c}" for c in COMPONENTS)
CAMPUS_EVENTS = f"{ROOT}/{EVENTS}"

# campus-level children of ``campus/``: no building may be called so
RESERVED_IDS = frozenset({"power", "baseline", "reduction", "commitment",
                          "effective_commitment", "plan", EVENTS})

NAN2: tuple[float, float] = (math.nan, math.nan)


def building_path(building: str, leaf: str = "") -> str:
    """``campus/<building>[/<leaf>]``."""
    if not building or "/" in building or building in RESERVED_IDS:
        raise ValueError(f"building id {building!r} cannot be an entity path segment here")
    return f"{ROOT}/{building}/{leaf}" if leaf else f"{ROOT}/{building}"


def neighbour_alive_path(building: str, neighbour: str) -> str:
    return building_path(building, f"{NEIGHBOURS}/{neighbour}/alive")


@dataclass(frozen=True, slots=True)
class BuildingSnapshot:
    """What one edge agent shows at one control tick (NaN: unknown)."""

    building: str
    campus_time: float  # s after midnight
    comfort_measured: float
    comfort_estimate: float
    temperature: float  # °C
    band_low: float  # °C
    band_high: float  # °C
    power: float  # kW
    baseline: float  # kW
    ramp: float  # kW/s
    consensus_error: tuple[float, float] = NAN2
    consensus_estimate: tuple[float, float] = NAN2
    observer_error: tuple[float, float] = NAN2
    neighbours_alive: Mapping[str, bool] = field(default_factory=dict)
    events: tuple[str, ...] = ()  # free text, e.g. "isolated: returning to baseline"

    def scalars(self) -> dict[str, float]:
        """Leaf path (under ``campus/<building>/``) → value."""
        out = {COMFORT_MEASURED: self.comfort_measured, COMFORT_ESTIMATE: self.comfort_estimate,
               TEMPERATURE: self.temperature, BAND_LOW: self.band_low, BAND_HIGH: self.band_high,
               POWER: self.power, BASELINE: self.baseline, RAMP: self.ramp}
        for paths, values in ((CONSENSUS_ERROR, self.consensus_error),
                              (CONSENSUS_ESTIMATE, self.consensus_estimate),
                              (OBSERVER_ERROR, self.observer_error)):
            out.update(zip(paths, values, strict=True))
        for neighbour, alive in self.neighbours_alive.items():
            out[f"{NEIGHBOURS}/{neighbour}/alive"] = 1.0 if alive else 0.0
        return {leaf: float(v) for leaf, v in out.items()}

    def entity_scalars(self) -> dict[str, float]:
        return {building_path(self.building, leaf): v for leaf, v in self.scalars().items()}

    @property
    def events_path(self) -> str:
        return building_path(self.building, EVENTS)

    @property
    def style_key(self) -> str:
        return self.building

    def styles(self) -> dict[str, Any]:
        return building_styles(self.building, self.neighbours_alive)


@dataclass(frozen=True, slots=True)
class CampusSnapshot:
    """What the leader console shows at one instant of a live event (NaN: unknown)."""

    campus_time: float  # s after midnight
    power: float  # kW, campus meter
    baseline: float  # kW
    commitment: float  # kW, R*
    effective_commitment: float = math.nan  # kW, R* + campus-loop correction
    plan: tuple[float, float] = NAN2  # (ε_ref, ξ_ref)
    events: tuple[str, ...] = ()  # plan versions, decisions, warnings

    def entity_scalars(self) -> dict[str, float]:
        return {CAMPUS_POWER: self.power, CAMPUS_BASELINE: self.baseline,
                CAMPUS_REDUCTION: self.baseline - self.power,
                CAMPUS_COMMITMENT: self.commitment, CAMPUS_EFFECTIVE: self.effective_commitment,
                CAMPUS_PLAN[0]: self.plan[0], CAMPUS_PLAN[1]: self.plan[1]}

    events_path = CAMPUS_EVENTS
    style_key = ROOT

    def styles(self) -> dict[str, Any]:
        return campus_styles()


Snapshot = BuildingSnapshot | CampusSnapshot


_GREY = (150, 150, 150)


def building_styles(building: str, neighbours: Iterable[str] = ()) -> dict[str, Any]:
    """Static ``SeriesLines`` (legend names, colours) of one building's scalar entities."""
    styles: dict[str, Any] = {
        building_path(building, COMFORT_MEASURED): rr.SeriesLines(names=f"{building} measured"),
        building_path(building, COMFORT_ESTIMATE): rr.SeriesLines(names=building),
        building_path(building, COMFORT_TRUE): rr.SeriesLines(names=building),
        building_path(building, TEMPERATURE): rr.SeriesLines(names="temperature"),
        building_path(building, BAND_LOW): rr.SeriesLines(names="band low", colors=_GREY),
        building_path(building, BAND_HIGH): rr.SeriesLines(names="band high", colors=_GREY),
        building_path(building, POWER): rr.SeriesLines(names="power"),
        building_path(building, BASELINE): rr.SeriesLines(names="baseline", colors=_GREY),
        building_path(building, RAMP): rr.SeriesLines(names="ramp"),
    }
    for paths in (CONSENSUS_ERROR, CONSENSUS_ESTIMATE, OBSERVER_ERROR):
        for path in paths:
            styles[building_path(building, path)] = rr.SeriesLines(names=building)
    for neighbour in neighbours:
        styles[neighbour_alive_path(building, neighbour)] = rr.SeriesLines(names=neighbour)
    return styles


_RED = (220, 50, 50)
_BLUE = (40, 110, 220)
_ORANGE = (240, 150, 30)
_WHITE = (235, 235, 235)


def campus_styles() -> dict[str, Any]:
    """Static ``SeriesLines`` of the console's campus-level entities."""
    return {
        CAMPUS_REDUCTION: rr.SeriesLines(names="reduction", colors=_BLUE, widths=2.0),
        CAMPUS_COMMITMENT: rr.SeriesLines(names="commitment R*", colors=_RED, widths=2.0),
        CAMPUS_EFFECTIVE: rr.SeriesLines(names="effective commitment", colors=_ORANGE),
        CAMPUS_POWER: rr.SeriesLines(names="campus power", colors=_BLUE, widths=2.0),
        CAMPUS_BASELINE: rr.SeriesLines(names="baseline", colors=_GREY, widths=2.0),
        CAMPUS_PLAN[0]: rr.SeriesLines(names="plan ε_ref", colors=_WHITE, widths=1.0),
        CAMPUS_PLAN[1]: rr.SeriesLines(names="plan ξ_ref", colors=_WHITE, widths=1.0),
    }


def log_styles(rec: Any, styles: Mapping[str, Any]) -> None:
    for path, style in styles.items():
        rec.log(path, style, static=True)


def scalar_columns(snapshots: Sequence[Snapshot]) -> dict[str, tuple[list[float], list[float]]]:
    """Entity path → (times, values) over a batch of snapshots."""
    series: dict[str, tuple[list[float], list[float]]] = {}
    for snap in snapshots:
        for path, value in snap.entity_scalars().items():
            times, values = series.setdefault(path, ([], []))
            times.append(snap.campus_time)
            values.append(value)
    return series


Values = Sequence[float] | NDArray[np.float64]


def campus_times(times: Values) -> Any:
    """The timeline column of campus instants: a timestamp timeline (UTC seconds), so the
    viewer shows each point's date and time, across midnight and for months."""
    return rr.TimeColumn(TIMELINE, timestamp=np.asarray(times, np.float64))


def send_scalar_columns(rec: Any, series: Mapping[str, tuple[Values, Values]]) -> None:
    """One ``send_columns`` per entity path: (campus times, values)."""
    for path, (times, values) in series.items():
        rec.send_columns(path, indexes=[campus_times(times)],
                         columns=rr.Scalars.columns(scalars=np.asarray(values, np.float64)))


def send_text_events(rec: Any, path: str, times: Sequence[float], texts: Sequence[str],
                     level: str = "INFO") -> None:
    if not texts:
        return
    rec.send_columns(path, indexes=[campus_times(times)],
                     columns=rr.TextLog.columns(text=list(texts), level=[level] * len(texts)))
