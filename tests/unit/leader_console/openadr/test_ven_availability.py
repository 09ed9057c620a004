"""The product API that takes the excluded buildings (issue 22 item 4 fills it): validated,
stored once, withdrawn when no longer listed."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from edge_agent.config.campus import load_campus
from leader_console.openadr.availability import Exclusion, set_exclusions
from leader_console.openadr.store import VenStore

T0 = 1.78e9


def test_exclusions_are_checked_against_the_campus_and_stored(tmp_path: Path) -> None:
    config = load_campus()
    store = VenStore(tmp_path / "ven.sqlite")
    b3 = Exclusion(building="B3", start_s=T0, end_s=T0 + 86400.0, reason="exams")
    assert set_exclusions(store, [b3], config) == (1, 0)
    assert set_exclusions(store, [b3], config) == (0, 0)
    with pytest.raises(ValueError, match="B7 not a building of campus ucr-campus"):
        set_exclusions(store, [b3, Exclusion(building="B7", start_s=T0, end_s=T0 + 1.0)],
                       config)
    assert [r.building for r in store.availability() if r.wanted] == ["B3"]  # unchanged
    (row,) = store.availability()
    assert len(row.opt_id) == 36 and row.reason == "exams" and row.to_create
    assert set_exclusions(store, [], config) == (0, 1)
    store.close()


@pytest.mark.parametrize("end", [T0, T0 - 1.0, float("nan")])
def test_an_exclusion_must_end_after_it_starts(end: float) -> None:
    with pytest.raises(ValidationError):
        Exclusion(building="B3", start_s=T0, end_s=end)
