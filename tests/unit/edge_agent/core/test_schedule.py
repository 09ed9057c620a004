"""The commitment schedule: the paper's scenarios and the manager's requests."""

from __future__ import annotations

import pytest
from numpy.testing import assert_allclose

from edge_agent.config.units import parse_clock
from edge_agent.core.schedule import SCENARIOS, CommitmentSchedule, parse_change, parse_power

T16 = parse_clock("16:00")


def test_scenarios_as_in_the_paper() -> None:
    a, b, c = (SCENARIOS[k][1] for k in "ABC")
    assert_allclose(a.level([T16 - 1, T16 + 150, T16 + 300, T16 + 3599, T16 + 3900]),
                    [0, 150, 300, 300, 0])
    # B: revised to 100 kW after 120 s, from the 120 kW reached by then
    assert_allclose(b.level([T16 + 120, T16 + 270, T16 + 420, T16 + 1800]), [120, 110, 100, 100])
    # C: 300 kW, then the remaining 200 kW at 17:00, end at 18:00
    assert_allclose(c.level([T16 + 1800, T16 + 5400, T16 + 7500]), [300, 500, 0])
    assert_allclose(c.rate_at(T16 + 3700), 200 / 300)


def test_parsing_requests() -> None:
    assert parse_power("300kW") == 300 and parse_power("0.5 MW") == 500
    change = parse_change("16:02=100kW", 300.0)
    assert (change.time_s, change.level_kw) == (T16 + 120, 100)
    with pytest.raises(ValueError):
        parse_change("16:02", 300.0)
    with pytest.raises(ValueError):
        CommitmentSchedule.model_validate({"changes": [{"time_s": 10, "level_kw": 1},
                                                       {"time_s": 5, "level_kw": 0}]})
