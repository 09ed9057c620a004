"""The leader's trajectory sums follow the exclusions of the plan it is handed
(edge_agent/leader.py's ExcludedDuring, through saturation.for_campus)."""

from __future__ import annotations

import datetime as dt

from campus_time import CALENDAR, REFERENCE_DAY, scenario_schedule
from numpy.testing import assert_allclose

from edge_agent.config.campus import CampusConfig
from edge_agent.core import saturation
from edge_agent.core.participation import Exclusion
from edge_agent.core.thermal import BuildingParameters
from edge_agent.core.trajectory import TrajectoryGenerator
from edge_agent.leader import ExcludedDuring

ALL_SIX, WITHOUT_B3 = 32.832e6, 29.808e6  # S_b [kW·s], Table 1 (test_planning_without_a_building)


def test_a_new_plans_exclusions_change_the_sums_on_their_days(
        campus_config: CampusConfig) -> None:
    excluded = ExcludedDuring(campus_config.ids, CALENDAR)
    generator = TrajectoryGenerator(
        scenario_schedule("A"), BuildingParameters.from_config(campus_config.buildings), 0,
        5.0, following_for=saturation.for_campus(campus_config, excluded=excluded))
    assert_allclose(generator.aggregate.slope_capacity, ALL_SIX, rtol=1e-12)
    excluded.exclusions = (Exclusion(building="B3", first_day=REFERENCE_DAY,
                                     last_day=REFERENCE_DAY, reason="exams"),)
    generator.replace_schedule(scenario_schedule("A"))
    assert_allclose(generator.aggregate.slope_capacity, WITHOUT_B3, rtol=1e-12)
    assert excluded.names(scenario_schedule("A")) == ["B3"]
    assert not generator.outside.base[3]
    # the next day's event counts on B3 again
    generator.replace_schedule(scenario_schedule("A", REFERENCE_DAY + dt.timedelta(days=1)))
    assert_allclose(generator.aggregate.slope_capacity, ALL_SIX, rtol=1e-12)
    assert excluded.names(scenario_schedule("A", REFERENCE_DAY + dt.timedelta(days=1))) == []
