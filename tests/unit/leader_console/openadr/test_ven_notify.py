"""The manager's notices: the document every channel gets, and its mail subject."""

from __future__ import annotations

from leader_console.openadr.notify import notice, subject
from leader_console.openadr.signals import OadrEvent, RequestInterval
from leader_console.openadr.store import EventRow, Response

T0 = 1_800_000_000.0


def row(preview: dict[str, float] | None) -> EventRow:
    event = OadrEvent(event_id="E7", modification_number=1, status="far",
                      signal_name="SIMPLE", signal_type="level",
                      intervals=(RequestInterval(start_s=T0, duration_s=3600.0, payload=2.0,
                                                 reduce_kw=300.0),),
                      start_s=T0, duration_s=3600.0, response_required=True)
    return EventRow(event_id="E7", modification_number=1, received_s=T0 - 7200.0,
                    request_id=None, status="pending", deadline_s=T0, event=event,
                    refused_reason=None, preview=preview, preview_text=None)


def test_a_notice_says_what_is_asked_by_when_and_how_to_answer() -> None:
    arrived = notice("arrived", "ucr", "3", row(None), now_s=T0 - 3600.0)
    assert arrived["status"] == "previewing" and arrived["deadline_in_s"] == 3600
    assert arrived["request"].endswith("300 kW for 3600 s") and arrived["preview"] is None
    assert arrived["start"] == "2027-01-15T08:00:00+00:00"
    assert arrived["respond"].startswith("leader-console respond E7 --opt-in")
    said = Response(id=1, event_id="E7", modification_number=1, opt_type="optIn",
                    commit_kw=250.0, who="policy", automatic=True, reason="within",
                    plan_version=2, decided_s=T0 - 60.0, sent_s=None, error=None)
    answered = notice("answered", "ucr", "3",
                      row({"peak_kw": 300.0, "ceiling_kw": 512.0, "feasible": True,
                           "pieces": []}), said, now_s=T0 - 60.0)
    assert answered["status"] == "pending" and answered["preview"] == {
        "peak_kw": 300.0, "ceiling_kw": 512.0, "feasible": True}
    assert answered["answer"] == {"opt_type": "optIn", "commit_kw": 250.0, "who": "policy",
                                  "automatic": True, "reason": "within"}
    assert subject(answered) == "[ucr] OpenADR event E7 answered automatically"
    assert subject(notice("reminder", "ucr", "2.0b", row(None))) == \
        "[ucr] OpenADR event E7 deadline near, unanswered"
