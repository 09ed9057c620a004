"""An OpenADR event of the VEN's store as a settlement window and commitment.

The VEN (``leader_console/openadr/store.py``) keeps the events it received and the answers in
``<campus>-ven.sqlite``.  Settlement needs of an event: its start
and duration (unix s; the event's day is the campus's local date of its start, see
``docs/settlement.md``), and what was committed: the opt-in's kW, else the event's requested
level per interval if the opt-in named none, 0 if the campus opted out.  ``VenStore.event``
and ``VenStore.accepted`` are the only calls made, here, so that a change of the store's API
touches this file alone.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from edge_agent.clock.calendar import UTC, CampusCalendar
from edge_agent.core.arrays import FloatArray
from leader_console.openadr.store import VenStore
from leader_console.settlement.baseline import BaselineError, EventWindow


def ven_event(store_path: Path, event_id: str, calendar: CampusCalendar = UTC
              ) -> tuple[EventWindow, Any, str]:
    """(window, commitment function of campus instants or None, its source)."""
    if not store_path.exists():
        raise BaselineError(f"no VEN store at {store_path}: give the event as DATE "
                            "HH:MM-HH:MM, or --ven-store FILE")
    store = VenStore(store_path)
    try:
        row = store.event(event_id)
        accepted = store.accepted(event_id)
    finally:
        store.close()
    if row is None:
        raise BaselineError(f"no event {event_id!r} in the VEN store {store_path}")
    return from_ven(event_id, row, accepted, calendar)


def ven_event_days(store_path: Path, calendar: CampusCalendar = UTC) -> set[Any]:
    """The local days of every event the utility sent (opted in or not): the utility counts
    them as event days, never as similar days of a baseline."""
    if not store_path.exists():
        return set()
    store = VenStore(store_path)
    try:
        return {calendar.day_of(float(r.event.start_s)) for r in store.events()
                if r.event is not None}
    finally:
        store.close()


def from_ven(event_id: str, row: Any, accepted: Any, calendar: CampusCalendar = UTC
             ) -> tuple[EventWindow, Any, str]:
    """The window and commitment of a VEN store row (``.event`` with ``start_s``,
    ``duration_s``, ``intervals`` of ``start_s``/``duration_s``/``shed_kw``; ``.status``)
    and its accepted answer (``(row, response)`` with ``response.commit_kw``, ``.who``,
    ``.automatic``), or None."""
    event = row.event if accepted is None else (accepted[0].event or row.event)
    if event is None:
        raise BaselineError(f"VEN event {event_id!r} could not be read ({row.status})")
    day = calendar.day_of(float(event.start_s))
    start = float(calendar.seconds_of_day(float(event.start_s)))
    window = EventWindow(day, start, min(start + float(event.duration_s), 86400.0), calendar)
    begin, finish = float(event.start_s), float(event.start_s) + float(event.duration_s)
    if accepted is None:
        if row.status == "opted-out":
            return window, lambda t: np.zeros_like(t), f"VEN event {event_id}: opted out"
        return window, None, f"unknown: VEN event {event_id} is {row.status}, not opted in"
    response = accepted[1]
    who = f"{response.who}{' (automatic)' if response.automatic else ''}"
    if response.commit_kw is not None:
        level = float(response.commit_kw)

        def committed(t: FloatArray) -> FloatArray:
            return np.where((t >= begin) & (t < finish), level, 0.0)
        return window, committed, f"VEN event {event_id}: {level:g} kW committed by {who}"
    spans = [(float(i.start_s), float(i.start_s) + float(i.duration_s), float(i.shed_kw))
             for i in event.intervals]

    def requested(t: FloatArray) -> FloatArray:
        out = np.zeros_like(t)
        for a, b, kw in spans:
            out[(t >= a) & (t < b)] = kw
        return out
    return window, requested, f"VEN event {event_id}: opted in by {who} at the requested levels"
