"""The leader's plan over Zenoh's own means for durable data (``zenoh.ext``), and its answer.

The console's advanced publisher caches the newest plan and announces itself; the leader's
advanced subscriber asks every publisher, present or joining later, for its cached plan
(history) and asks again when a heartbeat shows it missed one (missed-sample repair, zenoh.ext's
``RecoveryConfig``).  The leader's queryable on ``dr/<campus>/leader/accepted`` tells a console
the plan it follows.  Why, and who may use which key: docs/keys.md, "Plans" and "Accepted plan".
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
