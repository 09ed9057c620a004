"""Versioned messages on the wire (JSON, pydantic v2), and a decoder that never raises.

Every message carries an envelope: ``schema_version`` (each message lists the versions it
reads, ``VERSIONS``; older ones are still read), ``sender`` (a building id, "meter" or
"console"), ``seq`` (per sender and key, from 0, strictly increasing), ``tick`` (control
period index k of campus instant k·h), ``campus_time_s`` (the campus instant, s of UTC:
``docs/keys.md``, *Ticks*) and ``wall_time_s`` (unix time of publication, for latency
measurements and clock sanity only; control never reads it).

A receiver decodes with :class:`Decoder`: an oversized payload, bad JSON, a schema violation,
an unknown version, a number outside its physical range, a sender that does not match the key
it came on, a timestamp from the receiver's future, an older timestamp than the last accepted or
a replayed sequence number is counted per reason, logged (rate-limited) and dropped: ``decode``
returns None and never raises.
"""

from __future__ import annotations

import json
import logging
import threading
from collections import Counter
from collections.abc import Collection
from typing import Annotated, Any, ClassVar, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from edge_agent.clock.campus_clock import CAMPUS_TIME_RANGE
from edge_agent.clock.offset import OffsetEstimator
from edge_agent.core.consensus import SHARED_COLUMNS
from edge_agent.core.participation import MAX_EXCLUSIONS, Exclusion
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.net import keys

SCHEMA_VERSION = 1  # of every message but those that list another in VERSIONS
MAX_PAYLOAD_BYTES = 64 * 1024  # a state is ~0.7 kB, a plan of 256 changes ~16 kB
MAX_INT = 2**53  # seq, tick, counts: exact in every JSON implementation
MAX_PLAN_SPAN_S = 31 * 86400.0  # a plan's changes within a month (bounds the leader's work)
SenderId = Annotated[str, Field(pattern=r"^[A-Za-z0-9_-]{1,64}$")]
CampusDigest = Annotated[str, Field(pattern=r"^[0-9a-f]{16}$")]


class Envelope(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    schema_version: Annotated[int, Field(ge=1, le=3)] = 1  # an int (strict: not true)
    sender: SenderId
    seq: int = Field(ge=0)
    tick: int = Field(ge=-1)
    campus_time_s: float
    wall_time_s: float
    # the sender's campus file (edge_agent.config.digest); every program sets it, a receiver
    # that knows its own rejects another one ("campus")
    campus_digest: CampusDigest | None = None

    # physical (or sane) closed ranges of numeric fields, checked after the schema: reason
    # "range". None values (optional fields) are not checked.
    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "seq": (0, MAX_INT), "tick": (-1, MAX_INT),
        "campus_time_s": CAMPUS_TIME_RANGE, "wall_time_s": (0.0, 1e11)}
    VERSIONS: ClassVar[tuple[int, ...]] = (SCHEMA_VERSION,)  # the schema versions it reads

    @model_validator(mode="after")
    def _known_version(self) -> Envelope:
        if self.schema_version not in self.VERSIONS:
            raise ValueError(f"schema_version {self.schema_version} of {type(self).__name__} "
                             f"is not one of {self.VERSIONS}")
        return self

    # fields of a newer version left out of the payload while at their default, so that a
    # message that needs no newer field is byte for byte what an older reader knows
    OMITTED_AT_DEFAULT: ClassVar[tuple[str, ...]] = ()

    def encode(self) -> bytes:
        omit = {name for name in self.OMITTED_AT_DEFAULT
                if getattr(self, name) == type(self).model_fields[name].default}
        return self.model_dump_json(exclude=omit or None).encode()

    def range_violation(self) -> str | None:
        """The first field outside its range (``RANGES`` of the class and its bases)."""
        for cls in reversed(type(self).__mro__):
            ranges = cls.__dict__.get("RANGES")
            if not ranges:
                continue
            for name, (low, high) in ranges.items():
                value = getattr(self, name)
                if value is not None and not low <= value <= high:
                    return f"{name}={value!r} outside [{low:g}, {high:g}]"
        return self._collection_violation()

    def _collection_violation(self) -> str | None:
        return None


class BuildingState(Envelope):
    """What a building publishes for its out-neighbours after its control step of ``tick``.

    ``comfort_index``, ``comfort_rate``, ``input_effect`` are its row of
    :data:`edge_agent.core.consensus.SHARED_COLUMNS`; the rest are its measurements (for
    monitors and records, not read by other buildings' observers).

    v2: ``outdoor_air_c``, the building's own outdoor-air reading when its point list has one
    (the leader's and the console's best weather source: ``edge_agent/core/weather.py``).
    v3: ``excluded``, the manager left the building out of today's events
    (edge_agent/core/participation.py): it publishes ``following = 0`` and writes nothing to
    its BMS.  Sent as v3 only while excluded, so that a v2 reader hears the others as before.
    """

    VERSIONS: ClassVar[tuple[int, ...]] = (1, 2, 3)
    OMITTED_AT_DEFAULT: ClassVar[tuple[str, ...]] = ("excluded",)
    schema_version: Annotated[int, Field(ge=1, le=3)] = 2
    kind: Literal["state"] = "state"
    comfort_index: float
    comfort_rate: float
    input_effect: float  # b_i·u_i [1/s²]
    following: float = Field(default=1.0, ge=0, le=1)  # 0: isolated or guarded, drop me
    temperature_c: float  # measured
    power_kw: float  # metered, at the start of the tick
    ramp_kw_per_s: float  # commanded u_i for the coming period
    measured_comfort_index: float  # ε of the measured temperature
    # the comfort guard overrides DR (+1 too warm, −1 too cold)
    guard: Annotated[int, Field(ge=-1, le=1)] = 0
    isolated: bool = False  # no live source: returning to baseline
    stale_neighbours: list[SenderId] = Field(default_factory=list)
    rejected: dict[str, int] = Field(default_factory=dict)  # messages refused, per reason
    # the leader only: the plan it follows
    plan_version: int | None = None
    commitment_kw: float | None = None
    # why its readings or its actuator cannot be trusted (edge_agent/reading_guard.py:
    # "override", "timeout", "range", ...); None: healthy
    fault: Annotated[str, Field(pattern=r"^[a-z0-9-]{1,32}$")] | None = None
    outdoor_air_c: float | None = None  # v2: measured by this building, None if it has none
    excluded: bool = False  # v3: sits out today's events (participation.py)

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "comfort_index": (-5.0, 6.0), "measured_comfort_index": (-5.0, 6.0),
        "outdoor_air_c": (-60.0, 70.0),
        "comfort_rate": (-1e-2, 1e-2),  # 1/s; |b_i|·P_max is below 2e-4 on Table 1's campus
        "input_effect": (-1e-3, 1e-3),  # 1/s²; |b_i|·ū_i is below 3e-7
        "temperature_c": (-50.0, 80.0), "power_kw": (0.0, 1e5),
        "ramp_kw_per_s": (-1e3, 1e3), "plan_version": (-1, MAX_INT),
        "commitment_kw": (-1e5, 1e5)}

    @model_validator(mode="after")
    def _excluded_needs_v3(self) -> BuildingState:
        if self.excluded and self.schema_version < 3:
            raise ValueError("excluded: carried from schema_version 3 on")
        return self

    def _collection_violation(self) -> str | None:
        if len(self.stale_neighbours) > 64:
            return f"{len(self.stale_neighbours)} stale neighbours"
        if len(self.rejected) > 32 or any(len(k) > 32 or not 0 <= v <= MAX_INT
                                          for k, v in self.rejected.items()):
            return "rejected counts"
        return None

    def shared_row(self) -> list[float]:
        return [float(getattr(self, name)) for name in SHARED_COLUMNS]


class PowerReading(Envelope):
    """A building's meter at the start of ``tick``, for the campus main meter.

    v2: ``following``, false while the building's own control has the actuator (an operator
    override, readings its agent cannot trust); a v1 sender is taken as following.
    v3: ``quality``, what ``power_kw`` is: ``measured`` this tick, ``held`` (the last good
    reading, while the readings cannot be trusted) or ``modelled`` (the model's counterfactual,
    before any good reading): the meter history counts only measured intervals, never a guess;
    and for the leader, the plan it follows (``plan_version``, ``commitment_kw``: R*(t) at this
    tick), so the history knows the event days whoever made the plan.  v1 and v2 are read as
    measured, without a plan."""

    VERSIONS: ClassVar[tuple[int, ...]] = (1, 2, 3)
    schema_version: Annotated[int, Field(ge=1, le=3)] = 3
    kind: Literal["power"] = "power"
    power_kw: float = Field(ge=0)
    following: bool = True
    quality: Literal["measured", "held", "modelled"] = "measured"
    plan_version: int | None = None
    commitment_kw: float | None = None

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {
        "power_kw": (0.0, 1e5), "plan_version": (-1, MAX_INT), "commitment_kw": (-1e5, 1e5)}


class CampusMeter(Envelope):
    """The campus main meter at the start of ``tick`` (sum of ``buildings`` readings)."""

    VERSIONS: ClassVar[tuple[int, ...]] = (1, 2, 3)
    OMITTED_AT_DEFAULT: ClassVar[tuple[str, ...]] = ("unheard",)
    schema_version: Annotated[int, Field(ge=1, le=3)] = 2
    kind: Literal["meter"] = "meter"
    power_kw: float = Field(ge=0)
    buildings: int = Field(ge=0)
    complete: bool  # every building's reading of this tick was included
    # v2: the buildings whose newest reading says they do not follow, or that went silent
    # (their liveliness token gone), and their power [kW] (in power_kw too, a silent one's
    # held): the leader's trajectory counts on the others (non_following.py)
    not_following: dict[SenderId, Annotated[float, Field(ge=0)]] = Field(default_factory=dict)
    # v2: those following again for less than thirty minutes, and their power [kW]
    rejoining: dict[SenderId, Annotated[float, Field(ge=0)]] = Field(default_factory=dict)
    # v3: the buildings never heard (no reading, no liveliness token): not in power_kw, and
    # running on their own controls, i.e. at their baseline.  Sent as v3 only while some
    # building is unheard, so that a v2 reader hears the meter as before
    unheard: tuple[SenderId, ...] = ()

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {"power_kw": (0.0, 1e8),
                                                         "buildings": (0, 1e5)}

    @model_validator(mode="after")
    def _unheard_needs_v3(self) -> CampusMeter:
        if self.unheard and self.schema_version < 3:
            raise ValueError("unheard: carried from schema_version 3 on")
        return self

    def _collection_violation(self) -> str | None:
        for name, listed in (("not_following", self.not_following),
                             ("rejoining", self.rejoining)):
            if len(listed) > 1024 or any(v > 1e5 for v in listed.values()):
                return f"{name}: more than 1024 buildings or a power above 1e5 kW"
        if len(self.unheard) > 1024:
            return f"unheard: {len(self.unheard)} buildings > 1024"
        return None


class _WithExclusions(Envelope):
    """v2 of a plan message: ``exclusions``, the buildings that sit out which local days
    (edge_agent/core/participation.py).  A plan without exclusions is sent as v1, exactly as
    before, so that a leader that reads only v1 still follows it; v1 carries none."""

    VERSIONS: ClassVar[tuple[int, ...]] = (1, 2)
    OMITTED_AT_DEFAULT: ClassVar[tuple[str, ...]] = ("exclusions",)
    schema_version: Annotated[int, Field(ge=1, le=2)] = 1
    exclusions: tuple[Exclusion, ...] = ()

    @model_validator(mode="after")
    def _exclusions_need_v2(self) -> _WithExclusions:
        if self.exclusions and self.schema_version < 2:
            raise ValueError("exclusions: carried from schema_version 2 on")
        return self

    def _collection_violation(self) -> str | None:
        if len(self.exclusions) > MAX_EXCLUSIONS:
            return f"{len(self.exclusions)} exclusions > {MAX_EXCLUSIONS}"
        return None


def plan_version_for(exclusions: tuple[Exclusion, ...]) -> int:
    """The schema version a plan message is sent as: 1 unless it carries exclusions."""
    return 2 if exclusions else 1


class LeaderPlan(_WithExclusions):
    """The manager's commitment; a higher ``plan_version`` replaces a lower one.

    v2: ``exclusions`` (see :class:`_WithExclusions`)."""

    kind: Literal["plan"] = "plan"
    plan_version: int = Field(ge=0)
    schedule: CommitmentSchedule

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {"plan_version": (0, MAX_INT)}

    def _collection_violation(self) -> str | None:
        return schedule_violation(self.schedule) or super()._collection_violation()


class AcceptedPlan(_WithExclusions):
    """The leader's answer to ``dr/<campus>/leader/accepted``: the plan it follows now.

    ``plan_version`` −1: no console plan (it follows ``--scenario``/``--schedule``, or no
    event); ``tick``/``campus_time_s``: the leader's last tick.  A console started later adopts
    it when it is newer than its decision log's (``leader_console/decisions/adopt.py``).
    v2: the plan's ``exclusions``.
    """

    kind: Literal["accepted"] = "accepted"
    plan_version: int = Field(ge=-1)
    schedule: CommitmentSchedule

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {"plan_version": (-1, MAX_INT)}

    def _collection_violation(self) -> str | None:
        return schedule_violation(self.schedule) or super()._collection_violation()


class Participation(Envelope):
    """The leader's exclusions, for every agent (``dr/<campus>/building/<leader>/
    participation``, once per tick): who sits out which local days under the plan it follows
    (``plan_version``, −1: no console plan).  An excluded agent neither follows nor writes to
    its BMS on those days (edge_agent/tick.py)."""

    kind: Literal["participation"] = "participation"
    plan_version: int = Field(ge=-1)
    exclusions: tuple[Exclusion, ...] = ()

    RANGES: ClassVar[dict[str, tuple[float, float]]] = {"plan_version": (-1, MAX_INT)}

    def _collection_violation(self) -> str | None:
        if len(self.exclusions) > MAX_EXCLUSIONS:
            return f"{len(self.exclusions)} exclusions > {MAX_EXCLUSIONS}"
        return None


def schedule_violation(schedule: CommitmentSchedule) -> str | None:
    """A plan's schedule beyond what any campus commits (a bound on the work it causes)."""
    changes = schedule.changes
    if len(changes) > 256:
        return f"{len(changes)} changes"
    low, high = CAMPUS_TIME_RANGE
    for change in changes:
        if not (low <= change.time_s <= high and change.level_kw <= 1e5
                and change.ramp_s <= 86400.0):
            return f"change {change!r} outside 1970…2099, 0…1e5 kW, ramp 0…1 d"
    if changes[-1].time_s - changes[0].time_s > MAX_PLAN_SPAN_S:
        return f"changes spanning {(changes[-1].time_s - changes[0].time_s) / 86400:.1f} days"
    return None


M = TypeVar("M", bound=Envelope)


class CampusCheck:
    """One campus file everywhere: which senders carry another campus digest than ours."""

    def __init__(self, digest: str | None, logger: logging.Logger) -> None:
        self.digest = digest
        self.logger = logger
        self.mismatched: dict[str, str] = {}  # sender → its digest, the newest seen
        self._lock = threading.Lock()

    def mismatch(self, message: Envelope, key: str) -> bool:
        """True (logged once per sender) if ``message`` is of another campus file; a message
        without a digest (a tool that does not know it) is not refused for it."""
        theirs = message.campus_digest
        if self.digest is None or theirs is None or theirs == self.digest:
            return False
        with self._lock:
            first = message.sender not in self.mismatched
            self.mismatched[message.sender] = theirs
        if first:
            self.logger.error("%s runs another campus file (digest %s, ours %s): its messages "
                              "on %s are rejected until both hosts have the same file",
                              message.sender, theirs, self.digest, key)
        return True

REJECT_REASONS = ("size", "json", "schema", "version", "range", "sender", "campus", "future",
                  "stale", "replay")


class Decoder:
    """json bytes → model, validated; failures counted per reason and logged, never raised.

    Freshness, per (key, sender), against the last message accepted there: an older ``tick``
    or ``campus_time_s`` is ``stale``; the same tick and campus time with a ``seq`` not newer is
    a ``replay``.  A newer tick or campus time with a lower ``seq`` is accepted: the sender
    restarted (its sequence begins again at 0, its clock did not go back).  Messages of the same
    tick (a console re-publishing its plan) are ordered by ``seq``.
    """

    def __init__(self, logger: logging.Logger | None = None, log_every: int = 100,
                 max_payload_bytes: int = MAX_PAYLOAD_BYTES,
                 campus_digest: str | None = None) -> None:
        """``campus_digest``: this receiver's campus file; a message carrying another one is
        rejected as ``campus`` (logged once per sender, named in ``campus.mismatched``)."""
        self.logger = logger or logging.getLogger("edge_agent.net.wire")
        self.campus = CampusCheck(campus_digest, self.logger)
        self.clock = OffsetEstimator()  # senders' wall-clock offsets (edge_agent.clock.offset)
        self.log_every = log_every
        self.max_payload_bytes = max_payload_bytes
        self.rejected: Counter[str] = Counter()
        self.accepted = 0
        self._last: dict[tuple[str, str], tuple[float, int, int]] = {}
        self._lock = threading.Lock()

    def _reject(self, reason: str, key: str, detail: str) -> None:
        with self._lock:
            self.rejected[reason] += 1
            count = self.rejected[reason]
        if count == 1 or count % self.log_every == 0:
            self.logger.warning("rejected message on %s (%s, %d so far): %s", key, reason, count,
                                detail[:300])

    def decode_building(self, payload: bytes, model: type[M], key: str,
                        buildings: Collection[str]) -> M | None:
        """A message on a ``dr/<campus>/building/<id>/...`` key read through a wildcard: the
        key must name one of ``buildings`` (else ignored) and the sender must be that one."""
        building = keys.building_of(key)
        if building not in buildings:
            return None
        return self.decode(payload, model, key, expected_sender=building)

    def decode(self, payload: bytes, model: type[M], key: str,
               expected_sender: str | None = None,
               not_after_s: float | None = None) -> M | None:
        """``not_after_s``: the latest plausible ``campus_time_s`` (the receiver's campus clock
        plus a margin); a message from later is refused (``future``) before it can make the
        sender's honest messages look stale."""
        try:
            return self._decode(payload, model, key, expected_sender, not_after_s)
        except Exception as exc:  # the control loop must never see it
            self._reject("schema", key, f"unexpected {type(exc).__name__}: {exc}")
            return None

    def _decode(self, payload: bytes, model: type[M], key: str, expected_sender: str | None,
                not_after_s: float | None) -> M | None:
        if len(payload) > self.max_payload_bytes:
            self._reject("size", key, f"{len(payload)} bytes > {self.max_payload_bytes}")
            return None
        try:
            data: Any = json.loads(payload)
        except (ValueError, UnicodeDecodeError, RecursionError) as exc:
            self._reject("json", key, f"{type(exc).__name__}: {exc}")
            return None
        if isinstance(data, dict) and data.get("schema_version", SCHEMA_VERSION) not in \
                model.VERSIONS:
            self._reject("version", key, f"schema_version {data.get('schema_version')!r}")
            return None
        try:
            # strict: a number must be a JSON number ("3" is not a plan version)
            message = model.model_validate_json(payload, strict=True)
        except ValidationError as exc:
            self._reject("schema", key, "; ".join(
                f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}"
                for e in exc.errors(include_url=False)))
            return None
        if expected_sender is not None and message.sender != expected_sender:
            self._reject("sender", key, f"sender {message.sender!r} on the key of "
                                        f"{expected_sender!r}")
            return None
        if self.campus.mismatch(message, key):
            self._reject("campus", key, f"{message.sender}'s campus digest "
                                        f"{message.campus_digest} is not ours "
                                        f"({self.campus.digest})")
            return None
        if not_after_s is not None and message.campus_time_s > not_after_s:
            self._reject("future", key, f"campus time {message.campus_time_s:.1f} s after "
                                        f"{not_after_s:.1f} s")
            return None
        reason = None
        mark = (message.campus_time_s, message.tick, message.seq)
        with self._lock:
            last = self._last.get((key, message.sender))
            if last is not None:
                if message.tick < last[1] or message.campus_time_s < last[0]:
                    reason = "stale"
                elif message.tick == last[1] and message.campus_time_s == last[0] \
                        and message.seq <= last[2]:
                    reason = "replay"
        if reason is not None:
            self._reject(reason, key, f"(t, tick, seq) {mark} after {last}")
            return None
        problem = message.range_violation()
        if problem is not None:
            self._reject("range", key, problem)
            return None
        with self._lock:
            # only an accepted message moves the sender's freshness mark
            self._last[(key, message.sender)] = max(mark, self._last.get((key, message.sender),
                                                                         mark))
            self.accepted += 1
        self.clock.observe(message.sender, message.wall_time_s)
        return message

    def counts(self) -> dict[str, int]:
        with self._lock:
            return {reason: self.rejected.get(reason, 0) for reason in REJECT_REASONS}
