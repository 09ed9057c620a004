"""Sharing the machine between pytest-xdist workers: ``exclusive`` tests run alone.

The README's test command runs the suite on two workers (``-n 2``).  Most campus tests sleep
most of the time (six simulated agents at 60× use a few per cent of a core), so two at once
halve the wall time.  A few need the machine to themselves: the BMS campus (twelve processes at
60× need about a core), the EnergyPlus runs (flat out on a core while they warm up and catch
up) and the tests that assert on wall-clock timing (a watchdog's timeout, a loop's rate).
They carry ``@pytest.mark.exclusive``: such a test waits until no other integration test runs,
and none starts until it ends.

A readers–writer lock over two files with ``fcntl.flock``: every integration test holds the
*run* lock shared, an exclusive test holds it exclusively; the *turnstile* gives a waiting
exclusive test precedence over tests that arrive after it (else two workers could keep the
shared lock between them for ever).  The files live in a directory of this test run
(xdist's ``PYTEST_XDIST_TESTRUNUID``); without xdist nothing is locked.
"""

from __future__ import annotations

import fcntl
import os
import tempfile
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import IO


def _lock_dir(run: str | None) -> Path | None:
    if not run:
        return None
    folder = Path(tempfile.gettempdir()) / f"campus-dr-tests-{run}"
    folder.mkdir(exist_ok=True)
    return folder


@contextmanager
def _flocked(path: Path, mode: int) -> Iterator[IO[bytes]]:
    with path.open("ab") as handle:
        fcntl.flock(handle, mode)
        try:
            yield handle
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


@contextmanager
def machine_share(exclusive: bool, run: str | None = None) -> Iterator[None]:
    """Hold the machine shared (an ordinary integration test) or alone (``exclusive``) among
    the workers of test run ``run`` (None: xdist's, if any; "": lock nothing)."""
    folder = _lock_dir(os.environ.get("PYTEST_XDIST_TESTRUNUID") if run is None else run)
    if folder is None:
        yield
        return
    turnstile, run_lock = folder / "turnstile", folder / "run"
    if exclusive:
        with _flocked(turnstile, fcntl.LOCK_EX), _flocked(run_lock, fcntl.LOCK_EX):
            yield
        return
    with ExitStack() as held:
        with _flocked(turnstile, fcntl.LOCK_EX):  # let go once the run lock is shared
            held.enter_context(_flocked(run_lock, fcntl.LOCK_SH))
        yield
