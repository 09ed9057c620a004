"""The Zenoh key space of a campus (documented in ``docs/keys.md``).

    dr/<campus>/building/<id>/state    BuildingState, once per tick, after the control step
    dr/<campus>/building/<id>/power    PowerReading, once per tick, right after the meter read
    dr/<campus>/building/<id>/alive/<zid>
                                       liveliness token, held while the agent's session runs
    dr/<campus>/leader/plan            LeaderPlan, the manager's commitment (console → leader)
    dr/<campus>/leader/accepted        queryable of the leader: AcceptedPlan, the plan it follows
    dr/<campus>/meter/campus           CampusMeter, the campus main meter, once per tick
    dr/<campus>/building/<leader>/participation
                                       Participation, the leader's exclusions, once per tick

An agent subscribes to the ``state`` key of each of its in-neighbours, one exact key per
neighbour (never a wildcard), and the leader also to ``leader/plan`` and ``meter/campus``.
"""

from __future__ import annotations

import re

PREFIX = "dr"
_CHUNK = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


def _check(kind: str, value: str) -> str:
    if not _CHUNK.match(value):
        raise ValueError(f"{kind} {value!r} is not a valid key chunk ([A-Za-z0-9_-]{{1,64}})")
    return value


def building_state(campus: str, building: str) -> str:
    return f"{PREFIX}/{_check('campus', campus)}/building/{_check('building', building)}/state"


def building_power(campus: str, building: str) -> str:
    return f"{PREFIX}/{_check('campus', campus)}/building/{_check('building', building)}/power"


def building_alive(campus: str, building: str, session_id: str = "*") -> str:
    """The liveliness token of one session of a building (``*``: any of its sessions).

    The session's id is in the key because a restarted agent's new token and the old
    session's DELETE may reach a neighbour in either order: with one key per building the
    late DELETE would undo the new PUT and the building would look dead while it runs.
    """
    session = session_id if session_id == "*" else _check("session", session_id)
    return f"{PREFIX}/{_check('campus', campus)}/building/{_check('building', building)}/" \
        f"alive/{session}"


def all_building_alive(campus: str) -> str:
    """Wildcard for liveliness queries and subscriptions (monitoring only, never data)."""
    return f"{PREFIX}/{_check('campus', campus)}/building/*/alive/*"


def all_building_power(campus: str) -> str:
    """Wildcard read by the campus meter process only."""
    return f"{PREFIX}/{_check('campus', campus)}/building/*/power"


def all_building_state(campus: str) -> str:
    """Wildcard for monitors (console, recorder), never for an agent's observer."""
    return f"{PREFIX}/{_check('campus', campus)}/building/*/state"


def participation(campus: str, leader: str) -> str:
    """The leader's exclusions for every agent: under the leader's own keys, which only it
    may put (deploy/secure/make_certs.py), and which every agent may subscribe to."""
    return f"{PREFIX}/{_check('campus', campus)}/building/{_check('building', leader)}/" \
        "participation"


def leader_plan(campus: str) -> str:
    return f"{PREFIX}/{_check('campus', campus)}/leader/plan"


def leader_accepted(campus: str) -> str:
    """The leader's queryable: the plan it has accepted (asked by consoles)."""
    return f"{PREFIX}/{_check('campus', campus)}/leader/accepted"


def campus_meter(campus: str) -> str:
    return f"{PREFIX}/{_check('campus', campus)}/meter/campus"


_BUILDING_KEY = re.compile(
    rf"^{PREFIX}/(?P<campus>[A-Za-z0-9_-]+)/building/(?P<building>[A-Za-z0-9_-]+)/"
    r"(?P<kind>state|power|alive/(?P<session>[A-Za-z0-9_-]+))$")


def building_of(key: str) -> str | None:
    """The building id in a ``dr/<campus>/building/<id>/...`` key, else None."""
    match = _BUILDING_KEY.match(key)
    return match.group("building") if match else None


def session_of(key: str) -> str | None:
    """The session id in a ``dr/<campus>/building/<id>/alive/<zid>`` key, else None."""
    match = _BUILDING_KEY.match(key)
    return match.group("session") if match else None
