"""Where the campus's state lives on a host, and how a state file is replaced safely.

Every program keeps its durable state (meter history, decision log, VEN store, checkpoints)
under one directory: ``$CAMPUS_DR_STATE`` if set (the systemd units set it to their
``StateDirectory``), else ``~/.local/state/campus-dr`` (XDG's state home).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

STATE_ENV = "CAMPUS_DR_STATE"


def state_dir() -> Path:
    """``$CAMPUS_DR_STATE``, else ``~/.local/state/campus-dr``."""
    return Path(os.environ.get(STATE_ENV, Path.home() / ".local" / "state" / "campus-dr"))


def state_file(campus: str, suffix: str) -> Path:
    """``<state dir>/<campus>-<suffix>``: e.g. ``ucr-meter.sqlite``."""
    return state_dir() / f"{campus}-{suffix}"


def write_json_atomic(path: Path, data: Any) -> None:
    """``path`` holds ``data`` as JSON, replaced atomically: a temporary file next to it is
    renamed over it, so a kill leaves the old or the new file, never half of one."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)
