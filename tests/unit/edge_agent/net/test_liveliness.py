"""A building is alive while any of its sessions holds a liveliness token."""

from __future__ import annotations

from edge_agent.net import keys
from edge_agent.net.liveliness import Change, LivelinessTable

OLD, NEW = "a1b2c3d4", "e5f6a7b8"


def token(session: str, building: str = "B3") -> str:
    return keys.building_alive("ucr-campus", building, session)


def test_a_restart_whose_old_delete_arrives_last_stays_alive() -> None:
    table = LivelinessTable()
    assert table.alive("B3") is None  # never heard of
    assert table.apply(token(OLD), put=True) == Change("B3", None, True)
    # power cut: the new session's PUT, then the old one's DELETE by lease ~10 s later
    assert table.apply(token(NEW), put=True) == Change("B3", True, True)
    assert table.apply(token(OLD), put=False) == Change("B3", True, True)
    assert table.alive("B3") is True
    assert table.apply(token(NEW), put=False) == Change("B3", True, False)
    assert table.alive("B3") is False


def test_buildings_are_apart_and_other_keys_are_ignored() -> None:
    table = LivelinessTable()
    table.apply(token(OLD, "B1"), put=True)
    assert table.alive("B1") is True and table.alive("B2") is None
    assert table.apply("dr/ucr-campus/building/B1/state", put=False) is None
    assert table.apply(token(OLD, "B2"), put=False) == Change("B2", None, False)
    assert table.alive("B1") is True and table.alive("B2") is False
