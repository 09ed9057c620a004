"""The manager's commitment: how many kW the campus sheds, from when, ramped how.

A schedule is a list of changes; at each change the commitment ramps linearly from whatever it
was at that instant to the new level over the change's ramp.  A revision mid-event (Scenario B,
300 → 100 kW) and a second stage (Scenario C, 300 → 500 kW) are just further changes; the event
ends with a change to 0 kW.  Times are campus instants, s of UTC (edge_agent/clock/).
"""

from __future__ import annotations

import datetime as dt
import itertools
import re
from bisect import bisect_right
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from edge_agent.clock.calendar import UTC, CampusCalendar
from edge_agent.config.units import parse_clock, parse_quantity
from edge_agent.core.arrays import FloatArray
from edge_agent.core.recovery import RecoveryChoice


class Change(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    time_s: float = Field(ge=0, description="campus instant, s of UTC")
    level_kw: float = Field(ge=0, description="commitment after the ramp")
    ramp_s: float = Field(default=300.0, ge=0)


class CommitmentSchedule(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    changes: tuple[Change, ...] = Field(min_length=1)
    # after the last change, comfort is brought back under a rebound cap (core/recovery.py)
    recovery: RecoveryChoice = RecoveryChoice()

    @model_validator(mode="after")
    def _ordered(self) -> CommitmentSchedule:
        times = [c.time_s for c in self.changes]
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise ValueError("changes must be in strictly increasing time order")
        return self

    # evaluation -------------------------------------------------------------------------
    @cached_property
    def _times(self) -> list[float]:
        return [c.time_s for c in self.changes]

    @cached_property
    def _starts(self) -> list[float]:
        """R* at each change's instant: where its ramp starts from."""
        starts = [0.0]
        for previous, change in itertools.pairwise(self.changes):
            starts.append(_ramped(previous, starts[-1], change.time_s))
        return starts

    def level(self, t: FloatArray | float) -> FloatArray:
        """R*(t) [kW] at each of ``t``."""
        times = np.asarray(t, dtype=np.float64)
        return np.array([self.level_at(float(x)) for x in times.ravel()]).reshape(times.shape)

    def change_index(self, t: float) -> int:
        """Index of the change in force at t, −1 before the first."""
        return bisect_right(self._times, t) - 1

    def level_at(self, t: float) -> float:
        """R*(t) for one instant, without numpy (the leader's loop calls it every step)."""
        k = self.change_index(t)
        return 0.0 if k < 0 else _ramped(self.changes[k], self._starts[k], t)

    def rate_at(self, t: float) -> float:
        k = self.change_index(t)
        if k < 0:
            return 0.0
        change = self.changes[k]
        if change.ramp_s == 0 or t >= change.time_s + change.ramp_s:
            return 0.0
        return (change.level_kw - self._starts[k]) / change.ramp_s

    @property
    def start_s(self) -> float:
        return self.changes[0].time_s

    @property
    def end_s(self) -> float:
        """When the last change has finished ramping."""
        last = self.changes[-1]
        return last.time_s + last.ramp_s

    @property
    def recovers(self) -> bool:
        """A recovery leg follows the last change (it ends the event at 0 kW)."""
        return self.recovery.enabled and self.changes[-1].level_kw == 0.0 and self.peak_kw > 0

    @property
    def peak_kw(self) -> float:
        return max(c.level_kw for c in self.changes)

    def scaled(self, factor: float) -> CommitmentSchedule:
        return CommitmentSchedule(changes=tuple(
            c.model_copy(update={"level_kw": c.level_kw * factor}) for c in self.changes),
            recovery=self.recovery.scaled(factor))

    def with_change(self, time_s: float, level_kw: float, ramp_s: float = 300.0
                    ) -> CommitmentSchedule:
        """A revision or an extra stage at ``time_s``; later changes are kept only if after."""
        kept = [c for c in self.changes if c.time_s < time_s]
        later = [c for c in self.changes if c.time_s > time_s]
        return CommitmentSchedule(changes=(*kept, Change(time_s=time_s, level_kw=level_kw,
                                                         ramp_s=ramp_s), *later),
                                  recovery=self.recovery)

    def describe(self, calendar: CampusCalendar = UTC) -> str:
        """``2026-07-15 16:00 PDT → 300 kW (ramp 300 s); 17:00 → 0 kW (ramp 300 s)``: the day
        where it changes, local times."""
        parts, day = [], None
        for c in self.changes:
            shown = calendar.format(c.time_s) if calendar.day_of(c.time_s) != day else \
                calendar.local(c.time_s).strftime("%H:%M")
            day = calendar.day_of(c.time_s)
            parts.append(f"{shown} → {c.level_kw:g} kW (ramp {c.ramp_s:g} s)")
        text = "; ".join(parts)
        choice = self.recovery
        if not self.recovers or (choice.cap_kw is None and choice.within_s is None):
            return text  # no recovery, or the default one: as before
        parts = ([f"cap {choice.cap_kw:.1f} kW"] if choice.cap_kw is not None else []) + \
            ([f"within {choice.within_s / 60:.0f} min"] if choice.within_s is not None else [])
        return f"{text}; recovery {', '.join(parts)}"

    # construction ---------------------------------------------------------------------
    @classmethod
    def request(cls, reduce_kw: float, start_s: float, duration_s: float,
                ramp_s: float = 300.0) -> CommitmentSchedule:
        return cls(changes=(Change(time_s=start_s, level_kw=reduce_kw, ramp_s=ramp_s),
                            Change(time_s=start_s + duration_s, level_kw=0.0, ramp_s=ramp_s)))


def _ramped(change: Change, start_kw: float, t: float) -> float:
    """The commitment at t ≥ change.time_s: from ``start_kw`` linearly to the new level."""
    if change.ramp_s == 0 or t >= change.time_s + change.ramp_s:
        return change.level_kw
    return start_kw + (change.level_kw - start_kw) * (t - change.time_s) / change.ramp_s


@dataclass(frozen=True)
class Scenario:
    """A commitment by local time of day, for any day: the paper's Scenarios A, B, C."""

    description: str
    changes: tuple[tuple[str, float], ...]  # (local HH:MM, kW), each ramped over 300 s

    def on(self, calendar: CampusCalendar, day: dt.date) -> CommitmentSchedule:
        """The scenario on local ``day`` of ``calendar``."""
        return CommitmentSchedule(changes=tuple(
            Change(time_s=calendar.local_instant(day, parse_clock(hhmm)), level_kw=kw)
            for hhmm, kw in self.changes))

    def scaled(self, factor: float) -> Scenario:
        """The scenario with every level × ``factor``, its description saying so."""
        changes = tuple((hhmm, kw * factor) for hhmm, kw in self.changes)
        peak_kw = max(kw for _, kw in changes)
        return Scenario(f"{self.description}, scaled ×{factor:g} (peak {peak_kw:g} kW)",
                        changes)


SCENARIOS: dict[str, Scenario] = {
    "A": Scenario("baseline DR: 300 kW for one hour", (("16:00", 300.0), ("17:00", 0.0))),
    "B": Scenario("mid-course revision: 300 kW, revised to 100 kW after 120 s",
                  (("16:00", 300.0), ("16:02", 100.0), ("17:00", 0.0))),
    "C": Scenario("delayed commitment: 300 kW at 16:00, 500 kW from 17:00, end at 18:00",
                  (("16:00", 300.0), ("17:00", 500.0), ("18:00", 0.0))),
}


def parse_power(text: str) -> float:
    """``"300kW"`` / ``"0.3 MW"`` → kW."""
    return parse_quantity(_spaced(text), "power")


def parse_duration(text: str) -> float:
    """``"1h"`` / ``"5min"`` / ``"90 s"`` → s."""
    return parse_quantity(_spaced(text), "duration")


def _spaced(text: str) -> str:
    return re.sub(r"^\s*([-+]?[\d.]+(?:[eE][-+]?\d+)?)\s*", r"\1 ", text)


def parse_change(text: str, ramp_s: float, calendar: CampusCalendar, after_s: float) -> Change:
    """``"16:02=100kW"`` → a change at the first local 16:02 after ``after_s`` (or at a full
    ``2026-07-15T16:02``) to 100 kW."""
    if "=" not in text:
        raise ValueError(f"expected HH:MM=LEVEL, e.g. 16:02=100kW; got {text!r}")
    when, level = text.split("=", 1)
    return Change(time_s=calendar.parse(when, after_s), level_kw=parse_power(level),
                  ramp_s=ramp_s)
