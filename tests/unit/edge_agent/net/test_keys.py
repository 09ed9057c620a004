"""The Zenoh key space of a campus."""

from __future__ import annotations

import pytest

from edge_agent.net import keys


def test_key_space() -> None:
    assert keys.building_state("ucr-campus", "B1") == "dr/ucr-campus/building/B1/state"
    assert keys.building_alive("ucr-campus", "B1") == "dr/ucr-campus/building/B1/alive/*"
    token = keys.building_alive("ucr-campus", "B1", "a1b2c3")
    assert token == "dr/ucr-campus/building/B1/alive/a1b2c3"
    assert keys.building_of(token) == "B1" and keys.session_of(token) == "a1b2c3"
    assert keys.session_of("dr/ucr-campus/building/B1/state") is None
    assert keys.all_building_alive("ucr-campus") == "dr/ucr-campus/building/*/alive/*"
    assert keys.leader_plan("ucr-campus") == "dr/ucr-campus/leader/plan"
    assert keys.campus_meter("ucr-campus") == "dr/ucr-campus/meter/campus"
    assert keys.building_of("dr/ucr-campus/building/B4/power") == "B4"
    assert keys.building_of("dr/ucr-campus/leader/plan") is None
    with pytest.raises(ValueError, match="key chunk"):
        keys.building_state("ucr-campus", "B1/**")
    with pytest.raises(ValueError, match="session"):
        keys.building_alive("ucr-campus", "B1", "a/b")
