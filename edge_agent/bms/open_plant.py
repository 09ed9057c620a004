"""``edge-agent --plant bms --points FILE``: open the BMS plant of a point list, cross-checked
against the campus file before any device is touched."""

from __future__ import annotations

import logging
from pathlib import Path

from edge_agent.bms.plant import BmsPlant
from edge_agent.bms.points import PointList, PointsError, load_points
from edge_agent.config.campus import CampusConfig
from edge_agent.config.state import state_file
from edge_agent.core.thermal import AmbientProfile


def check_against_campus(points: PointList, campus: CampusConfig, building: str,
                         source: str) -> None:
    """The point list is this building's, and its actuator stays within the comfort band."""
    if points.building != building:
        raise PointsError(f"{source}: building: the point list is {points.building!r}'s, "
                          f"this agent runs {building!r}")
    tolerance = campus.building(building).comfort_tolerance
    offset = points.actuator.max_offset
    if offset is not None and offset > tolerance + 1e-9:
        raise PointsError(f"{source}: actuator.max_offset: {offset:g} °C exceeds {building}'s "
                          f"comfort tolerance Δθ = {tolerance:g} °C (campus file)")


def reach_shortfall(points: PointList, campus: CampusConfig, building: str) -> str:
    """'' or why the leader counts on more of this building than its actuator can move: the
    leader takes its zones to reach f·Δθ (``setpoint_reach``, ``control_band``) through an
    offset of Δθ, so an actuator limited below Δθ sheds less than its share."""
    row = campus.building(building)
    offset = points.actuator.max_offset
    if offset is None or offset >= row.comfort_tolerance - 1e-9:
        return ""
    reach = row.setpoint_reach
    return (f"actuator.max_offset {offset:g} °C is below Δθ = {row.comfort_tolerance:g} °C: "
            f"the zones reach {reach * offset:.2g} °C of the {reach * row.comfort_tolerance:.2g}"
            f" °C the leader counts on (setpoint_reach {reach:g}), so this building sheds "
            "less than its share near the top of its band; max_offset = Δθ gives it all")


def open_bms_plant(points_file: Path, campus: CampusConfig, building: str,
                   logger: logging.Logger | None = None, writes_file: Path | None = None
                   ) -> BmsPlant:
    """Raises :class:`PointsError` (bad point list, unit mismatch, another writer at our
    priority: exit 2) or RuntimeError (the BMS does not answer).  ``writes_file``: the record
    of our own writes (default ``<state dir>/<campus>-<building>-bms-writes.json``)."""
    points = load_points(points_file)
    check_against_campus(points, campus, building, str(points_file))
    short = reach_shortfall(points, campus, building)
    if short:
        (logger or logging.getLogger(__name__)).warning("%s: %s", points_file, short)
    if writes_file is None:
        writes_file = state_file(campus.name, f"{building}-bms-writes.json")
    return BmsPlant(points, campus.building(building), AmbientProfile.of_campus(campus),
                    logger, writes_file=writes_file)
