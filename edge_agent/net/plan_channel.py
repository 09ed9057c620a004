"""The leader's plan over Zenoh's own means for durable data (``zenoh.ext``).

The console publishes plans with an ``AdvancedPublisher`` that caches the newest one, sends a
heartbeat (its sequence number, once a second) and announces itself (publisher detection: a
liveliness token under ``<key>/@adv/pub/…``).  The leader subscribes with an
``AdvancedSubscriber`` that asks every publisher, present or joining later, for its cached
plan (history) and re-asks when a heartbeat shows it missed one (recovery).  So a leader that
(re)starts while a console is running gets the active plan without anyone resending it, and a
plan lost on the way (a router failing over) is recovered.  A console that has exited takes its
cache with it: what survives every restart is the leader's own checkpoint
(``edge_agent/leader_checkpoint.py``).

Both sessions need ``timestamping/enabled`` (the cache orders samples by their timestamps):
:class:`edge_agent.net.session.ZenohOptions` sets it on every session.  The access control of the
secure profile lets only ``console`` publish, cache and announce on the plan's keys
(``deploy/secure/make_certs.py``).

The other way, the leader answers queries on ``dr/<campus>/leader/accepted`` with the plan it
follows (:class:`edge_agent.net.wire.AcceptedPlan`): a console started later, on another host or
with an empty decision log, asks it for the active plan and the version to continue from
(``leader_console/decisions/adopt.py``).  A queryable rather than a second cache: the answer is
what the leader follows at the moment of asking, nothing flows while no console asks, and
"no answer within the timeout" is a definite outcome.  Only the leader may declare it and
reply, only ``console`` may ask.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import zenoh
import zenoh.ext as zext

HEARTBEAT_S = 1.0
CACHED_PLANS = 1


def declare_plan_publisher(session: zenoh.Session, key: str) -> Any:
    """The console's publisher of ``LeaderPlan`` payloads on ``key``."""
    return zext.declare_advanced_publisher(
        session, key, cache=zext.CacheConfig(max_samples=CACHED_PLANS),
        sample_miss_detection=zext.MissDetectionConfig(heartbeat=HEARTBEAT_S,
                                                       sporadic_heartbeat=None),
        publisher_detection=True)


def declare_accepted_queryable(session: zenoh.Session, key: str,
                               answer: Callable[[], bytes | None]) -> Any:
    """The leader's queryable on ``key``: replies ``answer()`` (nothing before its first tick,
    when ``answer`` returns None)."""
    def on_query(query: zenoh.Query) -> None:
        payload = answer()
        if payload is not None:
            query.reply(key, payload)
    return session.declare_queryable(key, on_query)


def declare_plan_subscriber(session: zenoh.Session, key: str,
                            callback: Callable[[zenoh.Sample], None]) -> Any:
    """The leader's subscriber: live plans, every publisher's cached one (also of publishers
    joining later), and plans a heartbeat shows were missed."""
    return zext.declare_advanced_subscriber(
        session, key, callback,
        history=zext.HistoryConfig(detect_late_publishers=True, max_samples=CACHED_PLANS),
        recovery=zext.RecoveryConfig(heartbeat=True, periodic_queries=None))
