"""From the events the campus has opted in to, to the one plan the leader follows.

The leader follows one :class:`CommitmentSchedule`. With OpenADR events the commitment at any
instant is the sum, over the events opted in (each at its latest modification the manager
accepted, capped at the kW the manager committed), of the kW each asks for then — a second
event during a first is the paper's Scenario C (an extra stage on the running plan), a
modification (Scenario B) or a cancellation changes one term of the sum.

What already happened is not rewritten: the new plan keeps the running plan's changes before
"now" and takes the combined requests from now on (:func:`merged`).

Event times are unix seconds; so is campus time at real time (the one time law: campus time
is UTC), so the map is the identity in production.  An accelerated test campus runs on a
virtual UTC clock: event times map through the leader's published clock,
``campus = campus_at_sample + (wall − wall_at_sample)·time_scale``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from edge_agent.core.schedule import Change, CommitmentSchedule
from leader_console.openadr.signals import OadrEvent

# campus s: interval edges closer than this are one change. Each event is mapped to campus time
# through the leader state of its arrival, whose publication delay (ms of wall time, seconds
# of campus time on an accelerated test campus) shifts its edges a little against another's.
SAME_INSTANT_S = 5.0


@dataclass(frozen=True)
class CampusTimeMap:
    campus_s: float  # the campus clock at ...
    wall_s: float  # ... this unix time
    time_scale: float = 1.0

    def campus(self, wall_s: float) -> float:
        return self.campus_s + (wall_s - self.wall_s) * self.time_scale

    def wall(self, campus_s: float) -> float:
        return self.wall_s + (campus_s - self.campus_s) / self.time_scale


@dataclass(frozen=True)
class Term:
    """One opted-in event's request in campus time: (start, end, kW) pieces, capped."""

    event_id: str
    pieces: tuple[tuple[float, float, float], ...]

    @classmethod
    def of(cls, event: OadrEvent, clock: CampusTimeMap, commit_kw: float | None = None
           ) -> Term:
        if not event.resolved:
            raise ValueError(f"event {event.event_id}: absolute levels not yet resolved "
                             "against the campus baseline")
        cap = float("inf") if commit_kw is None else commit_kw
        return cls(event.event_id, tuple(
            (clock.campus(i.start_s), clock.campus(i.end_s), min(i.shed_kw, cap))
            for i in event.intervals))

    def level(self, t: float) -> float:
        return sum(kw for a, b, kw in self.pieces if a <= t < b)


def combined(terms: Iterable[Term], ramp_s: float) -> CommitmentSchedule | None:
    """The sum of the terms as a schedule (a change wherever the sum changes, ending at 0);
    None if nothing is asked."""
    terms = list(terms)
    times: list[float] = []
    for t in sorted({t for term in terms for a, b, _ in term.pieces for t in (a, b)}):
        if not times or t - times[-1] >= SAME_INSTANT_S:  # one edge mapped twice from wall time
            times.append(t)
    changes: list[Change] = []
    level = 0.0
    for t in times:
        now = sum(term.level(t + SAME_INSTANT_S / 2) for term in terms)
        if abs(now - level) > 1e-9:
            changes.append(Change(time_s=max(t, 0.0), level_kw=now, ramp_s=ramp_s))
            level = now
    return CommitmentSchedule(changes=tuple(changes)) if changes else None


def merged(active: CommitmentSchedule | None, requested: CommitmentSchedule | None,
           now: float, ramp_s: float) -> CommitmentSchedule | None:
    """The running plan up to ``now``, the requested one after; None if both say nothing."""
    past = [c for c in active.changes if c.time_s < now] if active is not None else []
    future = [c for c in requested.changes if c.time_s >= now] if requested is not None else []
    running, target = in_force(active, now), in_force(requested, now)
    if abs(running - target) > 1e-9 and not (future and future[0].time_s <= now + 1e-9):
        # the request differs from what runs now: change at once (ramped), not from the past
        future.insert(0, Change(time_s=now, level_kw=target, ramp_s=ramp_s))
    if past and future and future[0].time_s <= past[-1].time_s:
        future = [c for c in future if c.time_s > past[-1].time_s]
    changes = past + future
    if all(c.level_kw == 0 for c in changes):
        if active is None:
            return None  # nothing runs, nothing is asked
        changes = changes or [Change(time_s=now, level_kw=0.0, ramp_s=ramp_s)]
    return CommitmentSchedule(changes=tuple(changes))


def in_force(schedule: CommitmentSchedule | None, t: float) -> float:
    """The level the change in force at ``t`` ramps to (not the ramp's value at ``t``)."""
    k = -1 if schedule is None else schedule.change_index(t)
    return 0.0 if schedule is None or k < 0 else schedule.changes[k].level_kw
