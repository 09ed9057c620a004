"""One EnergyPlus prototype run in a worker thread, through the EnergyPlus runtime API.

    run = PrototypeRun(RunConfig("office_medium", "denver", RunDays(date(2026, 7, 15))),
                       run_dir, on_sample=samples.append)
    run.start(); run.command(Command.offset(1.0)); run.join()

EnergyPlus calls :meth:`PrototypeRun._hook` at the beginning of every zone timestep of the
weather-file run period, after its heat-balance initialisation (``callback_begin_zone_timestep_
after_init_heat_balance``).  The hook of the step [t0, t0 + Δt]

1. in paced mode, blocks until the campus clock reaches t0 (``CampusClock.sleep_until``): the
   building never runs ahead of the campus; a past instant does not block, so a run started
   late catches up as fast as EnergyPlus goes;
2. reads the state at t0 into a :class:`Sample`: each conditioned zone's air temperature and
   own scheduled cooling setpoint ("Schedule Value" of its thermostat's cooling schedule,
   never the actuated value), the facility's purchased electricity over the step before t0
   ("Facility Total Purchased Electricity Energy", key WHOLE BUILDING, J → kW), outdoor
   dry-bulb; building values are floor-area-weighted means of the conditioned zones;
3. applies the command for the step: none (the actuators are reset: the building's own
   schedule), an absolute cooling setpoint for every zone, or an offset added to each zone's
   own setpoint (actuator "Zone Temperature Control" / "Cooling Setpoint").

Time: EnergyPlus runs in local *standard* time (its clock never shifts; daylight saving only
shifts the schedules, ``model_file.py``).  An instant is mapped to UTC with the time zone's
standard offset at that date.

Floor areas come from EnergyPlus's internal variables (Zone Floor Area × Zone Multiplier ×
Zone List Multiplier), read once when the API data is ready.
"""

from __future__ import annotations

import datetime as dt
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from zoneinfo import ZoneInfo

from deploy.energyplus import catalogue, model_file
from deploy.energyplus.model_file import RunDays
from edge_agent.clock.campus_clock import CampusClock

RUN_PERIOD_WEATHER = 3  # EnergyPlus KindOfSim::RunPeriodWeather
POWER_VARIABLE = ("Facility Total Purchased Electricity Energy", "WHOLE BUILDING")
OUTDOOR_VARIABLE = ("Site Outdoor Air Drybulb Temperature", "ENVIRONMENT")
ZONE_VARIABLE = "Zone Air Temperature"
SCHEDULE_VARIABLE = "Schedule Value"
# a BMS keeps a dual-setpoint zone's deadband: a commanded cooling setpoint never goes below its
# heating setpoint plus this (EnergyPlus stops the run on a cooling setpoint below the heating
# one: a hotel zone at 20.6 °C against 21.1 °C, commanded −3 K by a controller, 2026-12-24)
MIN_DEADBAND_C = 1.0
ACTUATOR = ("Zone Temperature Control", "Cooling Setpoint")

_API: Any = None
_API_LOCK = threading.Lock()


def energyplus_api() -> Any:
    """The process's one ``EnergyPlusAPI`` (loading the library takes a while)."""
    global _API
    with _API_LOCK:
        if _API is None:
            # lazy import: loading the EnergyPlus library takes a while and needs the extra
            from pyenergyplus.api import EnergyPlusAPI

            _API = EnergyPlusAPI()
        return _API


class EnergyPlusError(RuntimeError):
    """EnergyPlus failed: what, and where its error file is."""


@dataclass(frozen=True)
class RunConfig:
    model: str  # catalogue short names
    weather: str
    days: RunDays
    time_zone: str | None = None  # default: the weather site's

    @property
    def zone(self) -> str:
        return self.time_zone or catalogue.weather(self.weather).time_zone


@dataclass(frozen=True)
class Command:
    """What the hook applies: nothing (the building's own schedule), an absolute cooling
    setpoint [°C] for every conditioned zone, or an offset [K] on each zone's own."""

    absolute_c: float | None = None
    offset_k: float | None = None

    def __post_init__(self) -> None:
        values = [v for v in (self.absolute_c, self.offset_k) if v is not None]
        if len(values) > 1:
            raise ValueError("a command is absolute or an offset, not both")
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"a command must be finite: {self}")

    @classmethod
    def offset(cls, kelvin: float) -> Command:
        return cls(offset_k=kelvin)

    @classmethod
    def absolute(cls, celsius: float) -> Command:
        return cls(absolute_c=celsius)

    @property
    def none(self) -> bool:
        return self.absolute_c is None and self.offset_k is None

    def zone_setpoint(self, own_c: float) -> float | None:
        if self.absolute_c is not None:
            return self.absolute_c
        if self.offset_k is not None:
            return own_c + self.offset_k
        return None


NO_COMMAND = Command()


@dataclass(frozen=True)
class Sample:
    """The building at one instant (UTC s): the start of a zone timestep."""

    time_s: float
    zone_temperature_c: float  # floor-area-weighted mean of the conditioned zones
    cooling_setpoint_c: float  # effective (commanded, else own), weighted mean
    own_setpoint_c: float  # the building's own scheduled cooling setpoint, weighted mean
    facility_power_kw: float  # mean over the zone timestep before time_s
    outdoor_air_c: float
    zone_temperatures_c: tuple[float, ...] = field(repr=False)
    own_setpoints_c: tuple[float, ...] = field(repr=False)


@dataclass
class _Handles:
    zones: list[int]
    schedules: list[int]
    actuators: list[int]
    power: int
    outdoor: int
    weights: list[float]
    heating: list[int | None]  # each zone's heating-setpoint schedule (None: cooling only)


def deadband_kept(target: float | None, floor: float | None) -> float | None:
    """A commanded cooling setpoint, never below ``floor`` (heating + MIN_DEADBAND_C)."""
    if target is None or floor is None:
        return target
    return max(target, floor)


def weighted_mean(values: list[float], weights: list[float]) -> float:
    return sum(v * w for v, w in zip(values, weights, strict=True)) / sum(weights)


def standard_offset_s(time_zone: str, day: dt.date) -> float:
    """The zone's standard (winter) UTC offset on ``day`` [s]."""
    noon = dt.datetime(day.year, day.month, day.day, 12, tzinfo=ZoneInfo(time_zone))
    offset, dst = noon.utcoffset(), noon.dst()
    assert offset is not None and dst is not None
    return (offset - dst).total_seconds()


class PrototypeRun:
    """EnergyPlus on one prototype, in a worker thread; ``on_sample`` is called from it."""

    def __init__(self, config: RunConfig, run_dir: Path,
                 on_sample: Callable[[Sample], None] | None = None,
                 clock: CampusClock | None = None) -> None:
        self.config = config
        self.run_dir = run_dir
        self.on_sample = on_sample
        self.clock = clock  # None: free-running
        self.thermostats = catalogue.thermostats(
            catalogue.model_path(config.model).read_text(errors="replace"))
        self.zone_names = [t.zone for t in self.thermostats]
        self.floor_areas_m2: list[float] = []
        self.latest: Sample | None = None
        self.error: BaseException | None = None
        self.finished = threading.Event()
        self._command = NO_COMMAND
        self._overriding = False
        self._stop = threading.Event()
        self._handles: _Handles | None = None
        self._thread: threading.Thread | None = None
        self._state: Any = None
        self._offset_cache: dict[dt.date, float] = {}

    # --- control from other threads -------------------------------------------------------
    def command(self, command: Command) -> None:
        """The command from the next zone timestep on (an atomic swap)."""
        self._command = command

    def start(self) -> None:
        idf_path, epw = model_file.prepare(catalogue.model_path(self.config.model),
                                           catalogue.weather_path(self.config.weather),
                                           self.run_dir, self.config.days, self.config.zone)
        api = energyplus_api()
        self._state = api.state_manager.new_state()
        api.runtime.set_console_output_status(self._state, False)
        for name, key in (POWER_VARIABLE, OUTDOOR_VARIABLE):
            api.exchange.request_variable(self._state, name, key)
        for t in self.thermostats:
            api.exchange.request_variable(self._state, ZONE_VARIABLE, t.zone)
            api.exchange.request_variable(self._state, SCHEDULE_VARIABLE, t.cooling_schedule)
            if t.heating_schedule is not None:
                api.exchange.request_variable(self._state, SCHEDULE_VARIABLE, t.heating_schedule)
        api.runtime.callback_begin_zone_timestep_after_init_heat_balance(self._state,
                                                                         self._hook)
        arguments = ["-w", str(epw), "-d", str(self.run_dir), str(idf_path)]
        self._thread = threading.Thread(target=self._run, args=(api, arguments),
                                        name=f"energyplus-{self.config.model}", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Ask EnergyPlus to stop at its next zone timestep (a paced wait ends at once)."""
        self._stop.set()

    def join(self, timeout_s: float | None = None) -> None:
        """Wait for the run; raise its EnergyPlusError, if any."""
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                raise TimeoutError(f"EnergyPlus ({self.config.model}) still running after "
                                   f"{timeout_s} s")
        if self.error is not None:
            raise self.error

    @property
    def stopped(self) -> bool:
        return self._stop.is_set()

    # --- the worker thread ----------------------------------------------------------------
    def _run(self, api: Any, arguments: list[str]) -> None:
        try:
            code = api.runtime.run_energyplus(self._state, arguments)
            if code != 0 and not self._stop.is_set():
                self.error = EnergyPlusError(self._failure(code))
            elif self.error is None and self._handles is None and not self._stop.is_set():
                self.error = EnergyPlusError(f"{self.config.model}: EnergyPlus ran no "
                                             f"weather-file timestep; see "
                                             f"{self.run_dir / 'eplusout.err'}")
        except BaseException as exc:  # reported to join()
            self.error = exc
        finally:
            api.state_manager.delete_state(self._state)
            self.finished.set()

    def _failure(self, code: int) -> str:
        err = self.run_dir / "eplusout.err"
        severe = []
        if err.is_file():
            severe = [line.strip() for line in err.read_text(errors="replace").splitlines()
                      if "** Severe" in line or "**  Fatal" in line or "** Fatal" in line]
        detail = "; ".join(severe[:3]) if severe else "no severe error recorded"
        return f"{self.config.model}: EnergyPlus exited with {code} ({detail}); see {err}"

    def _hook(self, state: Any) -> None:
        try:
            self._step(state)
        except BaseException as exc:  # never raise into EnergyPlus
            self.error = exc
            energyplus_api().runtime.stop_simulation(state)

    def _step(self, state: Any) -> None:
        api = energyplus_api()
        ex = api.exchange
        if self._stop.is_set():
            api.runtime.stop_simulation(state)
            return
        if ex.warmup_flag(state) or ex.kind_of_sim(state) != RUN_PERIOD_WEATHER:
            return
        if self._handles is None:
            self._handles = self._resolve(state)
        h = self._handles
        step_s = ex.zone_time_step(state) * 3600.0
        t0 = self._utc(ex.month(state), ex.day_of_month(state),
                       ex.current_time(state) * 3600.0 - step_s)
        if self.clock is not None and not self.clock.sleep_until(t0, self._stop):
            api.runtime.stop_simulation(state)
            return
        temperatures = [ex.get_variable_value(state, z) for z in h.zones]
        own = [ex.get_variable_value(state, s) for s in h.schedules]
        command = self._command
        floors = [None if s is None else ex.get_variable_value(state, s) + MIN_DEADBAND_C
                  for s in h.heating]
        targets = [deadband_kept(command.zone_setpoint(o), f) for o, f in zip(own, floors,
                                                                               strict=True)]
        if command.none:
            if self._overriding:
                for a in h.actuators:
                    ex.reset_actuator(state, a)
                self._overriding = False
        else:
            for a, target in zip(h.actuators, targets, strict=True):
                ex.set_actuator_value(state, a, target)
            self._overriding = True
        effective = [o if t is None else t for o, t in zip(own, targets, strict=True)]
        sample = Sample(
            time_s=t0, zone_temperature_c=weighted_mean(temperatures, h.weights),
            cooling_setpoint_c=weighted_mean(effective, h.weights),
            own_setpoint_c=weighted_mean(own, h.weights),
            facility_power_kw=ex.get_variable_value(state, h.power) / step_s / 1000.0,
            outdoor_air_c=ex.get_variable_value(state, h.outdoor),
            zone_temperatures_c=tuple(temperatures), own_setpoints_c=tuple(own))
        self.latest = sample
        if self.on_sample is not None:
            self.on_sample(sample)

    def _utc(self, month: int, day: int, seconds_of_day: float) -> float:
        """The UTC instant of a local-standard-time reading of EnergyPlus."""
        date = dt.date(self.config.days.first.year, month, day)
        offset = self._offset_cache.get(date)
        if offset is None:
            offset = self._offset_cache[date] = standard_offset_s(self.config.zone, date)
        midnight = dt.datetime(date.year, date.month, date.day, tzinfo=dt.UTC).timestamp()
        return midnight + seconds_of_day - offset

    def _resolve(self, state: Any) -> _Handles:
        ex = energyplus_api().exchange
        missing: list[str] = []

        def variable(name: str, key: str) -> int:
            handle = int(ex.get_variable_handle(state, name, key))
            if handle < 0:
                missing.append(f"variable {name!r} of {key!r}")
            return handle

        def internal(name: str, key: str) -> float:
            handle = int(ex.get_internal_variable_handle(state, name, key))
            if handle < 0:
                missing.append(f"internal variable {name!r} of {key!r}")
                return math.nan
            return float(ex.get_internal_variable_value(state, handle))

        zones = [variable(ZONE_VARIABLE, z) for z in self.zone_names]
        schedules = [variable(SCHEDULE_VARIABLE, t.cooling_schedule) for t in self.thermostats]
        heating = [None if t.heating_schedule is None else
                   variable(SCHEDULE_VARIABLE, t.heating_schedule) for t in self.thermostats]
        actuators = []
        for z in self.zone_names:
            handle = int(ex.get_actuator_handle(state, *ACTUATOR, z))
            if handle < 0:
                missing.append(f"actuator {ACTUATOR} of {z!r}")
            actuators.append(handle)
        power, outdoor = variable(*POWER_VARIABLE), variable(*OUTDOOR_VARIABLE)
        weights = [internal("Zone Floor Area", z) * internal("Zone Multiplier", z)
                   * internal("Zone List Multiplier", z) for z in self.zone_names]
        if missing:
            raise EnergyPlusError(f"{self.config.model}: EnergyPlus has no "
                                  f"{'; '.join(missing[:5])}")
        self.floor_areas_m2 = weights
        return _Handles(zones, schedules, actuators, power, outdoor, weights, heating)


def run_offline(config: RunConfig, run_dir: Path, on_sample: Callable[[Sample], None],
                command: Callable[[float], Command] | None = None) -> float:
    """A free-running run to its end; ``command(t)`` (UTC s of the next step's start) is asked
    after each sample for the next step (the first step runs on the building's own
    schedule).  Returns the wall seconds it took."""
    holder: list[PrototypeRun] = []

    def sample(s: Sample) -> None:
        on_sample(s)
        if command is not None:
            holder[0].command(command(s.time_s + 60.0))

    run = PrototypeRun(config, run_dir, sample)
    holder.append(run)
    started = time.monotonic()
    run.start()
    run.join()
    return time.monotonic() - started
