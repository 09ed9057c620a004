"""The VEN's text events reach the campus events entity of a Rerun recording (read back)."""

from __future__ import annotations

from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from edge_agent.dashboard import schema as d
from leader_console.openadr.dashboard import VenDashboard


@pytest.mark.filterwarnings("ignore:.*no footer")  # a live stream's file has no footer
def test_text_events_on_the_campus_events_entity(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("RERUN", raising=False)  # conftest switches Rerun off for other tests
    path = tmp_path / "ven.rrd"
    dashboard = VenDashboard("run-1", path, None)
    dashboard.say(57600.0, "event E1 mod 0 pending")
    dashboard.say(None, "not shown: the campus clock is not known yet")
    dashboard.say(57660.0, "told the VTN: event E1 mod 0 optIn")
    dashboard.close()
    chunks = list(RrdReader(path).stream())
    events = [c for c in chunks if c.entity_path == "/" + d.CAMPUS_EVENTS]
    assert sum(c.num_rows for c in events) == 2
    assert not [c for c in chunks if c.entity_path.startswith("/" + d.ROOT + "/power")]
    assert VenDashboard("run-1", None, None).stream is None
