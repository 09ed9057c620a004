"""Buildings excluded from DR, told to the VTN (OpenADR 2.0b EiOpt availability).

A building can sit out DR for an interval ("skip B3 today": surgery, an exam, a critical
load). The list of such exclusions is made elsewhere (``leader-console exclude``, issue 22
item 4); this module is how it reaches the utility:

* :func:`from_participation` turns the console's exclusions (a building, local days:
  ``edge_agent/core/participation.py``) into intervals [first midnight, the midnight after the
  last day); :func:`tell_exclusions` makes them the store's after every decision that the
  leader accepted (``leader_console/decisions/decide.py``), so the VEN's work loop sends them;
* :func:`set_exclusions` makes a list of :class:`Exclusion` (building, campus interval,
  reason) the exclusions of the VEN store: each new one is stored with a fresh opt id, each
  stored one no longer in the list is withdrawn. Any process may call it (the store is
  shared, as ``respond`` shares it); the running VEN sends what changed.
* :func:`send_availability` (the 2.0b VEN's work loop, while the VTN is reachable) tells the
  VTN: each new exclusion is an ``oadrCreateOpt`` of ``optType`` ``optOut``, ``optReason``
  ``notParticipating``, one ``eiTarget`` ``resourceID`` = the building (the resources of the
  ``TELEMETRY_STATUS`` report) and a ``vavailability`` of one component, the interval (the
  times the resource is *not* available, for an ``optOut``); a withdrawn one is an
  ``oadrCancelOpt`` of its opt id. An exclusion that is over before the VTN could be told,
  or withdrawn before it was sent, is not sent; one the VTN refuses keeps the VTN's reason.

Campus instants map to the VTN's (UTC) times through the campus clock: the identity at real
time (the one time law), the leader's published clock on an accelerated test campus.
"""

from __future__ import annotations

import datetime as dt
import logging
import sqlite3
import sys
import time
import uuid
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Protocol

from pydantic import BaseModel, ConfigDict, Field, model_validator

from edge_agent.clock.calendar import CampusCalendar
from edge_agent.config.campus import CampusConfig
from edge_agent.core import participation
from leader_console.openadr.store import Availability, VenStore

log = logging.getLogger("leader_console.openadr.service")


class Exclusion(BaseModel):
    """``building`` takes no part in DR over [start_s, end_s) (campus instants)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    building: str = Field(min_length=1)
    start_s: float
    end_s: float
    reason: str = ""

    @model_validator(mode="after")
    def _ordered(self) -> Exclusion:
        if self.end_s <= self.start_s:
            raise ValueError(f"exclusion of {self.building}: end {self.end_s:g} is not after "
                             f"start {self.start_s:g}")
        return self


def set_exclusions(store: VenStore, exclusions: Iterable[Exclusion],
                   config: CampusConfig | None = None) -> tuple[int, int]:
    """Make ``exclusions`` the VEN's (the VTN is told by the running VEN); (added,
    withdrawn). ValueError naming a building that is not the campus's."""
    wanted = list(exclusions)
    if config is not None:
        unknown = sorted({e.building for e in wanted} - set(config.ids))
        if unknown:
            raise ValueError(f"exclusions: {', '.join(unknown)} not a building of campus "
                             f"{config.name} ({', '.join(config.ids)})")
    return store.set_exclusions([(e.building, e.start_s, e.end_s, e.reason) for e in wanted],
                                lambda: str(uuid.uuid4()))


def from_participation(exclusions: Iterable[participation.Exclusion],
                       calendar: CampusCalendar) -> list[Exclusion]:
    """The console's exclusions by local day as campus intervals: from the first day's
    midnight to the midnight after the last (a 23- or 25-hour day included)."""
    one = dt.timedelta(days=1)
    return [Exclusion(building=e.building, start_s=calendar.midnight(e.first_day),
                      end_s=calendar.midnight(e.last_day + one), reason=e.reason)
            for e in exclusions]


def telling(store_path: Path, config: CampusConfig
            ) -> Callable[[participation.Exclusions, float], None]:
    """``DecisionSettings.on_exclusions`` for the VEN store at ``store_path``: every accepted
    decision's exclusions go to the store (said in one line on stderr), which the VEN sends."""
    def tell(exclusions: participation.Exclusions, now_s: float) -> None:
        try:
            added, withdrawn = tell_exclusions(store_path, exclusions, config, now_s)
        except (OSError, ValueError, sqlite3.Error) as exc:
            print(f"leader-console: the VEN store {store_path} was not told the exclusions "
                  f"({exc})", file=sys.stderr)
            return
        if added or withdrawn:
            print(f"leader-console: VEN store {store_path}: {added} exclusion(s) added, "
                  f"{withdrawn} withdrawn; the VEN tells the VTN (EiOpt)", file=sys.stderr)
    return tell


def tell_exclusions(store_path: Path, exclusions: Iterable[participation.Exclusion],
                    config: CampusConfig, now_s: float) -> tuple[int, int]:
    """Make the console's ``exclusions`` (those not over at campus instant ``now_s``) the VEN
    store's at ``store_path``, keeping the stored ones already over (the log forgets them;
    the VTN is not to be told to cancel the past); (added, withdrawn)."""
    store = VenStore(store_path)
    try:
        past = [Exclusion(building=r.building, start_s=r.start_s, end_s=r.end_s,
                          reason=r.reason)
                for r in store.availability() if r.wanted and r.end_s <= now_s]
        return set_exclusions(store, [*past, *from_participation(exclusions, config.calendar)],
                              config)
    finally:
        store.close()


class OptClient(Protocol):
    """What :func:`send_availability` needs of the 2.0b client (``client.py``)."""

    last_error: str | None

    async def send_create_opt(self, opt_id: str, resource_id: str, start_s: float,
                              duration_s: float) -> bool: ...

    async def send_cancel_opt(self, opt_id: str) -> bool: ...


async def send_availability(store: VenStore, client: OptClient,
                            wall_of: Callable[[float], float] | None,
                            note: Callable[[str], None]) -> None:
    """Tell the VTN what changed (``wall_of``: campus instant → unix time; None while the
    campus clock is not known: nothing is sent yet)."""
    if wall_of is None:
        return
    for row in store.availability():
        if row.to_create:
            sent = await _create(store, client, row, wall_of)
        elif row.to_cancel:
            sent = await client.send_cancel_opt(row.opt_id)
            _mark(store, client, row, sent, "cancelled", note)
            continue
        else:
            continue
        if sent is not None:
            _mark(store, client, row, sent, "excluded", note)
        if client.last_error is not None and client.last_error.startswith("unreachable"):
            return


async def _create(store: VenStore, client: OptClient, row: Availability,
                  wall_of: Callable[[float], float]) -> bool | None:
    """Send the opt of ``row``; None if there is nothing to send (over, or withdrawn)."""
    start, end = wall_of(row.start_s), wall_of(row.end_s)
    if end <= time.time():
        store.mark_availability(row.opt_id, error="over before the VTN could be told")
        return None
    return await client.send_create_opt(row.opt_id, row.building, start, end - start)


def _mark(store: VenStore, client: OptClient, row: Availability, sent: bool, what: str,
          note: Callable[[str], None]) -> None:
    error = client.last_error
    if sent:
        when = time.time()
        store.mark_availability(row.opt_id, created_s=when if what == "excluded" else None,
                                cancelled_s=when if what == "cancelled" else None)
        log.info("told the VTN: %s %s (opt %s)", row.building, what, row.opt_id)
        note(f"told the VTN: {row.building} {what} from DR (opt {row.opt_id})")
    elif error is not None and not error.startswith("unreachable"):
        store.mark_availability(row.opt_id, error=error)
        log.warning("VTN refused the opt of %s (%s): %s", row.building, what, error)
