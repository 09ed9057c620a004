"""OpenADR 2.0b event signals → what the campus is asked to shed, in kW over wall-clock intervals.

An ``oadrDistributeEvent`` (as openleadr parses it) is validated here, once, into a frozen
:class:`OadrEvent`; anything we cannot honour is refused with a reason (:class:`EventRefusedError`)
rather than guessed. Two signals are understood:

* ``LOAD_DISPATCH``, type ``delta``: the change of load the utility asks for, in W/kW/MW
  (``itemUnits``/``siScaleCode`` of the signal's measurement, kW if none is given). A
  reduction is a negative delta (OpenADR's sign: the change of consumption); a positive delta
  (consume more) is refused: the campus control sheds load only.
* ``SIMPLE``, type ``level``: levels 0–3, mapped to kW by :class:`SignalConfig`.
* ``LOAD_CONTROL``, the types that mean a campus power (:mod:`leader_console.openadr.load_control`):
  a capacity fraction (an import limit), a level offset (by the program's table), a percent
  offset (a share of the baseline).

The descriptor's ``testEvent`` flag and the event's ``responseRequired`` are kept: a test
event is previewed and acknowledged, never committed; a ``never`` event is never answered
(:mod:`leader_console.openadr.work`, :mod:`leader_console.openadr.outbox`).

Times stay in wall-clock unix seconds here; :mod:`leader_console.openadr.plan` maps them to the
campus clock.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from datetime import datetime, timedelta
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from leader_console.openadr.load_control import (
    LOAD_CONTROL,
    MAPPED,
    LoadControlRefusedError,
    load_control_request,
)

SCALES = {"none": 1e-3, "k": 1.0, "M": 1e3}  # W × SCALES → kW (siScaleCode)
SUPPORTED = {("LOAD_DISPATCH", "delta"), ("SIMPLE", "level"),
             *((LOAD_CONTROL, kind) for kind in MAPPED)}


class EventRefusedError(ValueError):
    """An event the VEN cannot honour (the reason is sent to nobody but logged and stored)."""


class SignalConfig(BaseModel):
    """How ``SIMPLE`` levels and ``LOAD_CONTROL`` level offsets map to kW of reduction (the
    utility's program defines them)."""

    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)
    simple_levels_kw: tuple[float, float, float, float] = (0.0, 100.0, 300.0, 500.0)
    # x-loadControlLevelOffset: level (an integer, as a TOML key: "-1", "2") → kW shed
    load_control_level_offsets_kw: dict[str, float] = Field(default_factory=dict)

    @field_validator("simple_levels_kw")
    @classmethod
    def _sane(cls, levels: tuple[float, ...]) -> tuple[float, ...]:
        if any(not math.isfinite(x) or x < 0 for x in levels) or levels[0] != 0.0:
            raise ValueError("levels must be finite, >= 0, and level 0 must be 0 kW")
        return levels

    @field_validator("load_control_level_offsets_kw")
    @classmethod
    def _offsets(cls, table: dict[str, float]) -> dict[str, float]:
        for level, kw in table.items():
            try:
                int(level)
            except ValueError:
                raise ValueError(f"level {level!r}: an integer expected (\"-1\", \"2\")"
                                 ) from None
            if not math.isfinite(kw) or kw < 0:
                raise ValueError(f"level {level}: kW must be finite and >= 0, got {kw!r}")
        if table.get("0", 0.0) != 0.0:
            raise ValueError("level 0 is normal operation: 0 kW")
        return table


class RequestInterval(BaseModel):
    """One interval of the event: from ``start_s`` for ``duration_s``, shed ``reduce_kw``.

    An OpenADR 3 dispatch setpoint or import capacity limit asks for a campus power
    (``level_kw``, ``level_kind``) instead: the reduction is the campus baseline's excess over
    it, known once the campus clock is (:meth:`OadrEvent.against_baseline`, at the preview);
    until then ``reduce_kw`` is None."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    start_s: float  # unix
    duration_s: float = Field(gt=0)
    payload: float  # as sent (delta in the signal's unit, the SIMPLE level, the setpoint)
    reduce_kw: float | None = Field(default=None, ge=0)
    level_kw: float | None = Field(default=None, ge=0)  # the campus power asked / allowed
    share: float | None = Field(default=None, ge=0, le=1)  # of the baseline, to shed
    level_kind: Literal["setpoint", "limit", "share"] | None = None
    baseline_kw: float | None = Field(default=None, ge=0)  # what the reduction is taken from
    interval_id: int | None = None  # OpenADR 3: the event interval's id (reports name it)

    @model_validator(mode="after")
    def _asks_something(self) -> RequestInterval:
        relative = self.level_kind == "share" and self.share is not None
        absolute = self.level_kind in ("setpoint", "limit") and self.level_kw is not None
        if self.reduce_kw is None and not (relative or absolute):
            raise ValueError("an interval needs reduce_kw, or level_kw with its level_kind, "
                             "or a share of the baseline")
        return self

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    @property
    def shed_kw(self) -> float:
        """The reduction asked (0 until an absolute level is resolved against the baseline)."""
        return 0.0 if self.reduce_kw is None else self.reduce_kw

    def against(self, baseline_kw: float) -> RequestInterval:
        """A level resolved against the baseline: shed the baseline's excess over an absolute
        level (never more load), or the share asked of it."""
        if self.level_kind == "share" and self.share is not None:
            shed = self.share * baseline_kw
        elif self.level_kw is not None:
            shed = max(0.0, baseline_kw - self.level_kw)
        else:
            return self
        return self.model_copy(update={"baseline_kw": round(baseline_kw, 3),
                                       "reduce_kw": round(shed, 3)})

    def describe(self) -> str:
        if self.level_kind is None:
            return f"{self.reduce_kw:g} kW for {self.duration_s:g} s"
        asked = f"{(self.share or 0.0) * 100:g} % of the baseline" \
            if self.level_kind == "share" else f"{self.level_kind} {self.level_kw:g} kW"
        shed = "" if self.reduce_kw is None else f" (shed {self.reduce_kw:g} kW of " \
            f"{self.baseline_kw:g} kW)"
        return f"{asked}{shed} for {self.duration_s:g} s"


class OadrEvent(BaseModel):
    """What the VEN keeps of one modification of one event."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    event_id: str = Field(min_length=1)
    modification_number: int = Field(ge=0)
    status: Literal["none", "far", "near", "active", "completed", "cancelled"]
    signal_name: str
    signal_type: str
    intervals: tuple[RequestInterval, ...]
    start_s: float  # unix, of the active period
    duration_s: float = Field(ge=0)
    response_required: bool  # False: the VTN asks no answer (responseRequired "never")
    market_context: str = ""
    test_event: bool = False  # the descriptor's testEvent: acknowledge, never commit

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s

    @property
    def peak_kw(self) -> float:
        return max((i.shed_kw for i in self.intervals), default=0.0)

    @property
    def resolved(self) -> bool:
        """Every interval's reduction is known (absolute levels resolved against a baseline)."""
        return all(i.reduce_kw is not None for i in self.intervals)

    def against_baseline(self, baseline_kw: Callable[[float, float, str], float]
                         ) -> OadrEvent:
        """Absolute levels resolved: ``baseline_kw(start, end, kind)`` is the campus baseline
        over a wall-clock interval (its mean for a setpoint, its peak for a limit)."""
        return self.model_copy(update={"intervals": tuple(
            i.against(baseline_kw(i.start_s, i.end_s, i.level_kind))
            if i.level_kind is not None else i for i in self.intervals)})

    def describe(self) -> str:
        levels = ", ".join(i.describe() for i in self.intervals)
        return (f"{'test ' if self.test_event else ''}event {self.event_id} mod "
                f"{self.modification_number} {self.signal_name}/{self.signal_type} "
                f"({self.status}{'' if self.response_required else ', no response asked'}): "
                f"{levels}")


def _seconds(value: Any, where: str) -> float:
    if isinstance(value, timedelta):
        return value.total_seconds()
    raise EventRefusedError(f"{where}: expected a duration, got {value!r}")


def _unix(value: Any, where: str) -> float:
    if isinstance(value, datetime) and value.tzinfo is not None:
        return value.timestamp()
    raise EventRefusedError(f"{where}: expected a time with a time zone, got {value!r}")


def _kw_per_unit(signal: dict[str, Any]) -> float:
    """kW per unit of a LOAD_DISPATCH payload, from the signal's measurement (kW if none)."""
    measurement = signal.get("measurement") or {}
    if not measurement:
        return 1.0
    unit = measurement.get("unit") if isinstance(measurement, dict) else None
    scale = measurement.get("scale", "none") if isinstance(measurement, dict) else None
    if unit != "W" or scale not in SCALES:
        raise EventRefusedError(f"event_signals[0].measurement: power in W with scale none/k/M "
                           f"expected, got unit {unit!r} scale {scale!r}")
    return SCALES[scale]


def _request(name: str, kind: str, payload: float, per_unit: float, config: SignalConfig,
             capacity_kw: float | None, where: str) -> dict[str, Any]:
    """What one interval asks (``RequestInterval`` fields)."""
    if name == LOAD_CONTROL:
        try:
            return load_control_request(kind, payload, config.load_control_level_offsets_kw,
                                        capacity_kw, where)
        except LoadControlRefusedError as exc:
            raise EventRefusedError(str(exc)) from None
    if name == "SIMPLE":
        if payload not in (0, 1, 2, 3):
            raise EventRefusedError(f"{where}: SIMPLE level must be 0, 1, 2 or 3, got {payload!r}")
        return {"reduce_kw": config.simple_levels_kw[int(payload)]}
    if payload > 0:
        raise EventRefusedError(f"{where}: LOAD_DISPATCH delta {payload:g} asks for more load; "
                                "this VEN only sheds (a reduction is a negative delta)")
    return {"reduce_kw": -payload * per_unit}


def _intervals(signal: dict[str, Any], config: SignalConfig, capacity_kw: float | None
               ) -> tuple[RequestInterval, ...]:
    name, kind = signal.get("signal_name"), signal.get("signal_type")
    if (name, kind) not in SUPPORTED and name != LOAD_CONTROL:  # LOAD_CONTROL: its reason
        raise EventRefusedError(f"event_signals[0]: signal {name}/{kind} not supported (only "
                                + ", ".join(f"{n}/{t}" for n, t in sorted(SUPPORTED)) + ")")
    per_unit = _kw_per_unit(signal) if name == "LOAD_DISPATCH" else 1.0
    intervals = []
    for k, interval in enumerate(signal.get("intervals") or []):
        where = f"event_signals[0].intervals[{k}]"
        payload = interval.get("signal_payload")
        if not isinstance(payload, int | float) or isinstance(payload, bool) \
                or not math.isfinite(payload):
            raise EventRefusedError(f"{where}.signal_payload: a finite number expected, "
                                    f"got {payload!r}")
        duration = _seconds(interval.get("duration"), f"{where}.duration")
        if duration <= 0:
            raise EventRefusedError(f"{where}.duration: must be positive, got {duration:g} s")
        intervals.append(RequestInterval(
            start_s=_unix(interval.get("dtstart"), f"{where}.dtstart"), duration_s=duration,
            payload=float(payload),
            **_request(str(name), str(kind), payload, per_unit, config, capacity_kw, where)))
    if not intervals:
        raise EventRefusedError("event_signals[0].intervals: no intervals")
    for a, b in itertools.pairwise(intervals):
        if b.start_s < a.end_s - 1e-6:
            raise EventRefusedError("event_signals[0].intervals: overlapping or out of order")
    return tuple(intervals)


def parse_event(raw: dict[str, Any], config: SignalConfig, capacity_kw: float | None = None
                ) -> OadrEvent:
    """The event as openleadr parsed it → :class:`OadrEvent`, or :class:`EventRefusedError`.
    ``capacity_kw``: the campus's consumption capacity (``x-loadControlCapacity``)."""
    try:
        descriptor = raw["event_descriptor"]
        event_id = str(descriptor["event_id"])
        modification = int(descriptor["modification_number"])
        signals = raw["event_signals"]
        if isinstance(signals, dict):
            signals = signals.get("event_signals", [])
        period = raw["active_period"]
    except (KeyError, TypeError, ValueError) as exc:
        raise EventRefusedError(f"malformed event: missing or bad {exc}") from None
    if len(signals) != 1:
        raise EventRefusedError(f"event_signals: exactly one signal supported, got {len(signals)}")
    intervals = _intervals(signals[0], config, capacity_kw)
    status = str(descriptor.get("event_status", "none"))
    try:
        return OadrEvent(
            event_id=event_id, modification_number=modification, status=status,
            signal_name=signals[0].get("signal_name"), signal_type=signals[0].get("signal_type"),
            intervals=intervals,
            start_s=_unix(period.get("dtstart"), "active_period.dtstart"),
            duration_s=_seconds(period.get("duration"), "active_period.duration"),
            response_required=response_asked(raw),
            market_context=str(descriptor.get("market_context", "")),
            test_event=is_test_event(descriptor))
    except ValueError as exc:  # pydantic's ValidationError names the field
        raise EventRefusedError(f"malformed event: {exc}"[:400]) from None


def is_test_event(descriptor: dict[str, Any]) -> bool:
    """The descriptor's ``testEvent``: any value but false is a test (openleadr reads
    ``"false"`` as False and any other text as True, per the 2.0b rule)."""
    flag = descriptor.get("test_event", False)
    return flag not in (False, None, "false")


def response_asked(raw: dict[str, Any]) -> bool:
    """Whether the VTN wants an answer to ``raw`` (``responseRequired``: ``always``, the
    default, or ``never``), read even from an event that cannot be parsed."""
    return bool(raw.get("response_required", "always") != "never")


def response_deadline(event: OadrEvent, now_s: float, before_s: float = 0.0) -> float:
    """When the VEN must have answered (unix s): the event's start less ``before_s``; for a
    modification of a running event, its next interval edge after ``now_s`` (less
    ``before_s``); ``now_s`` if none is left."""
    edges = sorted({t for i in event.intervals for t in (i.start_s, i.end_s)
                    if t - before_s > now_s})
    return float(edges[0] if edges else now_s) - float(before_s)
