"""Which router a client session uses, and failovers between routers, in the process's log.

A client lists every router of the campus (``--connect`` repeated, or the secure profile's
configuration) and uses one; when that one's transport closes (router dead, link down) the
session connects to another.  Each change is logged once, with the time the session spent
without a router, so an operator (and the failover test) sees it in the journal::

    zenoh: connected to router 5e1c… (router)
    zenoh: lost router 5e1c…
    zenoh: connected to router a07f… (router), 9 ms after losing one
"""

from __future__ import annotations

import logging
import threading
import time

import zenoh


class RouterWatch:
    def __init__(self, logger: logging.Logger) -> None:
        self.log = logger
        self.lost_at: float | None = None
        self.failovers = 0
        self._lock = threading.Lock()

    def on_event(self, event: zenoh.TransportEvent) -> None:
        transport = event.transport
        if "router" not in str(transport.whatami).lower():  # a client sees only routers
            return
        with self._lock:
            if event.kind == zenoh.SampleKind.DELETE:
                self.lost_at = time.monotonic()
                self.log.warning("zenoh: lost router %s", transport.zid)
                return
            if self.lost_at is None:
                self.log.info("zenoh: connected to router %s", transport.zid)
                return
            gap_ms = 1e3 * (time.monotonic() - self.lost_at)
            self.lost_at = None
            self.failovers += 1
        self.log.warning("zenoh: connected to router %s, %.0f ms after losing one",
                         transport.zid, gap_ms)


def watch_routers(session: zenoh.Session, logger: logging.Logger) -> RouterWatch:
    """Log the session's router changes (the listener lives as long as the session)."""
    watch = RouterWatch(logger)
    session.info.declare_transport_events_listener(watch.on_event, history=True)
    return watch
