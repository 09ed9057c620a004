"""A meter history writer SIGKILLed mid-write: the file opens cleanly, at most the last interval
is lost.  Real processes, a real SQLite file, a real Zenoh session.

(a) a child process appending 1-min intervals through ``MeterHistory`` as fast as it can,
    reporting each start once ``append`` has returned (committed), killed at a random point
    (several times): every interval it reported is in the file, at most one more (committed
    but not yet reported), none torn, and the integrity check passes;
(b) the real campus meter process (``campus-meter --history FILE``) at 120×
    (no buildings: every minute is stored as incomplete, 0 kW), read by a second connection
    while it writes, killed mid-run: every minute that ended before the last tick it
    published is stored except at most the last one.
"""

from __future__ import annotations

import random
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh
from campus_time import at, iso

from edge_agent.cli.lifecycle import stop_by_pid
from edge_agent.meter.history import MeterHistory
from edge_agent.net import keys
from edge_agent.net.session import ZenohOptions, free_port
from edge_agent.net.wire import CampusMeter

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
WRITER = """
import sys
from edge_agent.meter.history import Interval, MeterHistory
history = MeterHistory(sys.argv[1])
k = 0
while True:
    start = 1_800_000_000.0 + 60.0 * k
    history.append(Interval(start, 500.0 + k % 7, (500.0 + k % 7) / 60.0, 12, True))
    print(int(start), flush=True)
    k += 1
"""


def _check_file(path: Path) -> list[float]:
    """Open as the console does, and as a writer would (which recovers the WAL); the starts."""
    with MeterHistory(path, readonly=True) as history:
        starts = [i.start_s for i in history.read(0.0, 1e12)]
    with MeterHistory(path) as history:
        assert [i.start_s for i in history.read(0.0, 1e12)] == starts
    db = sqlite3.connect(path)
    try:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    finally:
        db.close()
    return starts


def test_api_writer_killed_mid_write_loses_at_most_the_interval_in_flight(
        tmp_path: Path) -> None:
    rng = random.Random(12)
    for attempt in range(4):
        path = tmp_path / f"kill-{attempt}.sqlite"
        child = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], cwd=ROOT,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        reported: list[float] = []
        try:
            assert child.stdout is not None
            target = rng.randint(50, 400)
            while len(reported) < target:
                line = child.stdout.readline()
                assert line, f"writer exited early: {child.stderr.read() if child.stderr else ''}"
                reported.append(float(line))
            child.send_signal(signal.SIGKILL)  # while it keeps appending
            child.wait(10)
            reported += [float(x) for x in child.stdout.read().split()]  # already in the pipe
        finally:
            stop_by_pid([("writer", child)])  # type: ignore[list-item]
        assert child.returncode == -signal.SIGKILL
        starts = _check_file(path)
        assert starts[:len(reported)] == reported  # every committed interval survived
        assert len(starts) - len(reported) in (0, 1)  # at most one committed, not yet reported
        assert starts == [1_800_000_000.0 + 60.0 * k for k in range(len(starts))]


def test_campus_meter_process_killed_mid_run(tmp_path: Path) -> None:
    path = tmp_path / "ucr-campus-meter.sqlite"
    port = free_port()
    scale, start = 120.0, iso(at("15:45"))
    epoch = time.time() + 2.0
    command = [sys.executable, "-m", "edge_agent.cli.meter", "--time-scale", repr(scale),
               "--epoch", repr(epoch), "--start", start, "--history", str(path),
               "--zenoh-mode", "peer", "--listen", f"tcp/127.0.0.1:{port}"]
    log = (tmp_path / "meter.log").open("wb")
    meter = subprocess.Popen(command, cwd=ROOT, stdout=log, stderr=log,
                             stdin=subprocess.DEVNULL)
    published: list[float] = []  # campus time of each tick the meter published
    lock = threading.Lock()

    def on_meter(sample: zenoh.Sample) -> None:
        message = CampusMeter.model_validate_json(sample.payload.to_bytes())
        with lock:
            published.append(message.campus_time_s)

    options = ZenohOptions(mode="peer", connect=[f"tcp/127.0.0.1:{port}"], listen=[])
    session = zenoh.open(options.build())
    try:
        session.declare_subscriber(keys.campus_meter("ucr-campus"), on_meter)
        deadline = time.monotonic() + 60.0
        seen_while_written = 0
        while time.monotonic() < deadline:
            time.sleep(0.2)
            if path.exists() and seen_while_written == 0:
                try:
                    with MeterHistory(path, readonly=True) as reader:
                        seen_while_written = reader.count()
                except Exception:  # not created or not yet migrated: try again
                    seen_while_written = 0
            with lock:
                minutes = len({int(t // 60) for t in published})
            if minutes >= 8 and seen_while_written:
                break
        assert meter.poll() is None, (tmp_path / "meter.log").read_text()
        meter.send_signal(signal.SIGKILL)
        meter.wait(10)
        time.sleep(0.3)  # let the last publications arrive
    finally:
        session.close()
        stop_by_pid([("meter", meter)])
        log.close()
    assert seen_while_written >= 1, "a reader never saw a row while the meter wrote"
    starts = _check_file(path)
    with lock:
        last = max(published)
    last_minute = (last // 60) * 60  # in progress at the kill (campus instants)
    # (our subscriber may have joined after the meter's first minutes: count from the file's)
    assert starts == [starts[0] + 60.0 * k for k in range(len(starts))]
    ended = [starts[0] + 60.0 * k for k in range(int((last_minute - starts[0]) // 60))]
    # every minute that ended before the last tick we received is stored, except perhaps the
    # last of them (completed, not yet committed when killed); one more can be there if the
    # tick that completed it was published but never reached us before the kill
    assert starts[:len(ended) - 1] == ended[:-1], (iso(last), starts, ended)
    assert len(ended) - 1 <= len(starts) <= len(ended) + 1
    assert len(starts) >= 6
    with MeterHistory(path, readonly=True) as history:
        rows = history.read(starts[1], starts[-1] + 60.0)  # the first may have begun late
    assert all(r.samples == 12 and not r.complete for r in rows)  # no building ever reported
    assert all(r.mean_kw == 0.0 for r in rows)
