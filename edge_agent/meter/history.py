"""The campus main meter's interval history: one SQLite file per campus, 1-min intervals.

    history = MeterHistory(path)                  # creates or migrates the file, WAL mode
    history.append(Interval(start_s, mean_kw, energy_kwh, samples, complete))   # one commit
    rows = MeterHistory(path, readonly=True).read(start_s, end_s)

Settlement baselines (CAISO 10-in-10, PJM High-4-of-5, ``leader_console.settlement.baseline``)
are computed from this history, so it must outlive the processes that write it: every
completed interval is its own transaction (``synchronous=FULL``), a writer killed mid-write
loses at most the interval it was building, and readers open the file read-only while the
meter keeps appending (WAL: readers never block the writer, nor it them).

Times are unix seconds (UTC) of each interval's start.  The campus clock gives seconds after
midnight of the campus day; :func:`calendar_time` maps it to a calendar instant (the date is
the local wall date at the clock's epoch, see ``docs/settlement.md``).

The schema is versioned with ``PRAGMA user_version``; :data:`MIGRATIONS` lists how each
version is reached from the previous one, a writer applies the missing ones in one
transaction, and a file of a newer version than this program knows is refused.
"""

from __future__ import annotations

import datetime as dt
import math
import sqlite3
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from edge_agent.config.state import state_file

INTERVAL_S = 60.0

# version n is reached from n − 1 by MIGRATIONS[n − 1]
MIGRATIONS: tuple[tuple[str, ...], ...] = (
    # 1: the interval table of the shared contract of issue 12
    ("""CREATE TABLE intervals (
            start_s REAL PRIMARY KEY,   -- unix seconds (UTC) of the interval start
            energy_kwh REAL NOT NULL,
            mean_kw REAL NOT NULL,
            samples INTEGER NOT NULL,
            complete INTEGER NOT NULL)""",),
    # 2: outdoor temperature if known; days the campus was dispatched (excluded from
    #    baselines); the true no-event load of simulated histories (for benchmarks only)
    ("ALTER TABLE intervals ADD COLUMN ambient_c REAL",
     """CREATE TABLE event_days (
            day TEXT PRIMARY KEY,       -- ISO date of the campus day
            note TEXT NOT NULL DEFAULT '')""",
     """CREATE TABLE simulated_counterfactual (
            start_s REAL PRIMARY KEY,
            mean_kw REAL NOT NULL)"""),
)
SCHEMA_VERSION = len(MIGRATIONS)


class HistoryError(Exception):
    """A history file that cannot be used; the message is one line for the manager."""


@dataclass(frozen=True)
class Interval:
    """One interval of the campus main meter."""

    start_s: float  # unix s (UTC) of the interval start
    mean_kw: float
    energy_kwh: float
    samples: int  # meter readings that went into it
    complete: bool  # every reading of the interval was there, from every building
    ambient_c: float | None = None

    def __post_init__(self) -> None:
        for name in ("start_s", "mean_kw", "energy_kwh"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"interval.{name}: must be finite, got {getattr(self, name)}")
        if self.samples < 0:
            raise ValueError(f"interval.samples: must be >= 0, got {self.samples}")
        if self.ambient_c is not None and not math.isfinite(self.ambient_c):
            raise ValueError(f"interval.ambient_c: must be finite, got {self.ambient_c}")


@dataclass(frozen=True)
class IntervalArrays:
    """A read of the history as arrays (sorted by start)."""

    start_s: NDArray[np.float64]
    mean_kw: NDArray[np.float64]
    complete: NDArray[np.bool_]


class MeterHistory:
    """The history file.  A writer (default) creates and migrates it; ``readonly=True`` opens
    an existing file without ever writing to it (what baselines and settlement use)."""

    def __init__(self, path: Path | str, readonly: bool = False) -> None:
        self.path = Path(path)
        self.readonly = readonly
        if readonly and not self.path.exists():
            raise HistoryError(f"no meter history at {self.path}")
        try:
            if readonly:
                self._db = sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro", uri=True,
                                           timeout=10.0, isolation_level=None)
            else:
                self.path.parent.mkdir(parents=True, exist_ok=True)
                self._db = sqlite3.connect(self.path, timeout=10.0, isolation_level=None)
            self._prepare()
        except sqlite3.DatabaseError as exc:
            raise HistoryError(f"{self.path}: not a usable meter history ({exc})") from None

    def _prepare(self) -> None:
        version = int(self._db.execute("PRAGMA user_version").fetchone()[0])
        if version > SCHEMA_VERSION:
            self._db.close()
            raise HistoryError(f"{self.path}: meter history schema v{version} is newer than "
                               f"this program's v{SCHEMA_VERSION}; upgrade campus-dr to read it")
        if self.readonly:
            if version < SCHEMA_VERSION:
                self._db.close()
                raise HistoryError(f"{self.path}: meter history schema v{version} is older than "
                                   f"v{SCHEMA_VERSION}; open it once for writing to migrate it")
            return
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=FULL")
        if version < SCHEMA_VERSION:
            with self._transaction():
                # re-read inside the write lock: another writer may have migrated meanwhile
                version = int(self._db.execute("PRAGMA user_version").fetchone()[0])
                for statements in MIGRATIONS[version:]:
                    for statement in statements:
                        self._db.execute(statement)
                self._db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")

    @contextmanager
    def _transaction(self) -> Iterator[None]:
        self._db.execute("BEGIN IMMEDIATE")
        try:
            yield
        except BaseException:
            self._db.execute("ROLLBACK")
            raise
        self._db.execute("COMMIT")

    # context manager -------------------------------------------------------------------
    def __enter__(self) -> MeterHistory:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._db.close()

    @property
    def schema_version(self) -> int:
        return int(self._db.execute("PRAGMA user_version").fetchone()[0])

    # writing ---------------------------------------------------------------------------
    _INSERT = ("INSERT OR REPLACE INTO intervals (start_s, energy_kwh, mean_kw, samples, "
               "complete, ambient_c) VALUES (?, ?, ?, ?, ?, ?)")

    @staticmethod
    def _row(i: Interval) -> tuple[float, float, float, int, int, float | None]:
        return (i.start_s, i.energy_kwh, i.mean_kw, i.samples, int(i.complete), i.ambient_c)

    def append(self, interval: Interval) -> None:
        """Store one interval, committed before returning (a later one for the same start
        replaces it)."""
        with self._transaction():
            self._db.execute(self._INSERT, self._row(interval))

    def extend(self, intervals: Iterable[Interval]) -> int:
        """Store many intervals in one transaction (bulk loads, simulated histories)."""
        rows = [self._row(i) for i in intervals]
        with self._transaction():
            self._db.executemany(self._INSERT, rows)
        return len(rows)

    def mark_event_day(self, day: dt.date, note: str = "") -> None:
        with self._transaction():
            self._db.execute("INSERT OR REPLACE INTO event_days (day, note) VALUES (?, ?)",
                             (day.isoformat(), note))

    def store_counterfactual(self, start_s: NDArray[np.float64], mean_kw: NDArray[np.float64]
                             ) -> None:
        """The true no-event load of a simulated history (what benchmarks score against)."""
        with self._transaction():
            self._db.executemany(
                "INSERT OR REPLACE INTO simulated_counterfactual (start_s, mean_kw) "
                "VALUES (?, ?)", zip(map(float, start_s), map(float, mean_kw), strict=True))

    # reading ---------------------------------------------------------------------------
    def read(self, start_s: float, end_s: float) -> list[Interval]:
        """Intervals starting in [start_s, end_s), in time order."""
        rows = self._db.execute(
            "SELECT start_s, mean_kw, energy_kwh, samples, complete, ambient_c FROM intervals "
            "WHERE start_s >= ? AND start_s < ? ORDER BY start_s", (start_s, end_s))
        return [Interval(s, kw, e, n, bool(c), a) for s, kw, e, n, c, a in rows]

    def read_arrays(self, start_s: float, end_s: float) -> IntervalArrays:
        rows = self._db.execute(
            "SELECT start_s, mean_kw, complete FROM intervals WHERE start_s >= ? AND "
            "start_s < ? ORDER BY start_s", (start_s, end_s)).fetchall()
        data = np.array(rows, dtype=np.float64).reshape(-1, 3)
        return IntervalArrays(start_s=data[:, 0].copy(), mean_kw=data[:, 1].copy(),
                              complete=data[:, 2] != 0)

    def span(self) -> tuple[float, float] | None:
        """(first start, last start) of the stored intervals, None if empty."""
        first, last = self._db.execute("SELECT MIN(start_s), MAX(start_s) FROM intervals"
                                       ).fetchone()
        return None if first is None else (float(first), float(last))

    def count(self) -> int:
        return int(self._db.execute("SELECT COUNT(*) FROM intervals").fetchone()[0])

    def event_days(self) -> dict[dt.date, str]:
        return {dt.date.fromisoformat(d): note for d, note in
                self._db.execute("SELECT day, note FROM event_days ORDER BY day")}

    def counterfactual(self, start_s: float, end_s: float) -> IntervalArrays:
        rows = self._db.execute(
            "SELECT start_s, mean_kw FROM simulated_counterfactual WHERE start_s >= ? AND "
            "start_s < ? ORDER BY start_s", (start_s, end_s)).fetchall()
        data = np.array(rows, dtype=np.float64).reshape(-1, 2)
        return IntervalArrays(start_s=data[:, 0].copy(), mean_kw=data[:, 1].copy(),
                              complete=np.ones(len(data), dtype=bool))


# campus time ↔ calendar ---------------------------------------------------------------
def midnight(day: dt.date) -> float:
    """Unix time of the local midnight that starts ``day`` (the campus day)."""
    return dt.datetime(day.year, day.month, day.day).timestamp()


def day_of(unix_s: float) -> dt.date:
    """The local calendar day of a unix time."""
    return dt.datetime.fromtimestamp(unix_s).date()


def calendar_time(epoch: float, campus_s: float) -> float:
    """The calendar instant of campus time ``campus_s`` (seconds after the campus midnight) of
    a run whose clock started at wall time ``epoch``: the campus day is the local wall date at
    the epoch, whatever the time scale (a 60× run of 15:45–18:00 is stored at 15:45–18:00 of
    that date)."""
    return midnight(day_of(epoch)) + campus_s


def default_history_path(campus: str) -> Path:
    """``<campus>-meter.sqlite`` in the state directory (edge_agent/config/state.py)."""
    return state_file(campus, "meter.sqlite")


class IntervalAccumulator:
    """Builds 1-min intervals from the meter's readings of each control tick.

    ``add`` takes one reading (its calendar time, campus kW, whether every building was in it)
    and returns the interval it completes, if the reading starts a new minute.  A reading
    holds its power for one tick of ``step_s``; an interval is complete when it has every
    tick of its minute and each of them was complete.
    """

    def __init__(self, step_s: float, interval_s: float = INTERVAL_S) -> None:
        if not (0 < step_s <= interval_s):
            raise ValueError(f"meter step must be in (0, {interval_s:g}] s, got {step_s}")
        self.step_s, self.interval_s = step_s, interval_s
        self.expected = round(interval_s / step_s)
        self._start: float | None = None
        self._energy_kj = 0.0  # Σ P·step over the readings so far
        self._samples = 0
        self._complete = True

    def add(self, time_s: float, power_kw: float, complete: bool) -> Interval | None:
        start = math.floor(time_s / self.interval_s + 1e-9) * self.interval_s
        done = None
        if self._start is not None and start != self._start:
            done = self.flush()
        if self._start is None:
            self._start, self._energy_kj, self._samples, self._complete = start, 0.0, 0, True
        self._energy_kj += power_kw * self.step_s
        self._samples += 1
        self._complete &= bool(complete)
        return done

    def flush(self) -> Interval | None:
        """The interval in progress as it stands (None if empty); the next reading starts a
        new one."""
        if self._start is None or self._samples == 0:
            return None
        # mean of the readings; the energy is that mean over the whole interval (a reading
        # missing at a start or stop is not counted as zero load)
        mean_kw = self._energy_kj / (self._samples * self.step_s)
        interval = Interval(start_s=self._start, mean_kw=mean_kw,
                            energy_kwh=mean_kw * self.interval_s / 3600.0, samples=self._samples,
                            complete=self._complete and self._samples == self.expected)
        self._start = None
        return interval
