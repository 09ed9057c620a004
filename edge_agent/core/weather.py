"""The outdoor temperature the planning uses: the best source there is (beyond the paper).

The leader's feasibility (who can follow through an event), the console's preview, ceiling and
predicted credit all evaluate the ambient over the coming hours.  Three sources, best first:

1. a live outdoor-air reading (a BMS point, published by the agent that reads it): the daily
   profile shifted by today's anomaly, the reading minus the profile at its instant (the
   anomaly persists over the few hours of an event: a heat wave stays a heat wave);
2. a forecast file (``--weather FILE``: CSV or EPW, ``edge_agent/config/weather_file.py``):
   its values where it has them, the daily profile outside its span;
3. the campus file's daily profile.

Each is an :class:`~edge_agent.core.thermal.AmbientProfile` (called with campus instants) whose
``source`` says which it is, for ``status`` and the preview.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from edge_agent.core.arrays import FloatArray
from edge_agent.core.thermal import AmbientProfile


@dataclass(frozen=True)
class ForecastAmbient(AmbientProfile):
    """A forecast's ambient where it has values (linear between them), else the profile's."""

    series_times: FloatArray = field(default_factory=lambda: np.empty(0))  # campus instants
    series_temperatures: FloatArray = field(default_factory=lambda: np.empty(0))

    def __call__(self, t: FloatArray | float) -> FloatArray:
        times = np.asarray(t, dtype=np.float64)
        profile = super().__call__(times)
        if self.series_times.size == 0:
            return profile
        inside = (times >= self.series_times[0]) & (times <= self.series_times[-1])
        forecast = np.interp(times, self.series_times, self.series_temperatures)
        return np.asarray(np.where(inside, forecast, profile), dtype=np.float64)


@dataclass(frozen=True)
class LiveReading:
    """An outdoor-air reading: who measured it, when, what."""

    building: str
    time_s: float  # campus instant
    temperature_c: float


def with_forecast(profile: AmbientProfile, times: Sequence[float] | FloatArray,
                  temperatures: Sequence[float] | FloatArray, name: str) -> ForecastAmbient:
    """The profile, overridden by a forecast of ``temperatures`` at campus instants ``times``."""
    t = np.asarray(times, dtype=np.float64)
    order = np.argsort(t, kind="stable")
    return ForecastAmbient(profile.times, profile.temperatures, profile.calendar,
                           f"forecast {name}", t[order],
                           np.asarray(temperatures, dtype=np.float64)[order])


def with_live_reading(profile: AmbientProfile, reading: LiveReading) -> AmbientProfile:
    """The daily profile shifted by the reading's anomaly against it."""
    anomaly = reading.temperature_c - float(profile(reading.time_s))
    return replace(profile.shifted(anomaly), source=(
        f"outdoor-air point of {reading.building} ({reading.temperature_c:.1f} °C, "
        f"{anomaly:+.1f} °C on the profile)"))


LIVE_MAX_AGE_S = 1800.0  # an outdoor-air reading older than this no longer says today's air


def best_weather(profile: AmbientProfile, forecast: AmbientProfile | None = None,
                 live: LiveReading | None = None) -> AmbientProfile:
    """The best source there is: the live reading, else the forecast, else the profile."""
    if live is not None and math.isfinite(live.temperature_c):
        return with_live_reading(profile, live)
    return forecast if forecast is not None else profile


@dataclass
class WeatherSource:
    """The best ambient as readings arrive: the newest outdoor-air reading while it is fresh,
    else the forecast, else the profile (the leader's, one per agent; the console's, one per
    command)."""

    profile: AmbientProfile
    forecast: AmbientProfile | None = None
    live_max_age_s: float = LIVE_MAX_AGE_S
    live: LiveReading | None = None
    now_s: float = 0.0  # the newest campus instant seen

    def observe(self, reading: LiveReading) -> None:
        """A reading (non-finite ones are not readings); the newest wins."""
        self.now_s = max(self.now_s, reading.time_s)
        if math.isfinite(reading.temperature_c) and (
                self.live is None or reading.time_s >= self.live.time_s):
            self.live = reading

    def advance(self, now_s: float) -> None:
        """Campus time passes (a reading may stop arriving and age)."""
        self.now_s = max(self.now_s, now_s)

    def fresh_live(self, now_s: float | None = None) -> LiveReading | None:
        now = self.now_s if now_s is None else now_s
        if self.live is None or now - self.live.time_s > self.live_max_age_s:
            return None
        return self.live

    def ambient(self, now_s: float | None = None) -> AmbientProfile:
        """The best ambient at ``now_s`` (default: the newest instant observed)."""
        return best_weather(self.profile, self.forecast, self.fresh_live(now_s))
