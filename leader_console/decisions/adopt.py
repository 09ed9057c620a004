"""A console started later adopts the leader's accepted plan into its decision log.

The decision log is the console's memory of the active plan and of the next plan version.  A
console started on another host (an empty log) or after another console's decisions (a stale
log) would say "no active plan" or publish v1, which the leader ignores as not newer than the
version it follows.  So every command that needs the active plan first asks the leader
(``dr/<campus>/leader/accepted``, :class:`edge_agent.net.wire.AcceptedPlan`, answered by its
queryable) and reconciles:

- the leader's plan is newer than the log's newest entry (or the same version with another
  schedule: the leader's is the one that runs): it is appended to the log as an ``adopt``
  decision, said in one line, and used;
- the log's is newer (a plan published, not yet accepted): the log's is kept;
- the same plan, or a leader that follows no console plan (version −1): nothing to do;
- no answer within :data:`ASK_TIMEOUT_S`: the log is used as it is, and the console says so.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass
from typing import Literal

import zenoh

from edge_agent.clock.calendar import UTC, CampusCalendar
from edge_agent.config.campus import CampusConfig
from edge_agent.net import keys
from edge_agent.net.wire import AcceptedPlan, Decoder
from leader_console.decisions.log import Decision, DecisionLog, operator_name

ASK_TIMEOUT_S = 2.0  # the leader answers within milliseconds on a live link

Outcome = Literal["adopt", "keep", "same", "no-plan", "no-answer"]


@dataclass(frozen=True)
class Reconciled:
    outcome: Outcome
    note: str | None  # one line for the manager, or None when nothing is worth saying
    # the leader's answer, if any (also a plan of its own, version −1: --scenario/--schedule)
    accepted: AcceptedPlan | None = None


def reconcile(newest: Decision | None, accepted: AcceptedPlan | None, leader: str,
              calendar: CampusCalendar = UTC
              ) -> Reconciled:
    """What to do with the leader's accepted plan against the log's newest decision."""
    if accepted is None:
        return Reconciled("no-answer", f"no valid answer from the leader {leader} about "
                          "its accepted plan: using this console's decision log as it is")
    if accepted.plan_version < 1:
        return Reconciled("no-plan", None)
    if newest is None or accepted.plan_version > newest.plan_version or (
            accepted.plan_version == newest.plan_version
            and (accepted.schedule, accepted.exclusions) != (newest.schedule,
                                                             newest.exclusions)):
        return Reconciled("adopt", f"adopted plan v{accepted.plan_version} from the leader "
                          f"{leader}: {accepted.schedule.describe(calendar)}")
    if newest.plan_version > accepted.plan_version:
        return Reconciled("keep", f"the leader {leader} follows plan v{accepted.plan_version}; "
                          f"this log's v{newest.plan_version} is newer (not accepted yet): "
                          "keeping it")
    return Reconciled("same", None)


def adopted_decision(accepted: AcceptedPlan, campus: str, now_s: float) -> Decision:
    """The log entry of an adopted plan: the leader follows it (acknowledged)."""
    return Decision.versioned(
        campus=campus, operator=operator_name(), action="adopt",
        plan_version=accepted.plan_version, wall_time_s=time.time(), campus_time_s=now_s,
        schedule=accepted.schedule, request=f"adopted from the leader {accepted.sender}'s "
        "accepted plan", preview={}, acknowledged=True, adopted_from=accepted.sender,
        exclusions=accepted.exclusions)


def ask_leader(session: zenoh.Session, campus: CampusConfig, decoder: Decoder,
               timeout_s: float = ASK_TIMEOUT_S) -> AcceptedPlan | None:
    """The leader's accepted plan (validated like every message: sender, campus file), or
    None without a valid answer within ``timeout_s``."""
    key = keys.leader_accepted(campus.name)
    best: AcceptedPlan | None = None
    for reply in session.get(key, timeout=timeout_s):
        if reply.ok is None:
            continue
        answer = decoder.decode(reply.ok.payload.to_bytes(), AcceptedPlan, key,
                                expected_sender=campus.leader)
        if answer is not None and (best is None or answer.plan_version > best.plan_version):
            best = answer
    return best


def adopt_leader_plan(session: zenoh.Session, campus: CampusConfig, decoder: Decoder,
                      log: DecisionLog, now_s: float, timeout_s: float = ASK_TIMEOUT_S
                      ) -> Reconciled:
    """Ask the leader, append its plan to ``log`` if it is newer, say so in one line (on
    stderr, so that ``--json`` output stays one document)."""
    accepted = ask_leader(session, campus, decoder, timeout_s)
    result = reconcile(log.latest(campus.name), accepted, campus.leader, campus.calendar)
    if result.outcome == "adopt":
        assert accepted is not None
        log.append(adopted_decision(accepted, campus.name, now_s))
    if result.note is not None:
        print(f"leader-console: {result.note}", file=sys.stderr)
    return dataclasses.replace(result, accepted=accepted)
