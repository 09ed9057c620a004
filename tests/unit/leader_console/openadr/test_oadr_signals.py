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


CAMPUS_CAPACITY_KW = 2650.0  # the embedded campus: the sum of n·P_rated


def test_load_control_capacity_is_an_import_limit_of_the_campus_capacity() -> None:
    event = parse_event(raw_event("LOAD_CONTROL", "x-loadControlCapacity", (0.3, 1.0)),
                        SignalConfig(), CAMPUS_CAPACITY_KW)
    first, second = event.intervals
    assert first.level_kind == "limit" and first.level_kw == pytest.approx(795.0)
    assert second.level_kw == pytest.approx(2650.0) and not event.resolved
    resolved = event.against_baseline(lambda start, end, kind: 1036.5)
    assert [i.reduce_kw for i in resolved.intervals] == [pytest.approx(241.5), 0.0]
    assert "limit 795 kW (shed 241.5 kW of 1036.5 kW)" in resolved.describe()


def test_load_control_level_offsets_map_by_the_programs_table() -> None:
    config = SignalConfig(load_control_level_offsets_kw={"0": 0.0, "-1": 120.0, "-2": 250.0})
    event = parse_event(raw_event("LOAD_CONTROL", "x-loadControlLevelOffset", (-1, -2, 0)),
                        config)
    assert [i.reduce_kw for i in event.intervals] == [120.0, 250.0, 0.0]
    with pytest.raises(EventRefusedError, match="-3 is not in"):
        parse_event(raw_event("LOAD_CONTROL", "x-loadControlLevelOffset", (-3,)), config)
    with pytest.raises(EventRefusedError, match="only by the program's table"):
        parse_event(raw_event("LOAD_CONTROL", "x-loadControlLevelOffset", (-1,)),
                    SignalConfig())
    with pytest.raises(ValueError, match="an integer expected"):
        SignalConfig(load_control_level_offsets_kw={"one": 10.0})
    with pytest.raises(ValueError, match="level 0 is normal"):
        SignalConfig(load_control_level_offsets_kw={"0": 10.0})


def test_load_control_percent_offset_is_a_share_of_the_baseline() -> None:
    event = parse_event(raw_event("LOAD_CONTROL", "x-loadControlPercentOffset", (-20.0, 0.0)),
                        SignalConfig())
    assert event.intervals[0].share == pytest.approx(0.2)
    assert event.intervals[1].reduce_kw == 0.0
    resolved = event.against_baseline(lambda start, end, kind: 1000.0 if kind == "share"
                                      else float("nan"))
    assert [i.reduce_kw for i in resolved.intervals] == [200.0, 0.0]


@pytest.mark.parametrize(("kind", "payload", "reason"), [
    ("x-loadControlCapacity", 1.5, "must be 0.0 to 1.0"),
    ("x-loadControlLevelOffset", 0.5, "an integer level"),
    ("x-loadControlPercentOffset", 10.0, "more load"),
    ("x-loadControlPercentOffset", -150.0, "below -100"),
    ("x-loadControlSetpoint", 22.0, "device setpoint"),
    ("delta", -100.0, "LOAD_CONTROL/delta not supported"),
])
def test_load_control_that_is_no_campus_power_is_refused(kind: str, payload: float,
                                                         reason: str) -> None:
    with pytest.raises(EventRefusedError, match=reason):
        parse_event(raw_event("LOAD_CONTROL", kind, (payload,)), SignalConfig(),
                    CAMPUS_CAPACITY_KW)


def test_capacity_without_the_campus_capacity_is_refused() -> None:
    with pytest.raises(EventRefusedError, match="capacity is unknown"):
        parse_event(raw_event("LOAD_CONTROL", "x-loadControlCapacity", (0.5,)), SignalConfig())


@pytest.mark.parametrize(("flag", "test"), [(True, True), (False, False), ("false", False),
                                            ("comms check", True), (None, False)])
def test_the_test_event_flag_is_kept(flag: Any, test: bool) -> None:
    raw = raw_event()
    if flag is not None:
        raw["event_descriptor"]["test_event"] = flag
    event = parse_event(raw, SignalConfig())
    assert event.test_event is test
    assert event.describe().startswith("test event" if test else "event")


def test_response_required_never_is_kept() -> None:
    raw = raw_event()
    raw["response_required"] = "never"
    event = parse_event(raw, SignalConfig())
    assert not event.response_required and "no response asked" in event.describe()
    assert parse_event(raw_event(), SignalConfig()).response_required
