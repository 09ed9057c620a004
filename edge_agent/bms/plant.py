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
from typing import Any, TypeVar

from edge_agent.bms.actuation import LocalLoop, proportional_band_sensitivity
from edge_agent.bms.bacnet_client import BacnetClient
from edge_agent.bms.connection import BmsConnection
from edge_agent.bms.device_io import DeviceError
from edge_agent.bms.points import BACNET_UNITS, Point, PointList, PointsError, from_si, to_si
from edge_agent.bms.reads import TickReads, point_value
from edge_agent.bms.setpoint_base import (
    BASE_REREAD_S,
    SetpointBase,
    base_without,
    implausible_setpoint,
    slew,
)
from edge_agent.config.campus import BuildingConfig
from edge_agent.core.thermal import AmbientProfile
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
    meter = points.power_meter
    if meter.protocol == "bacnet":
        declared.append((meter.name, meter.object, meter.units))
    declared.append((points.actuator.name, points.actuator.object, points.actuator.units))
    for name, obj, units in declared:
        assert obj is not None
        actual = named(name, obj, partial(read_units, obj))
        if actual != BACNET_UNITS[units]:
            raise PointsError(f"point {name!r} ({obj}): the point list says {units} "
                              f"({BACNET_UNITS[units]}) but the device reports {actual}")


def where(point: Point) -> str:
    return point.object or f"{point.register_kind} register {point.first_register}"


def bacnet_inputs(points: PointList) -> list[str]:
    """The BACnet objects of the zone temperatures and the meter."""
    inputs = [*points.zone_temperatures, points.power_meter]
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


class BmsPlant:
    """The building of ``points`` through its BACnet/IP device and Modbus TCP meter."""

    def __init__(self, points: PointList, building: BuildingConfig, ambient: AmbientProfile,
                 logger: logging.Logger | None = None, start_wait_s: float = 10.0) -> None:
        self.points = points
        self.ambient = ambient
        self.log = logger or logging.getLogger(f"edge_agent.bms.{points.building}")
        self.actuator = points.actuator
        self.weights = points.weights()
        self.io = BmsConnection(points)
        self.timeout_s = self.io.timeout_s
        self.local = LocalLoop(points.actuator, building.max_power_kw,
                               proportional_band_sensitivity(building.max_power_kw,
                                                             building.comfort_tolerance))
        self.heartbeat = 0
        self.flagged: list[str] = []  # BACnet inputs whose status flags are read every tick
        self.reads: TickReads | None = None  # a tick's BACnet reads (bms_reads.py)
        self.written: float | None = None  # our value in the actuator's slot, as written
        self.written_c: float | None = None  # the same in °C: the slew starts from it
        self.base: SetpointBase | None = None  # what the BMS runs without our slot
        self.base_setpoint_c: float | None = None
        self.base_read_at: float | None = None  # campus time of the last read of the base
        self.refused: str | None = None  # why the last value was not written (logged once)
        self.last_power_kw: float | None = None
        self.write_fault: str | None = None
        self.released_pending = False  # a relinquish that failed, retried on the next release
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
                for p in [*self.points.zone_temperatures, self.points.power_meter]:
                    named(p.name, where(p), partial(self._call, self.io.read_point(p)))
                break
            except DeviceError as exc:
                if time.monotonic() >= deadline:
                    raise RuntimeError(f"{self.points.building}: the BMS does not answer "
                                       f"({exc})") from None
                time.sleep(0.2)
        self.flagged = [o for o in bacnet_inputs(self.points) if self._has_flags(o)]
        self.reads = TickReads(self.points, bacnet_inputs(self.points), self.flagged)
        refused = self.reads.probe(self._bac(), self._call)
        if refused is not None:
            self.log.info("no ReadPropertyMultiple (%s): one request per property", refused)
        obj, priority = self.actuator.object, self.actuator.priority
        for name, o in ((self.points.heartbeat.name, self.points.heartbeat.object),
                        (self.actuator.name, obj)):
            slots = named(name, o, partial(self._call, self._bac().read_priority_array(o)))
        stale = slots[priority - 1]
        if stale is not None:
            self.log.warning("%s (%s): a write of %g at our priority %d is left from a "
                             "previous run: relinquished", self.actuator.name, obj, stale,
                             priority)
            self._call(self._bac().relinquish(obj, priority))

    # --- Plant ---------------------------------------------------------------------------
    async def _read_all(self) -> tuple[list[Any], Any, bool | BaseException, list[Any]]:
        """Zones, meter, whether an operator overrides us (from the priority array, or from
        our write masked when it was not read); the heartbeat and status flags."""
        bac, reads = self._bac(), self.reads
        assert reads is not None
        self.heartbeat = (self.heartbeat + 1) % HEARTBEAT_WRAP
        beat = bac.write(self.points.heartbeat.object, float(self.heartbeat),
                         self.actuator.priority)
        inputs = [*self.points.zone_temperatures, self.points.power_meter]
        modbus = [self.io.read_point(p) for p in inputs if p.protocol == "modbus"]
        gathered: list[Any] = list(await asyncio.gather(
            reads.run(bac, self.local.engaged), *modbus, beat, return_exceptions=True))
        bacnet, answers = gathered[0], gathered[1:]
        if isinstance(bacnet, BaseException):  # not expected: each read carries its own
            raise bacnet
        values = iter(answers[:len(modbus)])
        read = [next(values) if p.protocol == "modbus" else
                point_value(bacnet[(p.object or "", "present-value")], p) for p in inputs]
        slots = reads.slots(bacnet)
        override: bool | BaseException = slots if isinstance(slots, BaseException) else \
            reads.masked(bacnet, self.written) if slots is None else self._overridden(slots)
        flags = [bacnet[(o, "status-flags")] for o in self.flagged]
        return read[:-1], read[-1], override, [answers[-1], *flags]

    def read(self, campus_time_s: float) -> Measurement:
        """One bounded round, all requests at once: the heartbeat write, the zones (weighted
        mean, °C), the meter (kW), the actuator (which properties: :mod:`edge_agent.bms.reads`)
        and the status flags (fault → ``sensor-fault``; out of service or overridden →
        ``stale``); any failure, non-finite value or override is ``Measurement.fault``."""
        ambient = float(self.ambient(campus_time_s))
        try:
            zones, power, override, others = self._call(self._read_all())
        except DeviceError as exc:
            return Measurement(math.nan, math.nan, ambient, fault=exc.reason)
        faults = [failure_reason(r, self.log) for r in (*zones, power, override, *others)
                  if isinstance(r, BaseException)]
        faults += [f for f in map(flag_fault, others[1:]) if f is not None]
        temperature = math.nan
        if not any(isinstance(z, BaseException) for z in zones):
            temperature = sum(w * to_si(z, p.units) for w, z, p in
                              zip(self.weights, zones, self.points.zone_temperatures,
                                  strict=True))
        power_kw = math.nan if isinstance(power, BaseException) else \
            to_si(power, self.points.power_meter.units)
        if not (math.isfinite(temperature) and math.isfinite(power_kw)) and not faults:
            faults.append("bad-value")
        if math.isfinite(power_kw):
            self.last_power_kw = power_kw
        if override is True:
            faults.append("override")
        if self.write_fault is not None:
            faults.append(self.write_fault)
        return Measurement(temperature, power_kw, ambient, fault=first_fault(faults))

    def _has_flags(self, obj: str) -> bool:
        try:
            self._call(self._bac().read(obj, "status-flags"))
            return True
        except DeviceError:
            return False

    def _overridden(self, slots: list[float | None]) -> bool:
        """A non-null slot at a higher priority (a lower number) than ours."""
        return any(v is not None for v in slots[:self.actuator.priority - 1])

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
            self._follow_base(campus_time_s)
            output = self.local.update(power_kw, ramp_kw_per_s, step_s)
            value = self._setpoint(output, step_s) if self.actuator.kind == "setpoint-offset" \
                else output
            if value is None:
                return
            self._call(self._bac().write(self.actuator.object, value, self.actuator.priority))
            self.written = value
            self.write_fault = None
        except DeviceError as exc:
            self.write_fault = exc.reason
            self.log.warning("%s: write failed (%s)", self.actuator.name, exc)

    def _setpoint(self, offset_c: float, step_s: float) -> float | None:
        """Base + offset, slewed at ``max_rate`` from the last write, in the point's units;
        None (and a ``bad-value`` fault) if it is no setpoint to write."""
        assert self.base_setpoint_c is not None and self.written_c is not None
        assert self.actuator.max_rate is not None
        value_c = slew(self.base_setpoint_c + offset_c, self.written_c,
                       self.actuator.max_rate * step_s)
        problem = implausible_setpoint(value_c)
        if problem is not None:
            self._refuse(f"the setpoint {problem}: not written")
            return None
        self.written_c = value_c
        return from_si(value_c, self.actuator.units)

    def _refuse(self, why: str) -> None:
        if why != self.refused:
            self.log.error("%s (%s): %s", self.actuator.name, self.actuator.object, why)
        self.refused = why
        self.write_fault = "bad-value"

    def _read_base(self, campus_time_s: float) -> SetpointBase:
        obj, bac = self.actuator.object, self._bac()
        slots = self._call(bac.read_priority_array(obj))
        default = self._call(bac.read_float(obj, "relinquish-default"))
        self.base_read_at = campus_time_s
        return base_without(slots, self.actuator.priority, default)

    def _follow_base(self, campus_time_s: float) -> None:
        """Re-read the base on a schedule: a schedule that changes under our slot moves it."""
        if self.actuator.kind != "setpoint-offset" or self.base_read_at is None or \
                campus_time_s - self.base_read_at < BASE_REREAD_S:
            return
        base = self._read_base(campus_time_s)
        base_c = to_si(base.value, self.actuator.units)
        if base != self.base and implausible_setpoint(base_c) is None:
            self.log.warning("%s: the setpoint under our priority is now %g (%s), was %s: "
                             "offsets from it", self.actuator.name, base.value, base.source,
                             "?" if self.base is None else f"{self.base.value:g} "
                             f"({self.base.source})")
            self.base, self.base_setpoint_c = base, base_c

    def _engage(self, power_kw: float, campus_time_s: float) -> bool:
        """Take the actuator: P_ref := meter; offsets are from what the BMS runs without our
        slot, and the first write is that value (slewed from there).  False, with a
        ``bad-value`` fault, if that base is no setpoint (a relinquish default of 0 °C)."""
        if self.actuator.kind == "setpoint-offset":
            base = self._read_base(campus_time_s)
            base_c = to_si(base.value, self.actuator.units)
            problem = implausible_setpoint(base_c)
            if problem is not None:
                self._refuse(f"the setpoint in effect without our priority ({base.source}) is "
                             f"{base.value:g} {self.actuator.units}: {problem}; nothing written")
                return False
            self.base, self.base_setpoint_c, self.written_c = base, base_c, base_c
        # a demand limit starts at the fleet's present draw (100·P/rated): binding from the
        # first write without moving the power; the BMS's own limit is usually 100 % (idle)
        self.local.engage(power_kw)
        self.refused = None
        self.log.info("%s: following, P_ref seeded at %.1f kW%s", self.actuator.name, power_kw,
                      "" if self.base is None else
                      f", setpoint base {self.base.value:g} ({self.base.source})")
        return True

    def release(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float) -> None:
        if not (self.local.engaged or self.released_pending or self.write_fault):
            return
        self.local.release()
        self.written = self.written_c = None
        try:
            self._call(self._bac().relinquish(self.actuator.object, self.actuator.priority))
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
        if self.io.bacnet is not None:
            objects = (self.actuator.object, self.points.heartbeat.object)
            try:
                results = self._call(self.io.relinquish_all(objects, self.actuator.priority))
            except DeviceError as exc:
                results = [exc] * len(objects)
            for obj, result in zip(objects, results, strict=True):
                if isinstance(result, BaseException):
                    self.log.warning("close: relinquish %s failed (%s)", obj, result)
                else:
                    self.log.info("closed: relinquished priority %d of %s",
                                  self.actuator.priority, obj)
        try:
            self.io.close()
        except DeviceError as exc:
            self.log.warning("close: %s", exc)
