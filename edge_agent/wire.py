"""Versioned messages on the wire (JSON, pydantic v2), and a decoder that never raises.

Every message carries an envelope: ``schema_version`` (1), ``sender`` (a building id, "meter"
or "console"), ``seq`` (per sender and key, from 0, strictly increasing), ``tick`` (control
period index k of campus time t0 + k·h; −1 is the initial state before the first period),
``campus_time_s`` (seconds after midnight of the campus day) and ``wall_time_s`` (unix time of
publication, for latency measurements only; control never reads it).

A receiver decodes with :class:`Decoder`: bad JSON, a schema violation, an unknown version, a
sender that does not match the key it came on, or a replayed sequence number is counted per
reason, logged (rate-limited) and dropped: ``decode`` returns None and never raises.
"""

from __future__ import annotations

import json
import logging
import threading
from collections import Counter
from typing import Annotated, Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from edge_agent.core import SHARED_COLUMNS
from leader_console.schedule import CommitmentSchedule

SCHEMA_VERSION = 1
SenderId = Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")]


class Envelope(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    schema_version: Literal[1] = 1
    sender: SenderId
    seq: int = Field(ge=0)
    tick: int = Field(ge=-1)
    campus_time_s: float
    wall_time_s: float

    def encode(self) -> bytes:
        return self.model_dump_json().encode()


class BuildingState(Envelope):
    """What a building publishes for its out-neighbours after its control step of ``tick``.

    ``comfort_index``, ``comfort_rate``, ``input_effect`` are its row of
    :data:`edge_agent.core.SHARED_COLUMNS`; the rest are its measurements (for monitors and
    records, not read by other buildings' observers).
    """

    kind: Literal["state"] = "state"
    comfort_index: float
    comfort_rate: float
    input_effect: float  # b_i·u_i [1/s²]
    following: float = Field(default=1.0, ge=0, le=1)  # 0: isolated or guarded, drop me
    temperature_c: float  # measured
    power_kw: float  # metered, at the start of the tick
    ramp_kw_per_s: float  # commanded u_i for the coming period
    measured_comfort_index: float  # ε of the measured temperature
    guard: Literal[-1, 0, 1] = 0  # the comfort guard overrides DR (+1 too warm, −1 too cold)
    isolated: bool = False  # no live source: returning to baseline
    stale_neighbours: list[SenderId] = Field(default_factory=list)
    rejected: dict[str, int] = Field(default_factory=dict)  # messages refused, per reason
    # the leader only: the plan it follows
    plan_version: int | None = None
    commitment_kw: float | None = None

    def shared_row(self) -> list[float]:
        return [float(getattr(self, name)) for name in SHARED_COLUMNS]


class PowerReading(Envelope):
    """A building's meter at the start of ``tick``, for the campus main meter."""

    kind: Literal["power"] = "power"
    power_kw: float = Field(ge=0)


class CampusMeter(Envelope):
    """The campus main meter at the start of ``tick`` (sum of ``buildings`` readings)."""

    kind: Literal["meter"] = "meter"
    power_kw: float = Field(ge=0)
    buildings: int = Field(ge=0)
    complete: bool  # every building's reading of this tick was included


class LeaderPlan(Envelope):
    """The manager's commitment; a higher ``plan_version`` replaces a lower one."""

    kind: Literal["plan"] = "plan"
    plan_version: int = Field(ge=0)
    schedule: CommitmentSchedule


M = TypeVar("M", bound=Envelope)

REJECT_REASONS = ("json", "schema", "version", "sender", "replay")


class Decoder:
    """json bytes → model, validated; failures counted per reason and logged, never raised."""

    def __init__(self, logger: logging.Logger | None = None, log_every: int = 100) -> None:
        self.logger = logger or logging.getLogger("edge_agent.wire")
        self.log_every = log_every
        self.rejected: Counter[str] = Counter()
        self.accepted = 0
        self._last_seq: dict[tuple[str, str], int] = {}
        self._lock = threading.Lock()

    def _reject(self, reason: str, key: str, detail: str) -> None:
        with self._lock:
            self.rejected[reason] += 1
            count = self.rejected[reason]
        if count == 1 or count % self.log_every == 0:
            self.logger.warning("rejected message on %s (%s, %d so far): %s", key, reason, count,
                                detail[:300])

    def decode(self, payload: bytes, model: type[M], key: str,
               expected_sender: str | None = None) -> M | None:
        try:
            data: Any = json.loads(payload)
        except (ValueError, UnicodeDecodeError) as exc:
            self._reject("json", key, str(exc))
            return None
        if isinstance(data, dict) and data.get("schema_version", SCHEMA_VERSION) != \
                SCHEMA_VERSION:
            self._reject("version", key, f"schema_version {data.get('schema_version')!r}")
            return None
        try:
            message = model.model_validate(data)
        except ValidationError as exc:
            self._reject("schema", key, "; ".join(
                f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}"
                for e in exc.errors(include_url=False)))
            return None
        if expected_sender is not None and message.sender != expected_sender:
            self._reject("sender", key, f"sender {message.sender!r} on the key of "
                                        f"{expected_sender!r}")
            return None
        with self._lock:
            last = self._last_seq.get((key, message.sender))
            if last is not None and message.seq <= last:
                replay = True
            else:
                replay = False
                self._last_seq[(key, message.sender)] = message.seq
        if replay:
            self._reject("replay", key, f"seq {message.seq} after {last}")
            return None
        with self._lock:
            self.accepted += 1
        return message

    def counts(self) -> dict[str, int]:
        with self._lock:
            return {reason: self.rejected.get(reason, 0) for reason in REJECT_REASONS}
