"""What an agent does with a reading it cannot trust (beyond the paper), for any plant.

Every tick the plant's :class:`~edge_agent.plant.base.Measurement` passes a :class:`ReadingGuard`
before anything else sees it.  A bad reading (flagged by the plant, not finite, out of range,
jumping or stuck) never reaches the observer: the last good one is held for a few periods, then
the building stops following and its actuator goes back to the BMS until enough good readings
in a row (docs/failsafe.md, "Bad readings").
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from edge_agent.core.consensus import StepResult
from edge_agent.core.controller import saturate
from edge_agent.core.thermal import BuildingParameters
from edge_agent.plant.base import Measurement

TEMPERATURE_RANGE_C = (-50.0, 80.0)


@dataclass(frozen=True)
class GuardSettings:
    hold_periods: int = 3
    rejoin_periods: int = 3
    stuck_periods: int | None = None  # None: no stuck rule
    max_temperature_step_c: float = 2.0  # per period
    max_power_step_fraction: float = 0.5  # of n·rated, per period


@dataclass(frozen=True)
class GuardVerdict:
    measurement: Measurement  # what the agent may use: this reading, or the last good one
    following: bool  # False: publish following = 0, release the actuator
    fault: str | None  # why not (or why held); None: healthy and following
    held: bool  # ``measurement`` is the last good reading, not this one
    modelled: bool = False  # held, and there was no good reading yet: the model's nominal one

    @property
    def quality(self) -> str:
        """What the power of ``measurement`` is: measured, held or modelled (PowerReading)."""
        return "modelled" if self.modelled else "held" if self.held else "measured"


class ReadingGuard:
    """Judges each reading; holds, releases and rejoins (docs/failsafe.md, "Bad readings")."""

    def __init__(self, max_power_kw: float, settings: GuardSettings | None = None,
                 nominal: Callable[[float], Measurement] | None = None) -> None:
        """``nominal(ambient)``: what to use before any good reading (e.g. the setpoint and
        the model's baseline power); without it, NaN (the caller must not use it)."""
        self.settings = settings or GuardSettings()
        self.nominal = nominal
        self.power_range_kw = (0.0, 1.2 * max_power_kw)
        self.max_power_step_kw = self.settings.max_power_step_fraction * max_power_kw
        self.counts: Counter[str] = Counter()
        self.last_good: Measurement | None = None
        self._since_good = 0  # periods since the last good reading
        self._good_run = 0  # good readings in a row
        self.following = True
        self.reason: str | None = None  # what released the building, until it rejoins
        self._same = 0  # periods the raw values have not changed
        self._previous: tuple[float, float] | None = None

    def _judge(self, reading: Measurement) -> str | None:
        values = (reading.temperature_c, reading.power_kw)
        self._same = self._same + 1 if values == self._previous else 0
        self._previous = values
        if reading.fault is not None:
            return reading.fault
        if not all(math.isfinite(v) for v in (*values, reading.ambient_c)):
            return "non-finite"
        low, high = TEMPERATURE_RANGE_C
        if not low <= reading.temperature_c <= high or \
                not self.power_range_kw[0] <= reading.power_kw <= self.power_range_kw[1]:
            return "range"
        stuck = self.settings.stuck_periods
        if stuck is not None and self._same >= stuck:
            return "stuck"
        good = self.last_good
        if good is not None:
            periods = self._since_good + 1
            if abs(reading.temperature_c - good.temperature_c) > \
                    self.settings.max_temperature_step_c * periods or \
                    abs(reading.power_kw - good.power_kw) > self.max_power_step_kw * periods:
                return "jump"
        return None

    def check(self, reading: Measurement) -> GuardVerdict:
        if reading.fault == "override":
            return self._override(reading)
        reason = self._judge(reading)
        if reason is None:
            self.last_good = reading
            self._since_good = 0
            self._good_run += 1
            if not self.following and self._good_run >= self.settings.rejoin_periods:
                self.following, self.reason = True, None
            return GuardVerdict(reading, self.following,
                                None if self.following else self.reason, held=False)
        self.counts[reason] += 1
        self._since_good += 1
        self._good_run = 0
        if reason == "override" or self._since_good > self.settings.hold_periods \
                or self.last_good is None:
            self.following = False
        if not self.following:
            self.reason = reason
        return GuardVerdict(self._held(reading), self.following, reason, held=True,
                            modelled=self.last_good is None)

    def _override(self, reading: Measurement) -> GuardVerdict:
        """An operator has the actuator: stop following at once.  The values themselves may
        be fine; then they are used (the observer keeps tracking the building)."""
        self.counts["override"] += 1
        self.following, self.reason = False, "override"
        self._good_run = 0
        clean = replace(reading, fault=None)
        if self._judge(clean) is None:
            self.last_good = clean
            self._since_good = 0
            return GuardVerdict(clean, False, "override", held=False)
        self._since_good += 1
        return GuardVerdict(self._held(reading), False, "override", held=True,
                            modelled=self.last_good is None)

    def _held(self, reading: Measurement) -> Measurement:
        """The last good reading with this period's ambient (a forecast, when finite)."""
        good = self.last_good
        if good is None:
            if self.nominal is not None:
                return self.nominal(reading.ambient_c)
            return replace(reading, temperature_c=math.nan, power_kw=math.nan, fault=None)
        ambient = reading.ambient_c if math.isfinite(reading.ambient_c) else good.ambient_c
        return replace(good, ambient_c=ambient, fault=None)


def nominal_reading(model: BuildingParameters, ambient_c: float) -> Measurement:
    """Before any good reading: the setpoint and the model's baseline power."""
    setpoint = float(model.setpoint[0])
    ambient_c = ambient_c if math.isfinite(ambient_c) else setpoint
    power = float(np.clip(model.counterfactual_power(ambient_c)[0], 0.0, model.max_power[0]))
    return Measurement(setpoint, power, ambient_c)


def release_ramp(model: BuildingParameters, result: StepResult, reading: Measurement,
                 step_s: float) -> float:
    """What a building's own control does while the agent does not follow: the comfort guard
    if it acts, else back to the model's baseline at the ramp limit (a BMS plant ignores it:
    its BMS has the actuator)."""
    limit = float(model.ramp_limit[0])
    if int(result.guard[0]) != 0:
        return float(result.guard[0]) * limit
    baseline = float(model.counterfactual_power(reading.ambient_c)[0])
    return float(saturate(np.array([(baseline - reading.power_kw) / step_s]),
                          np.array([limit]))[0])
