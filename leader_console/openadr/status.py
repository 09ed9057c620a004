"""The OpenADR part of ``leader-console status``: each event of the VEN store, its deadline,
its ceiling and who answered what; a test event shown as one (status ``test``: acknowledged,
nothing committed), and an event whose VTN asks no response said so."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from leader_console.openadr.store import VenStore


def status_section(path: Path) -> tuple[list[dict[str, Any]], str]:
    """The VEN store's events for ``status``: as data and as text (empty without a store)."""
    if not path.exists():
        return [], ""
    store = VenStore(path)
    try:
        now = time.time()
        rows: list[dict[str, Any]] = []
        for row in store.events():
            said = store.response(row.event_id, row.modification_number)
            rows.append({
                "event_id": row.event_id, "modification_number": row.modification_number,
                "status": row.display_status(now),
                "request": None if row.event is None else row.event.describe(),
                "deadline_in_s": None if row.deadline_s is None else round(row.deadline_s - now),
                "ceiling_kw": (row.preview or {}).get("ceiling_kw"),
                "feasible": (row.preview or {}).get("feasible"),
                "answer": None if said is None else {
                    "opt_type": said.opt_type, "commit_kw": said.commit_kw, "who": said.who,
                    "automatic": said.automatic, "sent": said.sent_s is not None,
                    "error": said.error},
                "refused_reason": row.refused_reason,
                "test_event": row.event is not None and row.event.test_event,
                "response_asked": row.event is None or row.event.response_required})
    finally:
        store.close()
    lines = ["", "OpenADR events"] if rows else []
    lines += [_line(r) for r in rows]
    return rows, "\n".join(lines)


def _line(r: dict[str, Any]) -> str:
    a = r["answer"]
    text = f"  {r['event_id']} mod {r['modification_number']}  {r['status']:<10}"
    if r["status"] in ("pending", "previewing") and r["deadline_in_s"] is not None:
        text += f" deadline in {r['deadline_in_s']} s"
    if r["status"] == "previewing":
        text += " (answerable once previewed)"
    if r["ceiling_kw"] is not None:
        text += f" ceiling {r['ceiling_kw']} kW"
    if r["test_event"]:
        text += "  TEST event: acknowledged, nothing committed"
    if not r["response_asked"]:
        text += "  (the VTN asks no response: none sent)"
    if a:
        text += f"  {a['opt_type']} by {a['who']}" + (" (automatic)" if a["automatic"] else "")
        if not a["sent"] and r["response_asked"]:
            text += f" — not sent: {a['error']}" if a["error"] and not a["error"].startswith(
                "unreachable") else " — not yet sent to the VTN"
    if r["refused_reason"]:
        text += f"  refused: {r['refused_reason']}"
    return text
