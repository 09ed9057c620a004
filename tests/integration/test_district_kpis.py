"""1,000 buildings on Scenario C with its recovery: the KPIs streamed by
``simulate(..., history="kpis")`` (what ``leader-console simulate`` does without --plot/--rrd)
equal those of the full histories within 1e-9 relative, every one of them."""

from __future__ import annotations

import numpy as np
import pytest
from campus_time import scenario_schedule
from kpi_compare import differences

from edge_agent.config.campus import load_campus
from leader_console.planning.feasibility import feasibility
from leader_console.simulation.kpi import event_kpis
from leader_console.simulation.simulate import SimulationOptions, simulate
from leader_console.simulation.synthetic import synthetic_campus

# no process or socket, but two runs of 4,176 steps of 1,000 buildings: ~10 s, not a unit test
pytestmark = pytest.mark.integration


def test_streamed_kpis_of_1000_buildings_equal_the_full_histories() -> None:
    campus = synthetic_campus(1000, seed=0, base=load_campus())
    schedule = scenario_schedule("C")
    ceiling = feasibility(schedule, campus.params, campus.leader, campus.ambient).ceiling_kw
    schedule = schedule.scaled(0.8 * ceiling / schedule.peak_kw)  # as `simulate --synthetic`
    options = SimulationOptions(sensor_noise=0.01)
    full = simulate(campus, schedule, options)
    streamed = simulate(campus, schedule, options, history="kpis")
    kpis, streamed_kpis = event_kpis(full, "C"), event_kpis(streamed, "C")
    assert len(full.time) > 4000 and kpis["recovery"]["time_to_comfort_s"] > 3600.0
    assert len(kpis["buildings"]) == 1000
    assert differences(kpis, streamed_kpis) == []
    # and the streamed run keeps nothing of buildings × steps
    sizes = [v.size for v in vars(streamed).values() if isinstance(v, np.ndarray)]
    sizes += [v.size for v in vars(streamed.totals).values() if isinstance(v, np.ndarray)]
    assert max(sizes) <= 2 * len(full.time) < full.power.size
