"""The part of the OpenADR 3.1 OpenAPI specification the VEN reads and writes, as pydantic models.

Objects from the VTN are validated with these models and may carry more than we model
(``extra="ignore"``: a 3.1 VTN adds properties a 3.0 one lacks); what we send is built with
them and forbids anything else.  Names follow the specification's JSON (camelCase, and
``programID``/``eventID``/``tokenURL`` as the specification spells them).  Durations are
ISO 8601 (``PT1H``; ``P9999Y`` means "infinity", see the User Guide 7.3).
"""

from __future__ import annotations

import math
import re
from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field
from pydantic.alias_generators import to_camel

DURATION = re.compile(r"^(-?)P(?=\d|T\d)(?:(\d+)Y)?(?:(\d+)M)?(?:(\d+)([DW]))?"
                      r"(?:T(?:(\d+)H)?(?:(\d+)M)?(?:(\d+(?:\.\d+)?)S)?)?$")
INFINITE_YEARS = 9999  # "P9999Y": the specification's infinity
NOW = datetime(1, 1, 1).date()  # "0001-01-01": the specification's "now" (User Guide 7.3)


def duration_s(text: str) -> float:
    """An ISO 8601 duration in seconds (``math.inf`` for P9999Y); ValueError if malformed.
    A year is 365 days and a month 30 (the User Guide advises against months)."""
    m = DURATION.match(text)
    if m is None:
        raise ValueError(f"not an ISO 8601 duration: {text!r}")
    sign, years, months, days, unit, hours, minutes, seconds = m.groups()
    if years is not None and int(years) >= INFINITE_YEARS:
        return -math.inf if sign else math.inf
    total = (int(years or 0) * 365 + int(months or 0) * 30) * 86400.0
    total += int(days or 0) * (7 if unit == "W" else 1) * 86400.0
    total += int(hours or 0) * 3600.0 + int(minutes or 0) * 60.0 + float(seconds or 0)
    return -total if sign else total


def iso_duration(seconds: float) -> str:
    """Seconds as an ISO 8601 duration (``PT600S``; milliseconds kept)."""
    return f"PT{round(seconds, 3):g}S"


class Received(BaseModel):
    model_config = ConfigDict(extra="ignore", frozen=True, alias_generator=to_camel,
                              populate_by_name=True, allow_inf_nan=False)


class Sent(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, alias_generator=to_camel,
                              populate_by_name=True, allow_inf_nan=False)

    def body(self) -> dict[str, Any]:
        return self.model_dump(by_alias=True, exclude_none=True, mode="json")


class IntervalPeriod(Received):
    start: datetime | None = None
    duration: str | None = None
    randomize_start: str | None = None


class ValuesMap(Received):
    type: str = Field(min_length=1, max_length=128)
    values: list[Any]


class Interval(Received):
    id: int
    interval_period: IntervalPeriod | None = None
    payloads: list[ValuesMap]


class EventPayloadDescriptor(Received):
    payload_type: str = Field(min_length=1, max_length=128)
    units: str | None = None
    currency: str | None = None


class ReportDescriptor(Received):
    payload_type: str = Field(min_length=1, max_length=128)
    reading_type: str | None = None
    units: str | None = None
    aggregate: bool = False
    start_interval: int = -1
    num_intervals: int = -1
    historical: bool = True
    frequency: int = -1
    repeat: int = 1
    report_intervals: str = "INTERVALS"


class Program(Received):
    id: str = Field(min_length=1, max_length=128)
    program_name: str = Field(min_length=1, max_length=128)
    payload_descriptors: list[dict[str, Any]] | None = None

    def report_payload_types(self) -> set[str]:
        return {str(d.get("payloadType")) for d in self.payload_descriptors or []
                if d.get("objectType") == "REPORT_PAYLOAD_DESCRIPTOR"}

    def event_descriptors(self) -> list[EventPayloadDescriptor]:
        return [EventPayloadDescriptor.model_validate(d) for d in self.payload_descriptors or []
                if d.get("objectType") != "REPORT_PAYLOAD_DESCRIPTOR"]


class Event(Received):
    id: str = Field(min_length=1, max_length=128)
    program_id: str = Field(alias="programID", min_length=1, max_length=128)
    event_name: str | None = None
    modification_date_time: datetime | None = None
    priority: int | None = None
    duration: str | None = None
    report_descriptors: list[ReportDescriptor] | None = None
    payload_descriptors: list[EventPayloadDescriptor] | None = None
    interval_period: IntervalPeriod | None = None
    intervals: list[Interval] = Field(default_factory=list)


class Notification(Received):
    object_type: str
    operation: str
    object: dict[str, Any]


class TokenResponse(Received):
    access_token: str = Field(alias="access_token", min_length=1, max_length=4096)
    token_type: str = Field(alias="token_type")
    expires_in: int | None = Field(default=None, alias="expires_in")


class AuthServerInfo(Received):
    token_url: str = Field(alias="tokenURL", min_length=2)


# what the VEN sends ------------------------------------------------------------------------

class SentPeriod(Sent):
    start: datetime
    duration: str


class SentValues(Sent):
    type: str
    values: list[float | int | str | bool]


class SentInterval(Sent):
    id: int
    interval_period: SentPeriod | None = None
    payloads: list[SentValues]


class ReportPayloadDescriptor(Sent):
    object_type: Literal["REPORT_PAYLOAD_DESCRIPTOR"] = "REPORT_PAYLOAD_DESCRIPTOR"
    payload_type: str
    reading_type: str | None = None
    units: str | None = None


class ReportResource(Sent):
    resource_name: str = Field(min_length=1, max_length=128)
    interval_period: SentPeriod | None = None
    intervals: list[SentInterval]


class ReportRequest(Sent):
    """``reportRequest``: what ``POST /reports`` takes."""

    event_id: str = Field(alias="eventID")
    client_name: str = Field(min_length=1, max_length=128)
    report_name: str | None = None
    payload_descriptors: list[ReportPayloadDescriptor] | None = None
    resources: list[ReportResource]


class ObjectOperation(Sent):
    objects: list[Literal["PROGRAM", "EVENT", "REPORT", "SUBSCRIPTION", "VEN", "RESOURCE"]]
    operations: list[Literal["CREATE", "UPDATE", "DELETE"]]
    callback_url: str = Field(min_length=2, max_length=8000)
    bearer_token: str | None = None


class SubscriptionRequest(Sent):
    client_name: str = Field(min_length=1, max_length=128)
    program_id: str | None = Field(default=None, alias="programID")
    object_operations: list[ObjectOperation]
