"""OpenADR 3 reports: the manager's answer, and what the event's report descriptors ask.

**The answer.**  OpenADR 3 has no opt-in message: a VEN tells the VTN what it will do with a
report on the event (User Guide 6.6, "Load shed": before the event, the load shed it will
deliver).  The answer report carries, for every interval of the event (by its id), the
answer payloads the event's report descriptors or the program's report payload descriptors
name, of

* ``LOAD_SHED_DELTA_AVAILABLE`` (readingType ``FORECAST``, KW): the kW committed in that
  interval — the request capped at ``--commit``, 0 for an opt-out;
* ``OPERATING_STATE``: ``RUNNING_CURTAILED`` (opted in) or ``RUNNING_OPTED_OUT``;

both when neither is named.  A cancelled event (deleted by the VTN) is not answered, nor is
a refused one that asks for no report (a price in a tariff is no request to this campus).

**The campus meter.**  For every report descriptor (``startInterval``, ``numIntervals``,
``frequency``, ``repeat``; User Guide 7.5) of a historical payload the campus meter gives,
a report is due at the end of the last interval it covers (:func:`schedule`): ``USAGE``
(energy, KWH or WH), ``DEMAND`` (power, mean or ``PEAK``, KW or W), ``READING`` (the last
reading), ``BASELINE`` (the campus baseline the reduction is measured from), and
``OPERATING_STATE``.  An interval with readings over less than 90 % of it carries
``DATA_QUALITY`` ``ESTIMATED``; with none, ``MISSING`` (and 0).  Other payload types, and
forecasts other than the answer, are not offered (logged once per event).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from leader_console.openadr.signals import OadrEvent, RequestInterval
from leader_console.openadr.store import EventRow, Response
from leader_console.openadr.v3.models import (
    Event,
    Program,
    ReportDescriptor,
    ReportPayloadDescriptor,
    ReportRequest,
    ReportResource,
    SentInterval,
    SentPeriod,
    SentValues,
    iso_duration,
)
from leader_console.openadr.v3.samples import MeterSamples, Window

ANSWER_TYPES = ("LOAD_SHED_DELTA_AVAILABLE", "OPERATING_STATE")
METER_TYPES = ("USAGE", "DEMAND", "READING", "BASELINE", "OPERATING_STATE")
COVERED = 0.9  # of an interval, below which its value is an estimate
Baseline = Callable[[float, float], float | None]  # wall interval → campus baseline [kW]


def source_event(row: EventRow) -> Event | None:
    try:
        return Event.model_validate((row.source or {}).get("event") or {})
    except ValidationError:
        return None


def source_program(row: EventRow) -> Program | None:
    try:
        return Program.model_validate((row.source or {}).get("program") or {})
    except ValidationError:
        return None


def answer_types(event: Event | None, program: Program | None) -> list[str]:
    named = {d.payload_type for d in (event.report_descriptors or [])} if event else set()
    named |= program.report_payload_types() if program else set()
    return [t for t in ANSWER_TYPES if t in named] or list(ANSWER_TYPES)


def _period(interval: RequestInterval) -> SentPeriod:
    return SentPeriod(start=interval.start_s, duration=iso_duration(interval.duration_s))


def answer_report(row: EventRow | None, response: Response, client_name: str,
                  resource: str) -> dict[str, Any] | None:
    """The body of ``POST /reports`` that answers ``row``; None for a cancellation."""
    if row is None or (row.event is not None and row.event.status == "cancelled"):
        return None
    event, program = source_event(row), source_program(row)
    kinds = answer_types(event, program)
    opted_in = response.opt_type == "optIn"
    cap = float("inf") if response.commit_kw is None else response.commit_kw
    periods: list[tuple[int, SentPeriod | None, float]] = []
    if row.event is not None:
        periods = [(i.interval_id if i.interval_id is not None else k, _period(i),
                    min(i.shed_kw, cap) if opted_in else 0.0)
                   for k, i in enumerate(row.event.intervals)]
    elif event is not None and (event.report_descriptors or (
            program is not None and program.report_payload_types())):
        # refused, in a program that wants reports: every interval, nothing committed
        periods = [(i.id, None, 0.0) for i in event.intervals] or [(0, None, 0.0)]
    else:
        return None
    state = "RUNNING_CURTAILED" if opted_in else "RUNNING_OPTED_OUT"
    intervals = [SentInterval(id=k, interval_period=period, payloads=[
        SentValues(type=t, values=[round(kw, 3)] if t == "LOAD_SHED_DELTA_AVAILABLE" else
                   [state]) for t in kinds]) for k, period, kw in periods]
    descriptors = [ReportPayloadDescriptor(
        payload_type=t, **({"reading_type": "FORECAST", "units": "KW"}
                           if t == "LOAD_SHED_DELTA_AVAILABLE" else {})) for t in kinds]
    return ReportRequest(
        event_id=row.event_id, client_name=client_name,
        report_name=f"{client_name}-answer-{row.event_id}-{row.modification_number}",
        payload_descriptors=descriptors,
        resources=[ReportResource(resource_name=resource, intervals=intervals)]).body()


# the campus meter's reports ------------------------------------------------------------------

@dataclass(frozen=True)
class DueReport:
    key: str  # unique per event, descriptor and repetition: each is made once
    descriptor: ReportDescriptor
    due_s: float  # wall: the end of the last interval it covers
    intervals: tuple[RequestInterval, ...]


def schedule(descriptor: ReportDescriptor, n: int) -> list[tuple[int, list[int]]]:
    """(repetition k, indices of the intervals it covers) of a historical descriptor over
    ``n`` intervals: report k ends at interval ``startInterval + k·frequency`` (the last if
    -1) and covers ``numIntervals`` (-1: all) up to it; ``frequency`` -1 is ``numIntervals``,
    0 (ad hoc) every interval; ``repeat`` -1 until the intervals run out."""
    if not descriptor.historical or n == 0:
        return []
    first = n - 1 if descriptor.start_interval < 0 else descriptor.start_interval
    count = first + 1 if descriptor.num_intervals < 0 else max(descriptor.num_intervals, 1)
    step = count if descriptor.frequency < 0 else max(descriptor.frequency, 1)
    out: list[tuple[int, list[int]]] = []
    last = first
    while last < n and (descriptor.repeat < 0 or len(out) < descriptor.repeat):
        out.append((len(out), list(range(max(0, last - count + 1), last + 1))))
        last += step
    return out


def due_reports(row: EventRow, event: OadrEvent) -> tuple[list[DueReport], list[str]]:
    """The meter reports the event asks for, and the payload types it asks that we cannot
    give."""
    source = source_event(row)
    due: list[DueReport] = []
    refused: list[str] = []
    for d, descriptor in enumerate(source.report_descriptors or [] if source else []):
        kind = descriptor.payload_type
        if kind in ANSWER_TYPES and not descriptor.historical:
            continue  # the answer report carries it
        if kind not in METER_TYPES or not descriptor.historical:
            refused.append(kind if descriptor.historical else f"{kind} forecast")
            continue
        for k, covered in schedule(descriptor, len(event.intervals)):
            chosen = tuple(event.intervals[i] for i in covered)
            due.append(DueReport(f"{row.event_id}/{d}:{kind}/{k}", descriptor,
                                 chosen[-1].end_s, chosen))
    return due, refused


def _value(kind: str, descriptor: ReportDescriptor, window: Window | None,
           interval: RequestInterval, baseline_kw: float | None, opted_in: bool
           ) -> tuple[float | str, str | None]:
    """(value, units) of one payload over one interval."""
    units = (descriptor.units or "").upper()
    hours = interval.duration_s / 3600.0
    if kind == "OPERATING_STATE":
        return ("RUNNING_CURTAILED" if opted_in and interval.shed_kw > 0 else "NORMAL"), None
    if kind == "BASELINE":
        kw = baseline_kw or 0.0
        return (round(kw * hours, 4), "KWH") if units == "KWH" else (round(kw, 3), "KW")
    if window is None:
        return 0.0, descriptor.units or ("KWH" if kind == "USAGE" else "KW")
    if kind == "USAGE":
        energy = window.mean_kw * hours
        return (round(energy * 1e3, 1), "WH") if units == "WH" else (round(energy, 4), "KWH")
    kw = window.last_kw if kind == "READING" else (
        window.peak_kw if descriptor.reading_type == "PEAK" else window.mean_kw)
    return (round(kw * 1e3, 1), "W") if units == "W" else (round(kw, 3), "KW")


def meter_report(due: DueReport, row: EventRow, samples: MeterSamples, baseline: Baseline,
                 opted_in: bool, client_name: str, resource: str) -> dict[str, Any]:
    """The body of ``POST /reports`` for one due report, from the meter readings."""
    kind, descriptor = due.descriptor.payload_type, due.descriptor
    intervals, units = [], None
    for interval in due.intervals:
        window = samples.window(interval.start_s, interval.end_s)
        base = interval.baseline_kw if interval.baseline_kw is not None else baseline(
            interval.start_s, interval.end_s)
        value, units = _value(kind, descriptor, window, interval, base, opted_in)
        payloads = [SentValues(type=kind, values=[value])]
        if kind in ("USAGE", "DEMAND", "READING") and (window is None
                                                       or window.coverage < COVERED):
            payloads.append(SentValues(type="DATA_QUALITY", values=[
                "MISSING" if window is None else "ESTIMATED"]))
        intervals.append(SentInterval(id=interval.interval_id or 0,
                                      interval_period=_period(interval), payloads=payloads))
    return ReportRequest(
        event_id=row.event_id, client_name=client_name,
        report_name=f"{client_name}-{due.key.replace('/', '-').replace(':', '-')}",
        payload_descriptors=[ReportPayloadDescriptor(
            payload_type=kind, reading_type=descriptor.reading_type or "DIRECT_READ",
            units=units)],
        resources=[ReportResource(resource_name=resource, intervals=intervals)]).body()
