"""The leader's accepted plan and trajectory state, checkpointed every tick, resumed on restart.

A leader restarted mid-event must not forget the manager's commitment (the console's
``start`` has long exited) nor restart its reference from ε_ref = ½: it resumes the plan it
had accepted (version and schedule) and the trajectory generator's state (ε_ref, the campus
loop's integral correction and its metered baseline, the previous effective commitment), then
advances the reference over the ticks it missed, open loop (no meter readings of the gap), so
that its first reference is where the uninterrupted run's would be.  After the event it also
keeps the recovery leg's cap, resolved once at the event's end: a leader restarted during the
recovery resumes that recovery.

The file is ``--plant-state FILE`` + ``.leader`` (the systemd unit's StateDirectory), written
atomically (temporary file + rename: a kill leaves the old or the new checkpoint), validated
strictly on load; a file of another campus (digest) or a broken one is not used, with a warning.
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from edge_agent.core.participation import Exclusion, Exclusions
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.trajectory import TrajectoryGenerator


class LeaderCheckpoint(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

    schema_version: Literal[1] = 1
    campus_digest: str
    plan_version: int = Field(ge=-1)  # −1: no console plan (--scenario/--schedule or idle)
    schedule: CommitmentSchedule
    campus_time_s: float  # the tick whose reference was computed last
    comfort_index: float = Field(ge=-5.0, le=6.0)  # ε_ref for the next tick
    correction_kw: float
    baseline_power_kw: float | None
    baseline_ambient: float
    previous_effective_kw: float | None
    # the plan's exclusions (edge_agent/core/participation.py); none in an older checkpoint
    exclusions: tuple[Exclusion, ...] = ()
    # the recovery leg's cap, resolved once when the event ended (edge_agent/core/recovery.py):
    # a leader restarted during the recovery resumes that recovery, not one planned anew
    # from the comfort index of its restart (None: not resolved yet, or an older checkpoint)
    recovery_cap_kw: float | None = None
    recovery_start_comfort_index: float | None = None
    recovery_impossible: bool = False


def capture(generator: TrajectoryGenerator, plan_version: int, campus_time_s: float, digest: str,
            exclusions: Exclusions = ()) -> LeaderCheckpoint:
    loop = generator.loop
    return LeaderCheckpoint(
        campus_digest=digest, plan_version=plan_version, schedule=generator.schedule,
        campus_time_s=campus_time_s, comfort_index=float(generator.comfort_index),
        correction_kw=float(loop.correction_kw), baseline_power_kw=loop.baseline_power_kw,
        baseline_ambient=float(loop.baseline_ambient),
        previous_effective_kw=generator._previous_effective, exclusions=exclusions,
        recovery_cap_kw=generator.recovery.cap_kw,
        recovery_start_comfort_index=generator.recovery.start_comfort_index,
        recovery_impossible=generator.recovery.impossible)


def resume(generator: TrajectoryGenerator, checkpoint: LeaderCheckpoint, next_tick_s: float,
           step_s: float) -> int:
    """Put ``generator`` in the checkpoint's state and advance it over the ticks between the
    checkpoint and ``next_tick_s`` (open loop); returns the number of ticks advanced."""
    generator.replace_schedule(checkpoint.schedule)
    generator.comfort_index = checkpoint.comfort_index
    generator.loop.correction_kw = checkpoint.correction_kw
    generator.loop.baseline_power_kw = checkpoint.baseline_power_kw
    generator.loop.baseline_ambient = checkpoint.baseline_ambient
    generator._previous_effective = checkpoint.previous_effective_kw
    generator.recovery.cap_kw = checkpoint.recovery_cap_kw
    generator.recovery.start_comfort_index = checkpoint.recovery_start_comfort_index
    generator.recovery.impossible = checkpoint.recovery_impossible
    missed = max(0, math.ceil((next_tick_s - checkpoint.campus_time_s) / step_s - 1e-9) - 1)
    for j in range(1, missed + 1):
        generator.reference(checkpoint.campus_time_s + j * step_s)
    return missed


class LeaderCheckpointFile:
    def __init__(self, path: Path, digest: str, log: logging.Logger) -> None:
        self.path = path
        self.digest = digest
        self.log = log

    def save(self, checkpoint: LeaderCheckpoint) -> None:
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(checkpoint.model_dump_json())
        os.replace(tmp, self.path)

    def load(self) -> LeaderCheckpoint | None:
        """The checkpoint if there is a usable one (else None, saying why)."""
        if not self.path.exists():
            return None
        try:
            checkpoint = LeaderCheckpoint.model_validate_json(self.path.read_text())
        except (OSError, ValueError, ValidationError) as exc:
            self.log.warning("leader state %s not used: %s", self.path,
                             str(exc).splitlines()[0])
            return None
        if checkpoint.campus_digest != self.digest:
            self.log.warning("leader state %s is of another campus file (digest %s, ours %s): "
                             "not used", self.path, checkpoint.campus_digest, self.digest)
            return None
        return checkpoint
