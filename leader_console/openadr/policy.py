"""The optional unattended policy of the VEN: who answers when the manager does not.

A TOML file, validated strictly (unknown keys and wrong types are errors, with the key's path):

    [policy]
    answer = "at-deadline"     # or "on-arrival": answer as soon as the preview is ready
    margin_kw = 50.0           # opt in up to the feasibility ceiling less this margin ...
    above_ceiling = "opt-out"  # ... and above it: "opt-out", or "commit-ceiling" (commit
                               #     the ceiling less the margin, below the request)
    max_commit_kw = 600.0      # never commit more than this unattended (optional)
    at_deadline = "policy"     # "policy": apply the rules above; "opt-out": always opt out
    exclude = ["B3"]           # buildings never in an OpenADR event (optional): previews and
                               #     ceilings without them, every plan the VEN commits
                               #     excludes them on its days, and the VTN is told (EiOpt)

    [signals]
    simple_levels_kw = [0.0, 100.0, 300.0, 500.0]   # SIMPLE levels 0-3 in kW
    [signals.load_control_level_offsets_kw]          # LOAD_CONTROL x-loadControlLevelOffset:
    "-1" = 120.0                                     # the program's levels in kW shed

Without a policy file the VEN never opts in on its own: an event still pending at its
response deadline is opted out (logged as automatic, who = ``ven``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from edge_agent.config.toml_file import read_toml
from leader_console.openadr.signals import SignalConfig


class PolicyRules(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)
    answer: Literal["at-deadline", "on-arrival"] = "at-deadline"
    margin_kw: float = Field(default=50.0, ge=0, allow_inf_nan=False)
    above_ceiling: Literal["opt-out", "commit-ceiling"] = "opt-out"
    max_commit_kw: float | None = Field(default=None, gt=0, allow_inf_nan=False)
    at_deadline: Literal["policy", "opt-out"] = "policy"
    # left out of every OpenADR plan (edge_agent/core/participation.py; beyond the paper)
    exclude: tuple[str, ...] = ()


class PolicyFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=True)
    policy: PolicyRules | None = None
    signals: SignalConfig = SignalConfig()


class PolicyError(ValueError):
    pass


def load_policy(path: Path) -> PolicyFile:
    data = read_toml(path, "VEN policy file", PolicyError)
    if isinstance(data.get("policy", {}).get("exclude"), list):
        data["policy"]["exclude"] = tuple(data["policy"]["exclude"])
    if isinstance(data.get("signals", {}).get("simple_levels_kw"), list):
        data["signals"]["simple_levels_kw"] = tuple(data["signals"]["simple_levels_kw"])
    try:
        return PolicyFile.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(str(p) for p in e['loc'])}: {e['msg']}"
                             for e in exc.errors())
        raise PolicyError(f"{path}: {problems}") from None


@dataclass(frozen=True)
class Answer:
    opt_in: bool
    commit_kw: float | None  # None: as requested
    reason: str


def answer(rules: PolicyRules | None, request_kw: float, ceiling_kw: float,
           at_deadline: bool) -> Answer:
    """What the policy answers to a request of ``request_kw`` (peak) against the ceiling."""
    if rules is None:
        return Answer(False, None, "no policy: opted out at the response deadline")
    if at_deadline and rules.at_deadline == "opt-out":
        return Answer(False, None, "policy: opt out at the deadline")
    limit = ceiling_kw - rules.margin_kw
    if rules.max_commit_kw is not None:
        limit = min(limit, rules.max_commit_kw)
    if request_kw <= limit:
        return Answer(True, None, f"policy: {request_kw:g} kW is within {limit:.1f} kW "
                                  f"(ceiling {ceiling_kw:.1f} kW less {rules.margin_kw:g} kW)")
    if rules.above_ceiling == "commit-ceiling" and limit > 0:
        return Answer(True, round(limit, 1), f"policy: {request_kw:g} kW is above "
                      f"{limit:.1f} kW; committing {limit:.1f} kW")
    return Answer(False, None, f"policy: {request_kw:g} kW is above {limit:.1f} kW "
                               f"(ceiling {ceiling_kw:.1f} kW less {rules.margin_kw:g} kW)")
