"""What the VEN owes the VTN, sent when it is reachable: answers first, then reports.

Answers (2.0b: ``oadrCreatedEvent``; 3: the answer report) go in the order they were
decided; one the VTN refuses keeps the VTN's reason and is not resent. An answer to an event
whose ``responseRequired`` is ``never`` is never sent: it stays in the store (what the
campus does) marked :data:`NOT_ASKED`. Reports go oldest
first; one older than the maximum age by the time it could be sent, or refused by the VTN, is
marked ``unsent`` with the reason. An unreachable VTN stops the round (the rest waits in the
store for the next).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any, Protocol

from leader_console.openadr.store import EventRow, Response, VenStore

log = logging.getLogger("leader_console.openadr.service")
NOT_ASKED = "not sent: the VTN asks no response (responseRequired never)"


class VtnClient(Protocol):
    """What the outbox needs of a VEN's client (2.0b: ``client.py``; 3: ``v3/client.py``).
    ``last_error`` after a failed send says ``unreachable: …`` or ``refused: …``."""

    last_error: str | None

    async def send_answer(self, row: EventRow | None, response: Response) -> bool: ...

    async def send_report(self, stored: dict[str, Any]) -> bool: ...


class Outbox:
    def __init__(self, store: VenStore, client: VtnClient, note: Callable[[str], None],
                 report_max_age: float) -> None:
        self.store, self.client, self.note = store, client, note
        self.report_max_age = report_max_age

    # sending ---------------------------------------------------------------------------
    async def send_answers(self) -> None:
        for response in self.store.responses(unsent_only=True):
            if response.error is not None and not response.error.startswith("unreachable"):
                continue  # refused by the VTN: kept with its reason, not retried
            row = self.store.event(response.event_id, response.modification_number)
            if row is not None and row.event is not None and not row.event.response_required:
                self.store.mark_response(response.id, None, NOT_ASKED)
                log.info("event %s mod %d: %s, nothing sent (%s)", response.event_id,
                         response.modification_number, response.opt_type, NOT_ASKED)
                continue
            sent = await self.client.send_answer(row, response)
            error = self.client.last_error
            self.store.mark_response(response.id, time.time() if sent else None, error)
            if sent:
                log.info("told the VTN: event %s mod %d %s", response.event_id,
                         response.modification_number, response.opt_type)
                self.note(f"told the VTN: event {response.event_id} mod "
                          f"{response.modification_number} {response.opt_type} (by "
                          f"{response.who}{', automatic' if response.automatic else ''})")
            elif error is not None and error.startswith("unreachable"):
                return
            else:
                log.warning("VTN refused our answer to event %s: %s", response.event_id, error)

    async def send_reports(self) -> None:
        for report in self.store.reports("pending"):
            age = time.time() - report.created_s
            if age > self.report_max_age:
                self.store.mark_report(report.id, "unsent", f"older than "
                                       f"{self.report_max_age:g} s when it could be sent")
                continue
            if await self.client.send_report(report.payload):
                self.store.mark_report(report.id, "sent")
                continue
            error = self.client.last_error or "unknown"
            if error.startswith("unreachable"):
                return
            self.store.mark_report(report.id, "unsent", error)
