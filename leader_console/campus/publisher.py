"""The console publishes the manager's plan to the leader, and waits for it to be followed.

The console never computes control: it publishes the plan (a versioned, time-parameterized
:class:`~edge_agent.net.wire.LeaderPlan`) on the leader's key.  A plan counts as accepted when the
leader's own state reports following its version; until then the console republishes it (the
leader ignores duplicates and older versions, so republishing is harmless).
"""

from __future__ import annotations

import time

import zenoh

from edge_agent.config.digest import campus_digest
from edge_agent.core.participation import Exclusions
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.net import keys
from edge_agent.net.plan_channel import declare_plan_publisher
from edge_agent.net.wire import LeaderPlan, plan_version_for
from leader_console.campus.link import CampusLink


class PlanPublisher:
    """Publishes plans on the leader's key; reads the leader's acknowledgment off ``link``."""

    def __init__(self, session: zenoh.Session, link: CampusLink) -> None:
        self.link = link
        self.digest = campus_digest(link.campus)
        self._seq = 0
        # zenoh.ext: cached for leaders that (re)start while it runs (edge_agent.net.plan_channel)
        self._publisher = declare_plan_publisher(session, keys.leader_plan(link.campus.name))

    def publish(self, version: int, schedule: CommitmentSchedule, campus_time_s: float,
                exclusions: Exclusions = ()) -> None:
        """``exclusions``: the buildings that sit out which days under this version (sent as
        a v2 plan; without any, the v1 plan every leader reads)."""
        message = LeaderPlan(schema_version=plan_version_for(exclusions), sender="console",
                             seq=self._seq, tick=-1, campus_time_s=campus_time_s,
                             wall_time_s=time.time(), plan_version=version, schedule=schedule,
                             exclusions=exclusions, campus_digest=self.digest)
        self._seq += 1
        self._publisher.put(message.encode())

    def commit(self, version: int, schedule: CommitmentSchedule, campus_time_s: float,
               timeout_s: float = 10.0, every_s: float = 0.5, exclusions: Exclusions = ()
               ) -> bool:
        """Publish until the leader's state reports ``version`` (True) or the timeout."""
        view, leader_id = self.link.view, self.link.campus.leader
        deadline = time.time() + timeout_s
        while time.time() < deadline:
            self.publish(version, schedule, campus_time_s, exclusions)
            resend = time.time() + every_s
            while time.time() < min(resend, deadline):
                with view.lock:
                    leader = view.states.get(leader_id)
                if leader is not None and (leader.plan_version or -1) >= version:
                    return True
                time.sleep(0.02)
        return False
