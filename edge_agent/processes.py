"""Stopping the child processes a launcher or a test started: by their own PIDs, never by name."""

from __future__ import annotations

import signal
import subprocess
import time
from collections.abc import Callable, Sequence


def stop_by_pid(children: Sequence[tuple[str, subprocess.Popen[bytes]]], grace_s: float = 3.0,
                on_kill: Callable[[str, int], None] | None = None) -> None:
    """SIGTERM every child still running (last started first), wait up to ``grace_s`` in all,
    then SIGKILL what is left; ``on_kill(name, pid)`` is told about each one killed."""
    for _, process in reversed(children):
        if process.poll() is None:
            process.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for name, process in children:
        try:
            process.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            if on_kill is not None:
                on_kill(name, process.pid)
            process.kill()
            process.wait()
