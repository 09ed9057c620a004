"""Telling the manager: an event arrived, its deadline is near and unanswered, a policy answered.

Each notice is one JSON document (:func:`notice`): the event, its request, its deadline, the
preview's ceiling when there is one, the answer when there is one, and the command that
answers it.  It goes to every configured channel:

* ``--notify CMD``: the command (split like a shell line, never run by a shell) with the
  document on its standard input, killed if it runs longer than ``--notify-timeout``;
* ``--mail-to``: a message through the SMTP relay (:mod:`leader_console.openadr.mail`);
* always the VEN's log.

A notice never blocks the VEN: it is queued, logged in the VEN store's ``notifications``
table as ``queued``, and run as a task of its own that records ``ok`` or ``failed`` with the
reason; at most :data:`MAX_RUNNING` run at once, the others wait their turn.
"""

from __future__ import annotations

import asyncio
import json
import logging
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any, Literal

from leader_console.openadr.mail import MailSettings, send_mail
from leader_console.openadr.store import EventRow, Response, VenStore

log = logging.getLogger("leader_console.openadr.service")
Kind = Literal["arrived", "reminder", "answered"]
MAX_RUNNING = 4
OUTPUT_KEPT = 300  # characters of a failed command's stderr kept in the store


@dataclass(frozen=True)
class NotifySettings:
    command: tuple[str, ...] | None = None
    remind_before_s: float = 1800.0  # wall s before the deadline of an unanswered event
    timeout_s: float = 30.0
    mail: MailSettings | None = None


def _iso(unix_s: float | None) -> str | None:
    return None if unix_s is None else datetime.fromtimestamp(unix_s, UTC).isoformat()


def notice(kind: Kind, campus: str, protocol: str, row: EventRow,
           answer: Response | None = None, now_s: float | None = None) -> dict[str, Any]:
    """The document every channel gets."""
    now_s = time.time() if now_s is None else now_s
    preview = row.preview or {}
    return {
        "kind": kind, "campus": campus, "openadr": protocol, "event_id": row.event_id,
        "modification_number": row.modification_number,
        "status": row.display_status(now_s),
        "request": None if row.event is None else row.event.describe(),
        "start": None if row.event is None else _iso(row.event.start_s),
        "end": None if row.event is None else _iso(row.event.end_s),
        "deadline": _iso(row.deadline_s),
        "deadline_in_s": None if row.deadline_s is None else round(row.deadline_s - now_s),
        "refused_reason": row.refused_reason,
        "preview": None if row.preview is None else {
            k: preview.get(k) for k in ("peak_kw", "ceiling_kw", "feasible")},
        "answer": None if answer is None else {
            "opt_type": answer.opt_type, "commit_kw": answer.commit_kw, "who": answer.who,
            "automatic": answer.automatic, "reason": answer.reason},
        "respond": f"leader-console respond {row.event_id} --opt-in [--commit KW] | --opt-out",
        "sent_at": _iso(now_s)}


def subject(document: dict[str, Any]) -> str:
    said = {"arrived": "arrived", "reminder": "deadline near, unanswered",
            "answered": "answered automatically"}[document["kind"]]
    return f"[{document['campus']}] OpenADR event {document['event_id']} {said}"


class Notifier:
    def __init__(self, settings: NotifySettings, store: VenStore, campus: str,
                 protocol: str) -> None:
        self.settings, self.store, self.campus, self.protocol = (settings, store, campus,
                                                                 protocol)
        self.running = asyncio.Semaphore(MAX_RUNNING)
        self.tasks: set[asyncio.Task[None]] = set()

    def notify(self, kind: Kind, row: EventRow, answer: Response | None = None) -> None:
        """Queue the notice on every channel; returns at once."""
        document = notice(kind, self.campus, self.protocol, row, answer)
        log.warning("notice: event %s mod %d %s (deadline in %s s)", row.event_id,
                    row.modification_number, kind, document["deadline_in_s"])
        self.store.add_notification(row.event_id, row.modification_number, kind, "log", "ok")
        if self.settings.command:
            self._queue(row, kind, "command", self._run_command(document))
        if self.settings.mail is not None:
            self._queue(row, kind, "mail", self._mail(document))

    def _queue(self, row: EventRow, kind: str, channel: str, job: Any) -> None:
        entry = self.store.add_notification(row.event_id, row.modification_number, kind,
                                            channel, "queued")

        async def run() -> None:
            async with self.running:
                try:
                    detail = await job
                    outcome = "ok"
                except Exception as exc:  # every failure is recorded, none stops the VEN
                    outcome, detail = "failed", f"{type(exc).__name__}: {exc}"[:OUTPUT_KEPT]
                    log.warning("notice by %s failed: %s", channel, detail)
            self.store.set_notification_outcome(entry, outcome, detail)
        task = asyncio.get_running_loop().create_task(run())
        self.tasks.add(task)
        task.add_done_callback(self.tasks.discard)

    async def _run_command(self, document: dict[str, Any]) -> str:
        assert self.settings.command is not None
        process = await asyncio.create_subprocess_exec(
            *self.settings.command, stdin=asyncio.subprocess.PIPE,
            stdout=asyncio.subprocess.DEVNULL, stderr=asyncio.subprocess.PIPE)
        try:
            _, err = await asyncio.wait_for(process.communicate(
                json.dumps(document).encode()), self.settings.timeout_s)
        except TimeoutError:
            process.kill()
            await process.wait()
            raise TimeoutError(f"killed after {self.settings.timeout_s:g} s") from None
        if process.returncode != 0:
            raise RuntimeError(f"exit {process.returncode}: "
                               f"{err.decode(errors='replace').strip()}")
        return "exit 0"

    async def _mail(self, document: dict[str, Any]) -> str:
        assert self.settings.mail is not None
        body = json.dumps(document, indent=2)
        await asyncio.wait_for(asyncio.to_thread(send_mail, self.settings.mail,
                                                 subject(document), body),
                               self.settings.timeout_s)
        return f"sent to {', '.join(self.settings.mail.to)}"

    async def drain(self, timeout_s: float = 5.0) -> None:
        """Let the queued notices finish (at shutdown), at most ``timeout_s``."""
        if self.tasks:
            await asyncio.wait(set(self.tasks), timeout=timeout_s)
