"""The OpenADR section of `status`: a test event shown as one, an event whose VTN asks no
response said so, an answer the VTN refused with its reason."""

from __future__ import annotations

from pathlib import Path

from leader_console.openadr.outbox import NOT_ASKED
from leader_console.openadr.signals import OadrEvent, RequestInterval
from leader_console.openadr.status import status_section
from leader_console.openadr.store import VenStore

T0 = 1.78e9


def event(event_id: str, **flags: bool) -> OadrEvent:
    return OadrEvent(event_id=event_id, modification_number=0, status="far",
                     signal_name="LOAD_DISPATCH", signal_type="delta",
                     intervals=(RequestInterval(start_s=T0, duration_s=3600.0, payload=-200.0,
                                                reduce_kw=200.0),),
                     start_s=T0, duration_s=3600.0,
                     response_required=flags.get("response_required", True),
                     test_event=flags.get("test_event", False))


def test_tests_and_unanswered_events_are_shown_as_such(tmp_path: Path) -> None:
    path = tmp_path / "ven.sqlite"
    store = VenStore(path)
    store.record_event("T1", 0, event=event("T1", test_event=True), request_id=None,
                       status="pending", deadline_s=T0)
    store.set_preview("T1", 0, {"ceiling_kw": 560.0, "feasible": True, "pieces": []}, "text")
    store.add_response("T1", 0, "optIn", who="ven", automatic=True, status="test",
                       reason="test event: acknowledged optIn; nothing committed")
    store.record_event("N1", 0, event=event("N1", response_required=False), request_id=None,
                       status="pending", deadline_s=T0)
    said = store.add_response("N1", 0, "optOut", who="policy", automatic=True,
                              status="opted-out", reason="policy")
    store.mark_response(said, None, NOT_ASKED)
    store.record_event("E1", 0, event=event("E1"), request_id=None, status="pending")
    refused = store.add_response("E1", 0, "optIn", who="m", automatic=False, reason="r",
                                 status="opted-in")
    store.mark_response(refused, None, "refused: OpenADR 452 INVALID_ID")
    store.close()
    rows, text = status_section(path)
    lines = {r["event_id"]: line for r, line in zip(rows, text.splitlines()[2:], strict=True)}
    assert rows[0]["test_event"] and rows[0]["status"] == "test"
    assert "TEST event: acknowledged, nothing committed" in lines["T1"]
    assert "optIn by ven (automatic)" in lines["T1"] and "not yet sent" in lines["T1"]
    assert not rows[1]["response_asked"]
    assert "the VTN asks no response: none sent" in lines["N1"]
    assert "not yet sent" not in lines["N1"] and "not sent:" not in lines["N1"]
    assert "not sent: refused: OpenADR 452 INVALID_ID" in lines["E1"]
