"""The OpenADR part of ``leader-console status``: each event of the VEN store, its deadline,
its ceiling and who answered what."""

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
                    "automatic": said.automatic, "sent": said.sent_s is not None},
                "refused_reason": row.refused_reason})
    finally:
        store.close()
    lines = ["", "OpenADR events"] if rows else []
    for r in rows:
        a = r["answer"]
        lines.append(f"  {r['event_id']} mod {r['modification_number']}  {r['status']:<10}"
                     + (f" deadline in {r['deadline_in_s']} s" if r["status"] in (
                         "pending", "previewing") and r["deadline_in_s"] is not None else "")
                     + (" (answerable once previewed)" if r["status"] == "previewing" else "")
                     + (f" ceiling {r['ceiling_kw']} kW" if r["ceiling_kw"] is not None else "")
                     + (f"  {a['opt_type']} by {a['who']}"
                        + (" (automatic)" if a["automatic"] else "")
                        + ("" if a["sent"] else " — not yet sent to the VTN") if a else "")
                     + (f"  refused: {r['refused_reason']}" if r["refused_reason"] else ""))
    return rows, "\n".join(lines)
