"""Sharing the machine between pytest-xdist workers: each integration test holds its load.

The README's test command runs the suite on five workers of a 2-core machine (``-n 5``).  Most
campus tests sleep most of the time (six simulated agents at 60× use about half a core), so
several at once cut the wall time; too many at once make agents miss their ticks.  So every
integration test holds its *load*, the cores it uses (measured: ``CAMPUS_DR_TEST_COST``,
tests/conftest.py), and starts only when the loads running beside it leave room for its own
within the machine's *capacity* (85 % of its cores), or when nothing runs.  A test that asserts on
wall-clock timing (a watchdog's timeout, a loop's rate) reserves more than it uses.

The running loads and the tests waiting for room are a small JSON file of this test run
(xdist's ``PYTEST_XDIST_TESTRUNUID``), read and written under an ``fcntl.flock``; a waiter looks
again every ``POLL_S``.  The first test that fits starts, so small tests fill the room a big
one leaves; once the oldest waiter has waited ``PATIENCE_S`` only it may start (else small
tests could keep a big one waiting for ever).  Entries of processes that died are dropped.
Without xdist nothing is held.
"""

from __future__ import annotations

import fcntl
import json
import os
import tempfile
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

POLL_S = 0.2
PATIENCE_S = 60.0
# Campus agents tick in bursts: with the machine busy at 90-100 % on average, the loopback
# campus beside three other tests had 1 574 stale inputs (its bound is 1 188); so the loads
# fill 85 % of the cores
HEADROOM = 0.85


def capacity() -> float:
    """The cores the tests share: ``CAMPUS_DR_TEST_CORES``, else HEADROOM of the machine's."""
    return float(os.environ.get("CAMPUS_DR_TEST_CORES") or HEADROOM * (os.cpu_count() or 1))


def _state_dir(run: str | None) -> Path | None:
    if not run:
        return None
    folder = Path(tempfile.gettempdir()) / f"campus-dr-tests-{run}"
    folder.mkdir(exist_ok=True)
    return folder


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class _Share:
    """The run's state file: ``running`` {token: [pid, load]}, ``waiting`` {token: [pid,
    since]}; every method runs under the lock."""

    def __init__(self, folder: Path) -> None:
        self.lock, self.path = folder / "share.lock", folder / "share.json"

    @contextmanager
    def locked(self) -> Iterator[dict[str, Any]]:
        with self.lock.open("ab") as handle:
            fcntl.flock(handle, fcntl.LOCK_EX)
            try:
                state = json.loads(self.path.read_text()) if self.path.exists() else {}
                for table in ("running", "waiting"):
                    state[table] = {token: entry for token, entry in
                                    state.get(table, {}).items() if _alive(entry[0])}
                yield state
                temporary = self.path.with_suffix(".tmp")
                temporary.write_text(json.dumps(state))
                temporary.replace(self.path)
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)


def _may_start(state: dict[str, Any], token: str, load: float, room: float,
               now: float) -> bool:
    running = state["running"]
    if running and sum(entry[1] for entry in running.values()) + load > room + 1e-9:
        return False
    oldest, (_, since) = min(state["waiting"].items(), key=lambda item: item[1][1])
    return bool(oldest == token or now - since < PATIENCE_S)


@contextmanager
def machine_share(load: float, run: str | None = None,
                  room: float | None = None) -> Iterator[None]:
    """Hold ``load`` cores of the machine among the workers of test run ``run`` (None:
    xdist's, if any; "": hold nothing), of ``room`` cores in all (None: ``capacity()``)."""
    folder = _state_dir(os.environ.get("PYTEST_XDIST_TESTRUNUID") if run is None else run)
    if folder is None:
        yield
        return
    share, token, pid = _Share(folder), uuid.uuid4().hex, os.getpid()
    room = capacity() if room is None else room
    load = min(load, room)
    with share.locked() as state:
        state["waiting"][token] = [pid, time.time()]
    try:
        while True:
            with share.locked() as state:
                if _may_start(state, token, load, room, time.time()):
                    del state["waiting"][token]
                    state["running"][token] = [pid, load]
                    break
            time.sleep(POLL_S)
    except BaseException:  # interrupted while waiting: wait no more
        with share.locked() as state:
            state["waiting"].pop(token, None)
        raise
    try:
        yield
    finally:
        with share.locked() as state:
            state["running"].pop(token, None)
