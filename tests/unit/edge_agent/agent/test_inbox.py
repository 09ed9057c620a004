"""The neighbour inbox: each sender's message of the tick asked for, else its newest older one."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from edge_agent.inbox import BUFFER_TICKS, TickInbox


@dataclass(frozen=True)
class Message:
    tick: int


def test_collect_returns_the_tick_or_the_newest_older_message() -> None:
    inbox = TickInbox(["B1", "B2"])
    for tick in (3, 4, 6):
        inbox.put("B1", Message(tick))
    inbox.put("B2", Message(2))
    started = time.time()
    chosen = inbox.collect(4, started + 0.05, threading.Event())
    assert chosen == {"B1": Message(4), "B2": Message(2)}
    assert time.time() - started >= 0.04  # B2's tick 4 never came: waited to the deadline
    # this agent fell behind: every buffered message is newer than the tick it asks for, so it
    # gets the nearest one (a neighbour is never taken for settled while it is publishing)
    assert inbox.collect(1, time.time(), threading.Event()) == {"B1": Message(3),
                                                                 "B2": Message(2)}
    assert TickInbox(["B3"]).collect(1, time.time(), threading.Event()) == {"B3": None}


def test_collect_returns_as_soon_as_every_sender_is_in() -> None:
    inbox = TickInbox(["B1"])
    threading.Timer(0.05, inbox.put, ("B1", Message(9))).start()
    started = time.time()
    assert inbox.collect(9, started + 5.0, threading.Event()) == {"B1": Message(9)}
    assert time.time() - started < 2.0


def test_only_the_newest_ticks_are_kept() -> None:
    inbox = TickInbox(["B1"])
    for tick in range(BUFFER_TICKS + 5):
        inbox.put("B1", Message(tick))
    # tick 3 was dropped: the oldest kept (tick 5) is the nearest there is
    assert inbox.collect(3, time.time(), threading.Event()) == {"B1": Message(5)}
    assert "B1" in inbox.arrivals
