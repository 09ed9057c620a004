"""OpenADR signals → kW: LOAD_DISPATCH deltas in their unit, SIMPLE levels, and refusals."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta
from typing import Any

import pytest
from numpy.testing import assert_allclose

from leader_console.openadr.signals import EventRefusedError, SignalConfig, parse_event

T0 = datetime(2026, 7, 1, 23, 0, tzinfo=UTC)


def raw_event(name: str = "LOAD_DISPATCH", kind: str = "delta",
              payloads: tuple[Any, ...] = (-300.0,), measurement: dict[str, Any] | None = None,
              status: str = "far") -> dict[str, Any]:
    intervals = [{"dtstart": T0 + timedelta(minutes=30 * k), "duration": timedelta(minutes=30),
                  "uid": k, "signal_payload": p} for k, p in enumerate(payloads)]
    signal: dict[str, Any] = {"intervals": intervals, "signal_name": name, "signal_type": kind,
                              "signal_id": "s1"}
    if measurement is not None:
        signal["measurement"] = measurement
    return {"event_descriptor": {"event_id": "E1", "modification_number": 2,
                                 "event_status": status, "market_context": "oadr://dr"},
            "active_period": {"dtstart": T0, "duration": timedelta(minutes=30 * len(payloads))},
            "event_signals": [signal], "response_required": "always"}


def test_load_dispatch_delta_is_a_reduction_in_kw() -> None:
    event = parse_event(raw_event(payloads=(-300.0, -100.0)), SignalConfig())
    assert event.event_id == "E1" and event.modification_number == 2
    assert [i.reduce_kw for i in event.intervals] == [300.0, 100.0]
    assert_allclose([i.start_s for i in event.intervals], [T0.timestamp(), T0.timestamp() + 1800])
    assert event.duration_s == 3600.0 and event.peak_kw == 300.0 and event.response_required


@pytest.mark.parametrize(("scale", "payload", "kw"), [("none", -250e3, 250.0), ("k", -250.0, 250.0),
                                                     ("M", -0.25, 250.0)])
def test_load_dispatch_units(scale: str, payload: float, kw: float) -> None:
    measurement = {"name": "realPower", "unit": "W", "scale": scale, "description": "RealPower"}
    event = parse_event(raw_event(payloads=(payload,), measurement=measurement), SignalConfig())
    assert_allclose(event.intervals[0].reduce_kw, kw)


def test_simple_levels_map_to_configured_kw() -> None:
    config = SignalConfig(simple_levels_kw=(0.0, 50.0, 150.0, 400.0))
    event = parse_event(raw_event("SIMPLE", "level", (1, 3, 0)), config)
    assert [i.reduce_kw for i in event.intervals] == [50.0, 400.0, 0.0]


@pytest.mark.parametrize(("raw", "reason"), [
    (raw_event(payloads=(200.0,)), "more load"),
    (raw_event("SIMPLE", "level", (9,)), "SIMPLE level must be"),
    (raw_event(payloads=(float("nan"),)), "finite number"),
    (raw_event(payloads=("x",)), "finite number"),
    (raw_event("ELECTRICITY_PRICE", "price", (0.3,)), "not supported"),
    (raw_event("LOAD_DISPATCH", "level", (1,)), "not supported"),
    (raw_event(measurement={"unit": "A", "scale": "none"}), "power in W"),
    ({"event_descriptor": {}}, "malformed event"),
])
def test_unusable_events_are_refused_with_the_reason(raw: dict[str, Any], reason: str) -> None:
    with pytest.raises(EventRefusedError, match=reason):
        parse_event(raw, SignalConfig())


def test_overlapping_intervals_are_refused() -> None:
    raw = raw_event(payloads=(-300.0, -100.0))
    raw["event_signals"][0]["intervals"][1]["dtstart"] = T0 + timedelta(minutes=10)
    with pytest.raises(EventRefusedError, match="overlapping"):
        parse_event(raw, SignalConfig())


def test_simple_levels_must_start_at_zero() -> None:
    with pytest.raises(ValueError, match="level 0 must be 0 kW"):
        SignalConfig(simple_levels_kw=(10.0, 50.0, 150.0, 400.0))


def test_response_deadline_is_the_start_or_the_next_change() -> None:
    from leader_console.openadr.signals import response_deadline
    event = parse_event(raw_event(payloads=(-300.0, -100.0)), SignalConfig())
    start = T0.timestamp()
    assert response_deadline(event, start - 3600) == start
    assert response_deadline(event, start - 3600, before_s=600) == start - 600
    assert response_deadline(event, start + 60) == start + 1800  # a running event's next edge
    assert response_deadline(event, start + 7200) == start + 7200  # nothing left: now
