"""An OpenADR 3 event → what the campus is asked to shed (the VEN's :class:`OadrEvent`).

The payload types that mean a load change are mapped; every other event is refused with the
reason (:class:`EventRefusedError`), never guessed:

* ``DISPATCH_SETPOINT``: the campus power asked, in the units of the event's (or the
  program's) payload descriptor (KW, W or MW; KW if none is given); the reduction is the
  campus baseline's excess over it, resolved at the preview (``OadrEvent.against_baseline``);
* ``IMPORT_CAPACITY_LIMIT``: the most the campus may import; likewise, against the baseline's
  peak over the interval, so the campus stays under the limit throughout;
* ``SIMPLE``: levels 0–3 through the policy's level table, as 2.0b's SIMPLE.

Other payloads beside one of these (a PRICE, a GHG value, an ALERT text) are ignored; an
event with none of these, or with two of them, is refused.  Times follow the User Guide 7.3:
an interval without a period of its own starts where the previous one ended and lasts the
event's default duration; a start of 0001-01-01 means "now" (the time the VEN first saw the
event, so that re-reading it does not move it); a duration of P9999Y (open-ended),
``event.duration`` looping the intervals, and a payload of more than one value are refused:
the leader's plan needs a known end and one level per interval.
"""

from __future__ import annotations

import itertools
import math
from datetime import UTC, datetime
from typing import Any

from pydantic import ValidationError

from leader_console.openadr.signals import (
    EventRefusedError,
    OadrEvent,
    RequestInterval,
    SignalConfig,
)
from leader_console.openadr.v3.models import NOW, Event, EventPayloadDescriptor, duration_s

LEVELS = {"DISPATCH_SETPOINT": "setpoint", "IMPORT_CAPACITY_LIMIT": "limit"}
LOAD_CHANGES = (*LEVELS, "SIMPLE")
KW_PER_UNIT = {"KW": 1.0, "W": 1e-3, "MW": 1e3}  # KW is the specification's; W, MW private
NEAR_S = 3600.0  # an event starting within this is "near" (2.0b's statuses, for status)


def _validation_problem(exc: ValidationError) -> str:
    first = exc.errors()[0]
    return f"{'.'.join(str(p) for p in first['loc'])}: {first['msg']}"


def validated(raw: dict[str, Any]) -> Event:
    try:
        return Event.model_validate(raw)
    except ValidationError as exc:
        raise EventRefusedError(f"malformed event: {_validation_problem(exc)}") from None


def load_change(event: Event) -> str:
    """The one load-change payload type the event carries."""
    found = sorted({p.type for i in event.intervals for p in i.payloads} & set(LOAD_CHANGES))
    if len(found) != 1:
        kinds = sorted({p.type for i in event.intervals for p in i.payloads})
        raise EventRefusedError(
            f"intervals: exactly one of {', '.join(LOAD_CHANGES)} expected, got "
            f"{', '.join(kinds) or 'no payload'}" + ("" if found else
                                                     " (no load change to commit to)"))
    return found[0]


def kw_per_unit(kind: str, descriptors: list[EventPayloadDescriptor]) -> float:
    units = next((d.units for d in descriptors if d.payload_type == kind), None)
    if units is None:
        return 1.0
    if units.upper() not in KW_PER_UNIT:
        raise EventRefusedError(f"payloadDescriptors[{kind}].units: power (KW, W or MW) "
                                f"expected, got {units!r}")
    return KW_PER_UNIT[units.upper()]


def _start(own: datetime | None, default: datetime | None, previous_end: float | None,
           first_seen_s: float, where: str) -> float:
    """An interval's start: its own, else the previous interval's end, else the event's
    default start; "0001-01-01" (or none at all) is "now", the time the event was first seen."""
    value = own if own is not None and own.date() != NOW else None
    if value is None and previous_end is not None:
        return previous_end
    if value is None:
        value = default if default is not None and default.date() != NOW else None
    if value is None:
        return first_seen_s
    if value.tzinfo is None:
        raise EventRefusedError(f"{where}.start: a time with an offset expected (RFC 3339)")
    return value.timestamp()


def _duration(text: str | None, where: str) -> float:
    try:
        seconds = duration_s(text or "PT0S")
    except ValueError as exc:
        raise EventRefusedError(f"{where}.duration: {exc}") from None
    if math.isinf(seconds):
        raise EventRefusedError(f"{where}.duration: open-ended (P9999Y); the plan needs an end")
    if seconds <= 0:
        raise EventRefusedError(f"{where}.duration: must be positive, got {text!r}")
    return seconds


def _payload(value: list[Any], kind: str, where: str) -> float:
    if len(value) != 1:
        raise EventRefusedError(f"{where}.values: one value expected, got {len(value)}")
    number = value[0]
    if isinstance(number, bool) or not isinstance(number, int | float) \
            or not math.isfinite(number) or number < 0:
        raise EventRefusedError(f"{where}.values[0]: a finite number >= 0 expected, got "
                                f"{number!r}")
    if kind == "SIMPLE" and number not in (0, 1, 2, 3):
        raise EventRefusedError(f"{where}.values[0]: SIMPLE level must be 0, 1, 2 or 3, got "
                                f"{number!r}")
    return float(number)


def intervals(event: Event, kind: str, per_unit: float, levels: SignalConfig,
              first_seen_s: float) -> list[RequestInterval]:
    out: list[RequestInterval] = []
    default = event.interval_period
    for k, interval in enumerate(event.intervals):
        where = f"intervals[{k}]"
        own = interval.interval_period
        start = _start(None if own is None else own.start,
                       None if default is None else default.start,
                       out[-1].end_s if out else None, first_seen_s, f"{where}.intervalPeriod")
        duration = _duration(own.duration if own is not None and own.duration else
                             None if default is None else default.duration,
                             f"{where}.intervalPeriod")
        payload = next(p for p in interval.payloads if p.type == kind) \
            if any(p.type == kind for p in interval.payloads) else None
        if payload is None:
            raise EventRefusedError(f"{where}.payloads: no {kind} payload")
        value = _payload(payload.values, kind, f"{where}.payloads[{kind}]")
        if kind == "SIMPLE":
            out.append(RequestInterval(start_s=start, duration_s=duration, payload=value,
                                       reduce_kw=levels.simple_levels_kw[int(value)],
                                       interval_id=interval.id))
        else:
            out.append(RequestInterval(start_s=start, duration_s=duration, payload=value,
                                       level_kw=value * per_unit, level_kind=LEVELS[kind],
                                       interval_id=interval.id))
    if not out:
        raise EventRefusedError("intervals: no intervals")
    for a, b in itertools.pairwise(out):
        if b.start_s < a.end_s - 1e-6:
            raise EventRefusedError("intervals: overlapping or out of order")
    return out


def status_at(start_s: float, end_s: float, now_s: float) -> str:
    if now_s >= end_s:
        return "completed"
    if now_s >= start_s:
        return "active"
    return "near" if start_s - now_s <= NEAR_S else "far"


def parse_event(raw: dict[str, Any], program_descriptors: list[EventPayloadDescriptor],
                program_name: str, levels: SignalConfig, modification_number: int,
                first_seen_s: float, now_s: float) -> OadrEvent:
    """The VTN's event (JSON) → :class:`OadrEvent`, or :class:`EventRefusedError`."""
    event = validated(raw)
    kind = load_change(event)
    per_unit = kw_per_unit(kind, [*(event.payload_descriptors or []), *program_descriptors])
    asked = intervals(event, kind, per_unit, levels, first_seen_s)
    start, end = asked[0].start_s, asked[-1].end_s
    if event.duration is not None and abs(_duration(event.duration, "event") -
                                          (end - start)) > 1e-3:
        raise EventRefusedError("duration: an event duration other than its intervals' "
                                "(looping or cut intervals) is not supported")
    units = "level" if kind == "SIMPLE" else next(
        (d.units for d in [*(event.payload_descriptors or []), *program_descriptors]
         if d.payload_type == kind and d.units), "KW")
    try:
        return OadrEvent(event_id=event.id, modification_number=modification_number,
                         status=status_at(start, end, now_s), signal_name=kind,
                         signal_type=units, intervals=tuple(asked), start_s=start,
                         duration_s=end - start, response_required=True,
                         market_context=program_name)
    except ValidationError as exc:
        raise EventRefusedError(f"malformed event: {_validation_problem(exc)}") from None


def cancelled(event: OadrEvent, modification_number: int) -> OadrEvent:
    """The stored event as cancelled (deleted by the VTN, or moved to 0001-01-01/PT0S)."""
    return event.model_copy(update={"status": "cancelled",
                                    "modification_number": modification_number})


def is_cancellation(raw: dict[str, Any]) -> bool:
    """User Guide 7.9: an event moved to the beginning of time with no duration."""
    period = raw.get("intervalPeriod") or {}
    return str(period.get("start", "")).startswith("0001-01-01") and \
        period.get("duration") in ("PT0S", "P0D")


def content(raw: dict[str, Any]) -> dict[str, Any]:
    """What an event asks, without the VTN's metadata: two reads that differ only there are
    the same modification."""
    return {k: v for k, v in raw.items() if k not in (
        "id", "createdDateTime", "modificationDateTime", "objectType")}


def utc(unix_s: float) -> datetime:
    return datetime.fromtimestamp(unix_s, UTC)
