"""The VEN's text events on the dashboard: what the utility asked and what was answered.

The VEN streams to the same Rerun recording as the campus (same application and recording id,
``--viewer`` and/or ``--rrd`` as the agents take them), on the campus events entity beside the
plan versions the console's recorder logs: an event pending (with its deadline and ceiling), an
answer (who, automatic or not), a refusal, a cancellation, the VTN lost or back. It logs
through :class:`~edge_agent.dashboard.DashboardStream`, so it never blocks the VEN.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from edge_agent.dashboard.schema import APPLICATION_ID, CAMPUS_EVENTS
from edge_agent.dashboard.stream import DashboardStream


@dataclass(frozen=True)
class VenEvent:
    """A snapshot with text only (no scalar: the recorder owns the campus series)."""

    campus_time: float  # campus instant (s of UTC)
    events: tuple[str, ...]
    events_path = CAMPUS_EVENTS
    style_key = "ven"

    def entity_scalars(self) -> dict[str, float]:
        return {}

    def styles(self) -> dict[str, Any]:
        return {}


class VenDashboard:
    def __init__(self, recording_id: str, rrd: Path | None, viewer: str | None) -> None:
        self.stream = DashboardStream(APPLICATION_ID, recording_id, file_path=rrd,
                                      grpc_url=viewer) if rrd or viewer else None

    def say(self, campus_time: float | None, text: str) -> None:
        if self.stream is not None and campus_time is not None:
            self.stream.log(VenEvent(campus_time, (f"OpenADR: {text}",)))  # type: ignore[arg-type]

    def close(self) -> None:
        if self.stream is not None:
            self.stream.close()
