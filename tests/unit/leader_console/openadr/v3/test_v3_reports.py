"""OpenADR 3 reports: when each is due (User Guide 7.5), the answer, the meter's values."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

import pytest

from edge_agent.net.wire import CampusMeter
from leader_console.openadr.signals import OadrEvent, RequestInterval
from leader_console.openadr.store import EventRow, Response
from leader_console.openadr.v3.models import ReportDescriptor
from leader_console.openadr.v3.reports import (
    answer_report,
    due_reports,
    meter_report,
    schedule,
)
from leader_console.openadr.v3.samples import MeterSamples

T0 = datetime(2026, 7, 15, 23, 0, tzinfo=UTC).timestamp()


def descriptor(**fields: Any) -> ReportDescriptor:
    return ReportDescriptor.model_validate({"payloadType": "USAGE", **fields})


def test_the_user_guides_report_timings() -> None:
    assert schedule(descriptor(), 4) == [(0, [0, 1, 2, 3])]  # defaults: once, at the end
    # numIntervals up to and including startInterval (historical), once
    assert schedule(descriptor(startInterval=1, numIntervals=3), 5) == [(0, [0, 1])]
    periodic = schedule(descriptor(startInterval=1, numIntervals=2, frequency=2, repeat=3), 6)
    assert periodic == [(0, [0, 1]), (1, [2, 3]), (2, [4, 5])]
    each = schedule(descriptor(startInterval=0, numIntervals=1, frequency=1, repeat=-1), 3)
    assert each == [(0, [0]), (1, [1]), (2, [2])]
    assert schedule(descriptor(historical=False), 3) == []


def row(status: str = "opted-in", kinds: list[str] | None = None, cancelled: bool = False
        ) -> EventRow:
    intervals = tuple(RequestInterval(start_s=T0 + 600.0 * k, duration_s=600.0,
                                      payload=900.0, level_kw=900.0, level_kind="setpoint",
                                      reduce_kw=250.0, baseline_kw=1150.0, interval_id=k)
                      for k in range(3))
    event = OadrEvent(event_id="e1", modification_number=0,
                      status="cancelled" if cancelled else "far",
                      signal_name="DISPATCH_SETPOINT", signal_type="KW", intervals=intervals,
                      start_s=T0, duration_s=1800.0, response_required=True)
    source = {"event": {"id": "e1", "programID": "p1", "intervals": [], "reportDescriptors": [
        {"payloadType": k, "startInterval": 0, "numIntervals": 1, "frequency": 1,
         "repeat": -1} for k in kinds or []]}, "program": {"id": "p1", "programName": "DR"}}
    return EventRow(event_id="e1", modification_number=0, received_s=T0 - 900.0,
                    request_id=None, status=status, deadline_s=T0, event=event,
                    refused_reason=None, preview={"pieces": []}, preview_text="",
                    source=source)


def said(opt_type: str, commit_kw: float | None) -> Response:
    return Response(id=1, event_id="e1", modification_number=0, opt_type=opt_type,
                    commit_kw=commit_kw, who="alice", automatic=False, reason="manager",
                    plan_version=1, decided_s=T0 - 800.0, sent_s=None, error=None)


def test_the_answer_is_a_report_of_what_is_committed_per_interval() -> None:
    body = answer_report(row(), said("optIn", 200.0), "campus-ven", "ucr-campus")
    assert body is not None and body["eventID"] == "e1" and body["clientName"] == "campus-ven"
    intervals = body["resources"][0]["intervals"]
    assert [i["id"] for i in intervals] == [0, 1, 2]
    assert intervals[0]["payloads"] == [
        {"type": "LOAD_SHED_DELTA_AVAILABLE", "values": [200.0]},
        {"type": "OPERATING_STATE", "values": ["RUNNING_CURTAILED"]}]
    assert intervals[1]["intervalPeriod"] == {"start": "2026-07-15T23:10:00Z",
                                              "duration": "PT600S"}
    out = answer_report(row(kinds=["OPERATING_STATE"]), said("optOut", None), "c", "r")
    assert out is not None and out["resources"][0]["intervals"][0]["payloads"] == [
        {"type": "OPERATING_STATE", "values": ["RUNNING_OPTED_OUT"]}]  # only what is asked
    assert answer_report(row(cancelled=True), said("optIn", None), "c", "r") is None


def meter(at: float, kw: float, complete: bool = True) -> CampusMeter:
    return CampusMeter(sender="meter", seq=0, tick=0, campus_time_s=0.0, wall_time_s=at,
                       power_kw=kw, buildings=6, complete=complete)


def test_usage_from_the_meter_with_its_data_quality() -> None:
    samples = MeterSamples()
    for k in range(600):  # interval 0 fully covered at 900 kW, interval 1 half at 1000 kW
        samples.add(meter(T0 + k, 900.0))
    for k in range(300):
        samples.add(meter(T0 + 600.0 + k, 1000.0))
    samples.add(meter(T0 + 950.0, 5.0, complete=False))  # misses buildings: not the load
    the_row = row(kinds=["USAGE", "BASELINE"])
    assert the_row.event is not None
    due, refused = due_reports(the_row, the_row.event)
    assert refused == [] and [d.key for d in due[:3]] == ["e1/0:USAGE/0", "e1/0:USAGE/1",
                                                          "e1/0:USAGE/2"]
    values = []
    for report in due[:3]:
        body = meter_report(report, the_row, samples, lambda a, b: None, True, "c", "campus")
        values.append(body["resources"][0]["intervals"][0]["payloads"])
    assert values[0] == [{"type": "USAGE", "values": [150.0]}]  # 900 kW for 10 min
    assert values[1][0]["values"][0] == pytest.approx(1000.0 / 6, rel=1e-3)
    assert values[1][1] == {"type": "DATA_QUALITY", "values": ["ESTIMATED"]}
    assert values[2] == [{"type": "USAGE", "values": [0.0]},
                         {"type": "DATA_QUALITY", "values": ["MISSING"]}]
    baseline = meter_report(due[3], the_row, samples, lambda a, b: None, True, "c", "campus")
    assert baseline["resources"][0]["intervals"][0]["payloads"] == [
        {"type": "BASELINE", "values": [1150.0]}]  # the baseline the setpoint was resolved on
