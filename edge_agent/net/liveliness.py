"""Who is alive: a building is alive while any of its sessions holds a liveliness token.

Each agent session declares ``dr/<campus>/building/<id>/alive/<zid>`` (keys.building_alive).
The session's id is in the key because a restarted agent's new token and the old session's
DELETE (by lease, ~10 s after a power cut) may arrive in either order: a building counts as
alive while the set of its sessions holding a token is not empty.  The agent (its in-neighbours)
and the console (every building) keep this one table; it knows nothing of zenoh, only keys.
"""

from __future__ import annotations

from dataclasses import dataclass

from edge_agent.net import keys


@dataclass(frozen=True)
class Change:
    """One liveliness sample applied: the building, and whether it was and is alive (``was``
    None: never heard of before)."""

    building: str
    was: bool | None
    now: bool


class LivelinessTable:
    """The sessions of each building that hold a token.  Each building's set is replaced whole
    on a change, so a reader on another thread sees the old set or the new one."""

    def __init__(self) -> None:
        self._held: dict[str, frozenset[str]] = {}

    def apply(self, key: str, put: bool) -> Change | None:
        """A liveliness PUT (``put``) or DELETE on ``key``; None if it is not a token's key."""
        building, session = keys.building_of(key), keys.session_of(key)
        if building is None or session is None:
            return None
        before = self._held.get(building)
        held = before or frozenset()
        held = held | {session} if put else held - {session}
        self._held[building] = held
        return Change(building, None if before is None else bool(before), bool(held))

    def alive(self, building: str) -> bool | None:
        """Whether any session of ``building`` holds a token (None: never heard of)."""
        held = self._held.get(building)
        return None if held is None else bool(held)
