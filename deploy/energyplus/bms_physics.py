"""The EnergyPlus building of ``virtual-bms --physics energyplus``, paced to the campus clock.

The virtual BMS scans its BACnet objects every 50 ms; this class is what a scan reads and
drives.  EnergyPlus runs in its worker thread (``runner.PrototypeRun``), blocked at every zone
timestep until the campus clock reaches it; a scan reads the newest :class:`Sample` (a sample
and hold of one minute of campus time) and hands the effective setpoint to the next step.

The BACnet setpoint is one building-wide value: its relinquish default is the building's own
scheduled cooling setpoint (the floor-area-weighted mean of its conditioned zones, updated as
the schedule moves).  While a priority slot is written, the effective value is applied to
EnergyPlus as an *offset*, ``effective − own mean``, on each zone's own setpoint: the zones of
a prototype run different setpoints (a data centre, a stair, a guest room), and an offset
moves all of them by what the agent asked for without flattening them onto one value; the
floor-area-weighted mean of what EnergyPlus then runs is the effective value.  With every slot
empty the actuators are reset: the building runs its own schedule untouched.
"""

from __future__ import annotations

import datetime as dt
import logging
import tempfile
import time
from pathlib import Path
from typing import Any

from deploy.energyplus import catalogue
from deploy.energyplus.model_file import RunDays
from deploy.energyplus.runner import (
    NO_COMMAND,
    Command,
    EnergyPlusError,
    PrototypeRun,
    RunConfig,
    Sample,
    standard_offset_s,
)
from edge_agent.clock.calendar import CampusCalendar
from edge_agent.clock.campus_clock import CampusClock

log = logging.getLogger("virtual-bms")
CATCH_UP_SLACK_S = 120.0  # campus s: a sample this close to the campus clock is "caught up"


class EnergyPlusPhysics:
    """A prototype run paced to ``clock``; ``wait_caught_up`` before serving."""

    def __init__(self, config: RunConfig, run_dir: Path, clock: CampusClock) -> None:
        self.config = config
        self.clock = clock
        self.run = PrototypeRun(config, run_dir, clock=clock)
        first = config.days.first
        self.start_s = dt.datetime(first.year, first.month, first.day, tzinfo=dt.UTC
                                   ).timestamp() - _standard_offset(config, first)
        self.end_s = self.start_s + config.days.days * 86400.0
        now = clock.campus_time()
        if not self.start_s - 3600.0 <= now < self.end_s:
            raise ValueError(
                f"the campus clock reads {_utc(now)}, outside the simulated days "
                f"{_utc(self.start_s)} … {_utc(self.end_s)} (--date, --days)")

    def start(self) -> None:
        self.run.start()

    def wait_caught_up(self, timeout_s: float) -> Sample:
        """Block until EnergyPlus has simulated up to the campus clock (sizing, warm-up and the
        hours since the simulated day's midnight first); EnergyPlusError if it failed."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self._raise_if_failed()
            sample = self.run.latest
            now = self.clock.campus_time()
            if sample is not None and sample.time_s >= now - CATCH_UP_SLACK_S:
                return sample
            time.sleep(0.05)
        raise EnergyPlusError(f"{self.config.model}: EnergyPlus did not reach the campus clock "
                              f"within {timeout_s:.0f} s (see {self.run.run_dir})")

    def _raise_if_failed(self) -> None:
        if self.run.error is not None:
            raise self.run.error
        if self.run.finished.is_set():
            raise EnergyPlusError(f"{self.config.model}: the simulated period ended at "
                                  f"{_utc(self.end_s)} (--date, --days)")

    def scan(self, effective_c: float, commanded: bool) -> Sample:
        """The newest sample; ``effective_c`` for the next zone timestep if ``commanded`` (a
        priority slot is written), else the building's own schedule."""
        self._raise_if_failed()
        sample = self.run.latest
        assert sample is not None, "wait_caught_up first"
        self.run.command(Command.offset(effective_c - sample.own_setpoint_c) if commanded
                         else NO_COMMAND)
        return sample

    def close(self) -> None:
        self.run.stop()
        # EnergyPlus winds down at its next step; a BMS stops promptly (a supervisor's grace
        # is seconds) and the worker thread is a daemon
        self.run.finished.wait(2.0)


def _standard_offset(config: RunConfig, day: dt.date) -> float:
    return standard_offset_s(config.zone, day)


def _utc(t: float) -> str:
    return dt.datetime.fromtimestamp(t, dt.UTC).strftime("%Y-%m-%d %H:%M UTC")


class EnergyPlusBms:
    """:class:`EnergyPlusPhysics` as the virtual BMS's ``BuildingPhysics``."""

    def __init__(self, physics: EnergyPlusPhysics, ready_timeout_s: float) -> None:
        self.physics = physics
        self.clock = physics.clock
        self.ready_timeout_s = ready_timeout_s
        self.sample: Sample | None = None

    def prepare(self) -> None:
        """Start EnergyPlus and wait until it has caught up with the campus clock."""
        config = self.physics.config
        log.info("EnergyPlus %s in %s from %s: sizing, warming up and catching up with the "
                 "campus clock (%s) …", config.model, config.weather, config.days.first,
                 _utc(self.clock.campus_time()))
        started = time.monotonic()
        self.physics.start()
        self.sample = self.physics.wait_caught_up(self.ready_timeout_s)
        log.info("EnergyPlus %s caught up at %s after %.1f s wall", config.model,
                 _utc(self.sample.time_s), time.monotonic() - started)

    def _now(self) -> Sample:
        if self.sample is None:
            raise EnergyPlusError("the EnergyPlus building is not prepared")
        return self.sample

    @property
    def own_setpoint_c(self) -> float:
        return self._now().own_setpoint_c

    @property
    def temperature_c(self) -> float:
        return self._now().zone_temperature_c

    @property
    def power_kw(self) -> float:
        return self._now().facility_power_kw

    @property
    def outdoor_air_c(self) -> float:
        return self._now().outdoor_air_c

    def advance(self, wall: float, effective_c: float, commanded: bool) -> None:
        self.sample = self.physics.scan(effective_c, commanded)

    def describe(self) -> str:
        run = self.physics.run
        return (f"EnergyPlus {self.physics.config.model} in {self.physics.config.weather}, "
                f"{len(run.zone_names)} conditioned zones, {sum(run.floor_areas_m2):.0f} m2, "
                f"from {self.physics.config.days.first} ({self.physics.config.zone}); files in "
                f"{run.run_dir}")

    def lag_s(self) -> float:
        """Campus seconds the newest sample is behind the campus clock (< 60 s when EnergyPlus
        keeps up: it holds each one-minute sample until the next step)."""
        return self.clock.campus_time() - self._now().time_s

    def close(self) -> None:
        if self.sample is not None:
            log.info("EnergyPlus %s: newest sample %s, %.0f campus s behind the campus clock",
                     self.physics.config.model, _utc(self.sample.time_s), self.lag_s())
        self.physics.close()


def physics_of_args(args: Any) -> EnergyPlusBms:
    """The ``--physics energyplus`` building of the virtual BMS's arguments (never the campus
    file: the time zone is the weather site's unless ``--time-zone``)."""
    config = RunConfig(str(args.model), str(args.weather), RunDays(dt.date(2000, 1, 1)),
                       args.time_zone)
    catalogue.prototype(config.model)
    catalogue.weather(config.weather)
    clock = CampusClock.from_args(args.epoch, args.start, args.time_scale,
                                  CampusCalendar(config.zone))
    first = args.date or CampusCalendar(config.zone).day_of(clock.origin_s if not
                                                             clock.real_time else time.time())
    config = RunConfig(config.model, config.weather, RunDays(first, int(args.days)),
                       args.time_zone)
    run_dir = args.run_dir or Path(tempfile.mkdtemp(prefix=f"virtual-bms-{args.building}-"))
    return EnergyPlusBms(EnergyPlusPhysics(config, run_dir, clock), float(args.ready_timeout))
