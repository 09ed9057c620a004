"""The best weather there is: a live outdoor-air reading, a forecast, the daily profile."""

from __future__ import annotations

import numpy as np
import pytest
from campus_time import CALENDAR, REFERENCE_DAY, at
from numpy.testing import assert_allclose

from edge_agent.config.campus import load_campus
from edge_agent.core.thermal import AmbientProfile
from edge_agent.core.weather import LiveReading, WeatherSource, best_weather, with_forecast

PROFILE = AmbientProfile.of_campus(load_campus())


def hotter_forecast(offset_c: float) -> AmbientProfile:
    """A forecast of the reference day at the profile's own points, ``offset_c`` warmer."""
    times = [CALENDAR.local_instant(REFERENCE_DAY, float(s)) for s in PROFILE.times]
    return with_forecast(PROFILE, times, PROFILE.temperatures + offset_c, "hot.csv")


def test_a_forecast_is_used_where_it_has_values_and_the_profile_elsewhere() -> None:
    forecast = hotter_forecast(4.0)
    within = np.array([at("00:00"), at("10:30"), at("16:00"), at("16:20"), at("23:00")])
    assert_allclose(forecast(within), PROFILE(within) + 4.0, atol=1e-9)
    next_day = within + 86400.0 * 2  # beyond its span: the daily profile again
    assert_allclose(forecast(next_day), PROFILE(next_day), atol=1e-12)
    assert forecast.source == "forecast hot.csv"


def test_a_live_reading_shifts_the_profile_by_its_anomaly() -> None:
    t = at("14:00")
    reading = LiveReading("B3", t, float(PROFILE(t)) + 4.0)
    shifted = best_weather(PROFILE, None, reading)
    later = np.array([at("16:00"), at("17:30")])
    assert_allclose(shifted(later), PROFILE(later) + 4.0, atol=1e-9)
    assert shifted.source.startswith("outdoor-air point of B3") and "+4.0 °C" in shifted.source


def test_the_source_is_live_while_fresh_then_forecast_then_profile() -> None:
    forecast = hotter_forecast(2.0)
    source = WeatherSource(PROFILE, forecast, live_max_age_s=1800.0)
    assert source.ambient().source == "forecast hot.csv"
    t = at("14:00")
    source.observe(LiveReading("B3", t, float(PROFILE(t)) + 5.0))
    assert source.ambient().source.startswith("outdoor-air point of B3")
    assert float(source.ambient()(at("16:00"))) == pytest.approx(float(PROFILE(at("16:00"))) + 5)
    source.observe(LiveReading("B4", t - 60.0, 99.0))  # older than the newest: not taken
    assert source.live is not None and source.live.building == "B3"
    source.observe(LiveReading("B4", t + 30.0, float("nan")))  # not a reading
    assert source.live.building == "B3"
    source.advance(t + 1801.0)  # the point stopped reporting: the reading ages out
    assert source.ambient().source == "forecast hot.csv"
    assert WeatherSource(PROFILE).ambient() is PROFILE
