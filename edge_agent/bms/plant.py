"""A real building behind its BMS: the :class:`~edge_agent.plant.base.Plant` of a point list.

Every tick :meth:`BmsPlant.read` writes the heartbeat and reads the zones, the meter, the
actuator and the inputs' status flags in one bounded round; :meth:`BmsPlant.command_ramp` turns
the controller's ramp into the actuator's value (:mod:`edge_agent.bms.actuation`) and writes it
at the configured priority, and only there.  An operator's override, readings that fail and
every exit give the actuator back to the BMS (docs/integrator.md, "Safety behaviours").
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable, Coroutine
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

from edge_agent.bms.actuation import LocalLoop, proportional_band_sensitivity
from edge_agent.bms.bacnet_client import BacnetClient
from edge_agent.bms.clamp import Clamped, ClampWatch, judge_override
from edge_agent.bms.connection import BmsConnection
from edge_agent.bms.device_io import DeviceError
from edge_agent.bms.own_writes import OwnWrites, check_heartbeat, claim, commanded
from edge_agent.bms.points import (
    BACNET_UNITS,
    Actuator,
    OutdoorAir,
    Point,
    PointList,
    PointsError,
    to_si,
)
from edge_agent.bms.reads import TickReads, point_value
from edge_agent.bms.setpoint_base import OffsetSetpoint, SetpointBase, base_without
from edge_agent.config.campus import BuildingConfig
from edge_agent.core.base_load import BaseLoad
from edge_agent.core.thermal import AmbientProfile, BuildingParameters
from edge_agent.plant.base import Measurement

T = TypeVar("T")
HEARTBEAT_WRAP = 1_000_000  # the counter restarts at 0 here (a float32 AV stays exact)
FAULT_ORDER = ("unreachable", "timeout", "device-error", "sensor-fault", "stale", "bad-value",
               "override")


def named(point: str, where: str, call: Callable[[], T]) -> T:
    """``call()``; a device refusing the point (unknown object, property or register) is an
    error of the point list, naming the point."""
    try:
        return call()
    except DeviceError as exc:
        if exc.reason == "device-error":
            raise PointsError(f"point {point!r} ({where}): the device refuses it: "
                              f"{exc.detail}") from None
        raise


def check_units(points: PointList, read_units: Callable[[str], str]) -> None:
    """Each BACnet point's declared units against the object's own ``units`` property."""
    declared: list[tuple[str, str | None, str]] = [
        (p.name, p.object, p.units) for p in points.zone_temperatures if p.protocol == "bacnet"]
    declared += [(m.name, m.object, m.units) for m in points.meters if m.protocol == "bacnet"]
    declared.append((points.actuator.name, points.actuator.object, points.actuator.units))
    for name, obj, units in declared:
        assert obj is not None
        actual = named(name, obj, partial(read_units, obj))
        if actual != BACNET_UNITS[units]:
            raise PointsError(f"point {name!r} ({obj}): the point list says {units} "
                              f"({BACNET_UNITS[units]}) but the device reports {actual}")


PLAUSIBLE_OUTDOOR_C = (-60.0, 60.0)
# a tick's values: zones, meters, outdoor air, the override (or its error, or a clamp),
# heartbeat and flags
TickValues = tuple[list[Any], list[Any], list[Any], bool | BaseException | Clamped, list[Any]]


def outdoor_air_c(values: list[Any], points: list[OutdoorAir]) -> float | None:
    """The outdoor-air point's reading in °C, or None (no point, or a read that failed or is
    not plausible): then the campus file's profile, as without the point.  A bad outdoor
    reading is not a fault of the building: its control does not depend on it."""
    if not points or isinstance(values[0], BaseException):
        return None
    value = to_si(float(values[0]), points[0].units)
    low, high = PLAUSIBLE_OUTDOOR_C
    return value if math.isfinite(value) and low <= value <= high else None


def has_flags(read_flags: Callable[[], Any]) -> bool:
    """The object answers a read of its status flags."""
    try:
        read_flags()
        return True
    except DeviceError:
        return False


def where(point: Point) -> str:
    return point.object or f"{point.register_kind} register {point.first_register}"


def bacnet_inputs(points: PointList) -> list[str]:
    """The BACnet objects of the zone temperatures and the meters."""
    inputs = [*points.zone_temperatures, *points.meters]
    return [p.object for p in inputs if p.protocol == "bacnet" and p.object is not None]


def flag_fault(flags: Any) -> str | None:
    """BACnet status flags [in-alarm, fault, overridden, out-of-service] → a fault: the
    sensor reports itself faulty, or its value is not the sensor's (overridden at the BMS,
    out of service): stale."""
    if isinstance(flags, BaseException):
        return None  # counted as a failed request already
    bits = [int(b) for b in flags]
    if len(bits) >= 2 and bits[1]:
        return "sensor-fault"
    if any(bits[2:4]):
        return "stale"
    return None


def failure_reason(error: BaseException, log: logging.Logger) -> str:
    if isinstance(error, DeviceError):
        return error.reason
    log.warning("BMS request: %s: %s", type(error).__name__, error)
    return "device-error"


def first_fault(faults: list[str]) -> str | None:
    """The most telling of several faults (a dead device explains a bad value)."""
    if not faults:
        return None
    return min(faults, key=lambda f: FAULT_ORDER.index(f) if f in FAULT_ORDER
               else len(FAULT_ORDER))


def hvac_power_kw(meters: list[Any], points: PointList, base_load_kw: float) -> float:
    """Eq. (1)'s P: the meters' signed sum less the campus file's base load, which eq. (1) has
    no term for (docs/commissioning.md); NaN if a meter failed."""
    if any(isinstance(m, BaseException) for m in meters):
        return math.nan
    return sum(p.sign * to_si(m, p.units) for m, p in zip(meters, points.meters, strict=True)) \
        - base_load_kw


def log_registration(points: PointList, log: logging.Logger) -> None:
    bacnet = points.bacnet
    if bacnet is not None and bacnet.bbmd is not None:
        log.info("registered as a foreign device with BBMD %s (renewed every %g s)",
                 bacnet.bbmd, bacnet.ttl)


def relinquish_commanded(io: BmsConnection, points: PointList, own: OwnWrites,
                         log: logging.Logger, wrote: Callable[[str], bool]) -> None:
    """Null at our priority on what we command (the actuator, a commandable heartbeat) and
    ``wrote`` (an agent that never took the slot, excluded all day, leaves it untouched),
    concurrently; each one relinquished is forgotten from our record."""
    objects = tuple(obj for _, obj in commanded(points) if wrote(obj))
    if not objects:
        return
    priority = points.actuator.priority
    try:
        results = io.call(io.relinquish_all(objects, priority))
    except DeviceError as exc:
        results = [exc] * len(objects)
    for obj, result in zip(objects, results, strict=True):
        if isinstance(result, BaseException):
            log.warning("close: relinquish %s failed (%s)", obj, result)
        else:
            own.forget(obj)
            log.info("closed: relinquished priority %d of %s", priority, obj)


def baseline_kw(row: BuildingParameters, outdoor_c: float | None) -> float | None:
    """The row's HVAC power without DR at the outdoor air last read (eq. (1), at most rated:
    what the campus loop's baseline moves by, edge_agent/core/trajectory.py), whose drift the
    setpoint's feedforward leaves out; None before the first reading."""
    return None if outdoor_c is None else float(row.drawn_without_dr(outdoor_c)[0])


def read_base(io: BmsConnection, actuator: Actuator) -> SetpointBase:
    """What the BMS runs without our slot: its priority array less ours, or the default."""
    obj, bac = actuator.object, io.bac
    slots = io.call(bac.read_priority_array(obj))
    default = io.call(bac.read_float(obj, "relinquish-default"))
    return base_without(slots, actuator.priority, default)


class BmsPlant:
    """The building of ``points`` through its BACnet/IP device and Modbus TCP meter."""

    def __init__(self, points: PointList, building: BuildingConfig, ambient: AmbientProfile,
                 logger: logging.Logger | None = None, start_wait_s: float = 10.0,
                 writes_file: Path | None = None) -> None:
        """``writes_file``: where the agent records what it writes at its priority (an
        exclusive slot: :mod:`edge_agent.bms.own_writes`); None: no record, so any value at
        our priority at start is another writer's."""
        self.points = points
        self.ambient = ambient
        self.base_load = BaseLoad.of_building(building, ambient.calendar)  # lights, plugs, fans
        self.row = BuildingParameters.from_config([building])  # baseline_kw's
        self.outdoor_c: float | None = None  # the last reading's outdoor air
        self.log = logger or logging.getLogger(f"edge_agent.bms.{points.building}")
        self.actuator = points.actuator
        self.weights = points.weights()
        self.io = BmsConnection(points)
        self.own = OwnWrites(writes_file, "none" if points.bacnet is None else
                             f"{points.bacnet.address}#{points.bacnet.device_instance}")
        self.timeout_s = self.io.timeout_s
        self.local = LocalLoop(points.actuator, building.max_power_kw,
                               proportional_band_sensitivity(building.max_power_kw,
                                                             building.comfort_tolerance))
        self.controlled_power = self.local.controlled_power  # the Plant's: P_ref in cascade
        self.heartbeat = 0
        self.flagged: list[str] = []  # BACnet inputs whose status flags are read every tick
        self.reads: TickReads | None = None  # a tick's BACnet reads (bms_reads.py)
        self.clamps = ClampWatch(points.actuator, (points.actuator.resolution_in_units() or 0.0)
                                 + 1e-6, self.log)
        self.written: float | None = None  # our value in the actuator's slot, as written
        self.setpoint = OffsetSetpoint(points.actuator, self.log) \
            if points.actuator.kind == "setpoint-offset" else None
        self.last_power_kw: float | None = None
        self.write_fault: str | None = None
        self.released_pending = False  # a relinquish that failed, retried on the next release
        self.claimed = False  # our priority is ours on both objects (checked at start)
        # the commanded objects this run wrote, or tried to: only those are relinquished at
        # close, so that an agent that never took the slot (excluded all day:
        # edge_agent/core/participation.py) leaves it untouched even as it exits
        self.touched: set[str] = set()
        self.closed = False
        try:
            self._start(start_wait_s)
        except BaseException:
            self.close()
            raise

    def _call(self, coroutine: Coroutine[Any, Any, Any]) -> Any:
        return self.io.call(coroutine)

    def _bac(self) -> BacnetClient:
        return self.io.bac

    # --- start ---------------------------------------------------------------------------
    def _start(self, wait_s: float) -> None:
        deadline = time.monotonic() + wait_s
        while True:
            try:
                self._call(self.io.open())
                check_units(self.points, lambda obj: self._call(self._bac().read_units(obj)))
                for p in [*self.points.zone_temperatures, *self.points.meters,
                          *self.points.outdoor]:
                    named(p.name, where(p), partial(self._call, self.io.read_point(p)))
                break
            except DeviceError as exc:
                if time.monotonic() >= deadline:
                    raise RuntimeError(f"{self.points.building}: the BMS does not answer "
                                       f"({exc})") from None
                time.sleep(0.2)
        log_registration(self.points, self.log)
        self.flagged = [o for o in bacnet_inputs(self.points)
                        if has_flags(partial(self._call, self._bac().read(o, "status-flags")))]
        # the outdoor air is read with the inputs; its flags are not the building's faults
        outdoor = [p.object for p in self.points.outdoor if p.protocol == "bacnet" and p.object]
        self.reads = TickReads(self.points, [*bacnet_inputs(self.points), *outdoor],
                               self.flagged)
        refused = self.reads.probe(self._bac(), self._call)
        if refused is not None:
            self.log.info("no ReadPropertyMultiple (%s): one request per property", refused)
        beat = self.points.heartbeat  # the device has it, then: has it a priority array?
        named(beat.name, beat.object, partial(self._call, self._bac().read(beat.object,
                                                                           "present-value")))
        check_heartbeat(beat,
                        lambda obj: self._call(self._bac().read_priority_array(obj)))
        for name, obj in commanded(self.points):
            slots = named(name, obj, partial(self._call, self._bac().read_priority_array(obj)))
            if claim(self.points, name, obj, slots, self.own):
                self.log.warning("%s (%s): our write of %g at priority %d is left from a "
                                 "previous run: relinquished", name, obj,
                                 slots[self.actuator.priority - 1], self.actuator.priority)
                self._call(self._bac().relinquish(obj, self.actuator.priority))
                self.own.forget(obj)
        self.claimed = True

    def _beat_value(self) -> float:
        """The counter, or (a binary heartbeat) its parity: the value toggles every tick."""
        return float(self.heartbeat % 2) if self.points.heartbeat.toggles else \
            float(self.heartbeat)

    # --- Plant ---------------------------------------------------------------------------
    async def _read_all(self) -> TickValues:
        """Zones, meters, whether an operator overrides us (from the priority array, or from
        our write masked when it was not read); the heartbeat and status flags."""
        bac, reads = self._bac(), self.reads
        assert reads is not None
        self.heartbeat = (self.heartbeat + 1) % HEARTBEAT_WRAP
        heartbeat = self.points.heartbeat
        self.touched.add(heartbeat.object)
        beat = bac.write(heartbeat.object, self._beat_value(),
                         self.actuator.priority if heartbeat.priority_array else None)
        zones, meters = len(self.points.zone_temperatures), len(self.points.meters)
        inputs = [*self.points.zone_temperatures, *self.points.meters, *self.points.outdoor]
        modbus = [self.io.read_point(p) for p in inputs if p.protocol == "modbus"]
        gathered: list[Any] = list(await asyncio.gather(
            reads.run(bac, self.local.engaged), *modbus, beat, return_exceptions=True))
        bacnet, answers = gathered[0], gathered[1:]
        if isinstance(bacnet, BaseException):  # not expected: each read carries its own
            raise bacnet
        if not isinstance(answers[-1], BaseException):
            self.own.record(self.points.heartbeat.object, self._beat_value())
        values = iter(answers[:len(modbus)])
        read = [next(values) if p.protocol == "modbus" else
                point_value(bacnet[(p.object or "", "present-value")], p) for p in inputs]
        flags = [bacnet[(o, "status-flags")] for o in self.flagged]
        return read[:zones], read[zones:zones + meters], read[zones + meters:], \
            await judge_override(bac, reads, bacnet, self.written), [answers[-1], *flags]

    def read(self, campus_time_s: float) -> Measurement:
        """One bounded round, all requests at once: the heartbeat write, the zones (weighted
        mean, °C), the meter (less the base load, kW), the actuator (:mod:`~.reads`) and the
        status flags (fault → ``sensor-fault``; out of service or overridden → ``stale``);
        any failure, non-finite value or override is ``Measurement.fault``."""
        ambient = float(self.ambient(campus_time_s))
        try:
            zones, meters, outdoor, override, others = self._call(self._read_all())
        except DeviceError as exc:
            return Measurement(math.nan, math.nan, ambient, fault=exc.reason)
        measured = outdoor_air_c(outdoor, self.points.outdoor)
        faults = [failure_reason(r, self.log) for r in (*zones, *meters, override, *others)
                  if isinstance(r, BaseException)]
        faults += [f for f in map(flag_fault, others[1:]) if f is not None]
        temperature = math.nan
        if not any(isinstance(z, BaseException) for z in zones):
            temperature = sum(w * to_si(z, p.units) for w, z, p in
                              zip(self.weights, zones, self.points.zone_temperatures,
                                  strict=True))
        outdoor_c = self.outdoor_c = ambient if measured is None else measured
        power_kw = hvac_power_kw(meters, self.points, self.base_load(campus_time_s, outdoor_c))
        if not (math.isfinite(temperature) and math.isfinite(power_kw)) and not faults:
            faults.append("bad-value")
        if math.isfinite(power_kw):
            self.last_power_kw = power_kw
        if isinstance(override, Clamped) and self.written is not None:
            self.written = self.clamps.apply(override, self.written, campus_time_s, self.local,
                                             self.setpoint, self.own)
        elif override is True:
            faults.append("override")
        if self.write_fault is not None:
            faults.append(self.write_fault)
        return Measurement(temperature, power_kw, outdoor_c, fault=first_fault(faults),
                           ambient_measured=measured is not None)

    def command_ramp(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float,
                     accepted_kw: float | None = None, held: bool = False) -> None:
        """The local loop's value for ``ramp_kw_per_s``, written at our priority only.

        ``accepted_kw``: the meter as the agent's reading guard accepted it (else this
        plant's own last reading); ``held``: the guard holds an older reading, so the loop
        holds its output (the reference still follows the ramp)."""
        power_kw = accepted_kw if accepted_kw is not None else self.last_power_kw
        if power_kw is None:
            return  # no meter reading yet: nothing to follow from
        try:
            if not self.local.engaged:
                if held or not self._engage(power_kw, campus_time_s):
                    return
            elif held:
                self.local.reference.advance(ramp_kw_per_s, step_s)
                return
            if self.setpoint is not None and self.setpoint.due(campus_time_s):
                self.setpoint.rebase(read_base(self.io, self.actuator), campus_time_s)
            self.clamps.retest(campus_time_s, self.local)
            output = self.local.update(power_kw, ramp_kw_per_s, step_s,
                                       baseline_kw(self.row, self.outdoor_c))
            value = output if self.setpoint is None else self.setpoint.value(output, step_s)
            if value is None:
                self.write_fault = "bad-value"
                return
            self.touched.add(self.actuator.object)
            self._call(self._bac().write(self.actuator.object, value, self.actuator.priority))
            self.own.record(self.actuator.object, value)
            self.written = value
            self.write_fault = None
        except DeviceError as exc:
            self.write_fault = exc.reason
            self.log.warning("%s: write failed (%s)", self.actuator.name, exc)

    def _engage(self, power_kw: float, campus_time_s: float) -> bool:
        """Take the actuator: P_ref := meter; offsets are from what the BMS runs without our
        slot (:mod:`edge_agent.bms.setpoint_base`).  False, with a ``bad-value`` fault, if
        that is no setpoint."""
        if self.setpoint is not None and not self.setpoint.engage(
                read_base(self.io, self.actuator), campus_time_s):
            self.write_fault = "bad-value"
            return False
        # a demand limit starts at the fleet's present draw (100·P/rated): binding from the
        # first write without moving the power; the BMS's own limit is usually 100 % (idle)
        self.local.engage(power_kw, baseline_kw=baseline_kw(self.row, self.outdoor_c))
        base = None if self.setpoint is None else self.setpoint.base
        self.log.info("%s: following, P_ref seeded at %.1f kW%s", self.actuator.name, power_kw,
                      "" if base is None else f", setpoint base {base.value:g} ({base.source})")
        return True

    def release(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float) -> None:
        if not (self.local.engaged or self.released_pending or self.write_fault):
            return
        self.local.release()
        self.written = None
        self.clamps.reset()
        if self.setpoint is not None:
            self.setpoint.release()
        try:
            self._call(self._bac().relinquish(self.actuator.object, self.actuator.priority))
            self.own.forget(self.actuator.object)
            self.released_pending = False
            self.write_fault = None
            self.log.warning("%s: relinquished priority %d, the BMS has it back",
                             self.actuator.name, self.actuator.priority)
        except DeviceError as exc:
            self.released_pending = True
            self.log.warning("%s: relinquish failed (%s), retrying", self.actuator.name, exc)

    def true_temperature(self) -> float | None:
        return None

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.io.bacnet is not None and self.claimed:  # else another writer's: left alone
            relinquish_commanded(self.io, self.points, self.own, self.log,
                                 lambda obj: obj in self.touched or self.released_pending)
        try:
            self.io.close()
        except DeviceError as exc:
            self.log.warning("close: %s", exc)
