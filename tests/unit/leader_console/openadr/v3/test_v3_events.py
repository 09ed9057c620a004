"""OpenADR 3 events → the VEN's request: what is mapped, what is refused and why."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from typing import Any

import pytest

from leader_console.openadr.signals import EventRefusedError, SignalConfig
from leader_console.openadr.v3.events import content, is_cancellation, parse_event
from leader_console.openadr.v3.models import EventPayloadDescriptor, duration_s

T0 = datetime(2026, 7, 15, 23, 0, tzinfo=UTC).timestamp()
LEVELS = SignalConfig(simple_levels_kw=(0.0, 100.0, 300.0, 500.0))


def event(kind: str = "DISPATCH_SETPOINT", values: list[Any] | None = None, n: int = 2,
          units: str | None = "KW", **extra: Any) -> dict[str, Any]:
    body: dict[str, Any] = {
        "id": "e1", "programID": "p1", "createdDateTime": "2026-07-15T20:00:00Z",
        "modificationDateTime": "2026-07-15T20:00:00Z",
        "intervalPeriod": {"start": "2026-07-15T23:00:00Z", "duration": "PT30M"},
        "intervals": [{"id": 10 + k, "payloads": [{"type": kind, "values": values or [900]}]}
                      for k in range(n)]}
    if units is not None:
        body["payloadDescriptors"] = [{"objectType": "EVENT_PAYLOAD_DESCRIPTOR",
                                       "payloadType": kind, "units": units}]
    return {**body, **extra}


def parse(raw: dict[str, Any], program: list[EventPayloadDescriptor] | None = None,
          first_seen: float = T0 - 600.0) -> Any:
    return parse_event(raw, program or [], "DR", LEVELS, 0, first_seen, T0 - 600.0)


def test_a_dispatch_setpoint_asks_a_campus_power_resolved_against_the_baseline() -> None:
    asked = parse(event())
    assert asked.signal_name == "DISPATCH_SETPOINT" and asked.signal_type == "KW"
    assert [(i.start_s - T0, i.duration_s, i.interval_id) for i in asked.intervals] == [
        (0.0, 1800.0, 10), (1800.0, 1800.0, 11)]  # contiguous after the event's start
    assert not asked.resolved and asked.peak_kw == 0.0
    assert asked.status == "near"
    resolved = asked.against_baseline(lambda a, b, kind: 1150.0 if kind == "setpoint" else 0)
    assert [i.reduce_kw for i in resolved.intervals] == [250.0, 250.0]
    assert resolved.peak_kw == 250.0 and "setpoint 900 kW (shed 250 kW of 1150 kW)" in \
        resolved.describe()
    above = asked.against_baseline(lambda a, b, kind: 800.0)  # never asks for more load
    assert [i.reduce_kw for i in above.intervals] == [0.0, 0.0]


def test_a_limit_in_mw_and_simple_levels() -> None:
    limit = parse(event("IMPORT_CAPACITY_LIMIT", [0.9], units="MW"))
    assert limit.intervals[0].level_kw == pytest.approx(900.0)
    assert limit.intervals[0].level_kind == "limit"
    simple = parse(event("SIMPLE", [2], units=None))
    assert [i.reduce_kw for i in simple.intervals] == [300.0, 300.0] and simple.resolved
    # the program's descriptor gives the units when the event has none
    watts = parse(event(units=None), [EventPayloadDescriptor(payload_type="DISPATCH_SETPOINT",
                                                             units="W")])
    assert watts.intervals[0].level_kw == pytest.approx(0.9)


@pytest.mark.parametrize(("raw", "reason"), [
    (event("PRICE", [0.31]), "no load change to commit to"),
    ({**event(), "intervals": [{"id": 0, "payloads": [
        {"type": "SIMPLE", "values": [1]}, {"type": "DISPATCH_SETPOINT", "values": [9]}]}]},
     "exactly one of"),
    (event(units="KWH"), r"power \(KW, W or MW\) expected"),
    (event(values=[900, 800]), "one value expected"),
    (event(values=[-5]), "a finite number >= 0"),
    (event("SIMPLE", [4], units=None), "SIMPLE level must be 0, 1, 2 or 3"),
    ({**event(), "intervalPeriod": {"start": "2026-07-15T23:00:00Z", "duration": "P9999Y"}},
     "open-ended"),
    ({**event(), "duration": "PT3H"}, "looping or cut"),
    ({**event(), "intervalPeriod": {"start": "2026-07-15T23:00:00Z", "duration": "1 hour"}},
     "not an ISO 8601 duration"),
    ({"id": "e1", "intervals": []}, "malformed event: programID"),
])
def test_what_cannot_be_honoured_is_refused_with_the_reason(raw: dict[str, Any],
                                                             reason: str) -> None:
    with pytest.raises(EventRefusedError, match=reason):
        parse(raw)


def test_now_is_when_first_seen_and_metadata_is_not_a_modification() -> None:
    now = {**event(), "intervalPeriod": {"start": "0001-01-01T00:00:00", "duration": "PT10M"}}
    first = parse(now, first_seen=T0 + 5.0)
    again = parse(now, first_seen=T0 + 5.0)
    assert first.start_s == again.start_s == T0 + 5.0
    assert content(event()) == content({**event(), "modificationDateTime": "2026-07-16T00:00Z"})
    assert content(event()) != content(event(values=[800]))
    assert is_cancellation({**event(), "intervalPeriod": {"start": "0001-01-01",
                                                          "duration": "PT0S"}})
    assert not is_cancellation(event())


def test_iso_durations() -> None:
    assert duration_s("PT1H30M") == 5400.0 and duration_s("P1W") == 7 * 86400.0
    assert duration_s("PT0.5S") == 0.5 and math.isinf(duration_s("P9999Y"))
    with pytest.raises(ValueError):
        duration_s("P")
