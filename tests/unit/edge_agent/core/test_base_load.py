"""The campus file's base load (beyond the paper): parsed strictly, 0 by default, looked up by
the campus's local hour and day type, with its outdoor-air term."""

from __future__ import annotations

import copy
import datetime as dt
import tomllib
import warnings
from typing import Any

import pytest
from numpy.testing import assert_allclose

from edge_agent.clock.calendar import CampusCalendar
from edge_agent.config.campus import DEFAULT_CAMPUS, BaseLoadProfile, ConfigError, parse_campus
from edge_agent.core.base_load import BaseLoad

WEEKDAY = [f"{10 + h} kW" for h in range(24)]
WEEKEND = ["5 kW"] * 24


def with_b3(**fields: Any) -> dict[str, Any]:
    data = tomllib.loads(DEFAULT_CAMPUS.read_text())
    data = copy.deepcopy(data)
    data["buildings"][3].update(fields)
    return data


def test_default_is_zero_so_the_paper_is_unchanged() -> None:
    campus = parse_campus(with_b3())
    assert all(b.base_load == 0.0 for b in campus.buildings)
    assert BaseLoad.of_building(campus.building("B3")).is_zero


def test_constant_and_profile_with_outdoor_air() -> None:
    constant = parse_campus(with_b3(base_load="120 kW")).building("B3")
    assert BaseLoad.of_building(constant)(0.0, 30.0) == 120.0
    campus = parse_campus(with_b3(base_load={"weekday": WEEKDAY, "weekend": WEEKEND,
                                             "outdoor_air": "-2 kW/degC"}))
    b3 = campus.building("B3")
    assert isinstance(b3.base_load, BaseLoadProfile)
    calendar = CampusCalendar("America/Los_Angeles")
    load = BaseLoad.of_building(b3, calendar)
    monday_15h = calendar.local_instant(dt.date(2026, 7, 13), 15 * 3600 + 120)
    saturday_15h = calendar.local_instant(dt.date(2026, 7, 18), 15 * 3600)
    # B3's setpoint is 25 °C: at 30 °C outdoors the term is −2 × 5 kW
    assert_allclose(load(monday_15h, 30.0), 25.0 - 10.0)
    assert_allclose(load(saturday_15h, 25.0), 5.0)


def test_outdoor_air_slope_by_local_hour() -> None:
    slopes = {"weekday": [f"{-h / 10} kW/degC" for h in range(24)],
              "weekend": ["1 kW/degC"] * 24}
    campus = parse_campus(with_b3(base_load={"weekday": WEEKDAY, "weekend": WEEKEND,
                                             "outdoor_air": slopes}))
    with warnings.catch_warnings():  # the campus digest serialises it: each side as itself
        warnings.simplefilter("error")
        dumped = campus.model_dump(mode="json")["buildings"][3]["base_load"]["outdoor_air"]
    assert dumped["weekend"] == [1.0] * 24
    b3 = campus.building("B3")
    calendar = CampusCalendar("America/Los_Angeles")
    load = BaseLoad.of_building(b3, calendar)
    monday_15h = calendar.local_instant(dt.date(2026, 7, 13), 15 * 3600 + 120)
    sunday_3h = calendar.local_instant(dt.date(2026, 7, 19), 3 * 3600)
    assert_allclose(load(monday_15h, 30.0), 25.0 - 1.5 * 5.0)  # B3's setpoint is 25 °C
    assert_allclose(load(sunday_3h, 20.0), 5.0 - 5.0)


@pytest.mark.parametrize(("value", "fragment"), [
    ("-5 kW", "buildings[3](B3).base_load"),
    ("120", "base_load"),
    ({"weekday": WEEKDAY[:23], "weekend": WEEKEND}, "weekday"),
    ({"weekday": WEEKDAY, "weekend": [*WEEKEND[:23], "nan kW"]}, "weekend"),
    ({"weekday": WEEKDAY, "weekend": WEEKEND, "outdoor_air": "2 kW"}, "outdoor_air"),
    ({"weekday": WEEKDAY, "weekend": WEEKEND, "sunday": WEEKEND}, "sunday"),
    ({"weekday": WEEKDAY, "weekend": WEEKEND,
      "outdoor_air": {"weekday": ["1 kW/degC"] * 24, "weekend": ["1 kW/degC"] * 23}},
     "(B3).base_load.outdoor_air.weekend:"),
])
def test_bad_base_load_names_the_field(value: object, fragment: str) -> None:
    with pytest.raises(ConfigError) as error:
        parse_campus(with_b3(base_load=value))
    assert fragment in str(error.value)
