"""The console's preview of a request."""

from __future__ import annotations

import pytest
from campus_time import scenario_schedule

from leader_console.planning.preview import preview
from leader_console.simulation.simulate import Campus


def test_preview_of_scenario_c(campus: Campus) -> None:
    p = preview(campus, scenario_schedule("C"))
    assert p.feasible and 500 < p.ceiling_kw < 570 and p.binding_building == "B1"
    assert [s.commitment_kw for s in p.stages] == [300, 500, 0]
    for stage in p.stages[:2]:
        assert sum(stage.share_kw.values()) == pytest.approx(stage.commitment_kw, rel=0.02)
        assert stage.baseline_kw - stage.campus_power_kw == pytest.approx(stage.commitment_kw,
                                                                          rel=0.02)
    # B1 is the most flexible building (largest 1/|b|), B3 the least
    shares = p.stages[1].share_kw
    assert max(shares, key=lambda b: shares[b]) == "B1"
    assert all(e.within_band for e in p.end_of_event.values())
