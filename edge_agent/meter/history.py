"""The campus main meter's interval history: one SQLite file per campus, 1-min intervals.

    history = MeterHistory(path)                  # creates or migrates the file, WAL mode
    history.append(Interval(start_s, mean_kw, energy_kwh, samples, complete))   # one commit
    rows = MeterHistory(path, readonly=True).read(start_s, end_s)

Settlement baselines (CAISO 10-in-10, PJM High-4-of-5, ``leader_console.settlement.baseline``)
are computed from this history, so it must outlive the processes that write it: every
completed interval is its own transaction (``synchronous=FULL``), a writer killed mid-write
loses at most the interval it was building, and readers open the file read-only while the
meter keeps appending (WAL: readers never block the writer, nor it them).

Times are campus instants (s of UTC) of each interval's start; local days come from the
campus's calendar (its time zone).  An interval is ``complete`` only if every building's reading
of every tick in it was measured: an interval with a held or a modelled reading records which
buildings and is never used as measured load (``docs/settlement.md``).  The interval also records
the commitment the leader followed, so the days the campus was dispatched are known whoever made
the plan.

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
    # 3: which buildings' readings were held or modelled (comma-separated ids; '' if none),
    #    and the commitment the leader followed (mean kW over the interval, its plan version)
    ("ALTER TABLE intervals ADD COLUMN held TEXT NOT NULL DEFAULT ''",
     "ALTER TABLE intervals ADD COLUMN modelled TEXT NOT NULL DEFAULT ''",
     "ALTER TABLE intervals ADD COLUMN commitment_kw REAL",
     "ALTER TABLE intervals ADD COLUMN plan_version INTEGER"),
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
    complete: bool  # every reading of the interval was there, measured, from every building
    ambient_c: float | None = None
    held: tuple[str, ...] = ()  # buildings whose reading was a held last-good value
    modelled: tuple[str, ...] = ()  # ... or the model's counterfactual (no good reading yet)
    commitment_kw: float | None = None  # the leader's R*(t), mean over the interval
    plan_version: int | None = None  # the leader's plan version (the newest in the interval)

    def __post_init__(self) -> None:
        for name in ("start_s", "mean_kw", "energy_kwh"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"interval.{name}: must be finite, got {getattr(self, name)}")
        if self.samples < 0:
            raise ValueError(f"interval.samples: must be >= 0, got {self.samples}")
        for name in ("ambient_c", "commitment_kw"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise ValueError(f"interval.{name}: must be finite, got {value}")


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
    _COLUMNS = ("start_s, mean_kw, energy_kwh, samples, complete, ambient_c, held, modelled, "
                "commitment_kw, plan_version")
    _INSERT = f"INSERT OR REPLACE INTO intervals ({_COLUMNS}) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)"

    @staticmethod
    def _row(i: Interval) -> tuple[object, ...]:
        return (i.start_s, i.mean_kw, i.energy_kwh, i.samples, int(i.complete), i.ambient_c,
                ",".join(i.held), ",".join(i.modelled), i.commitment_kw, i.plan_version)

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
            f"SELECT {self._COLUMNS} FROM intervals WHERE start_s >= ? AND start_s < ? "
            "ORDER BY start_s", (start_s, end_s))
        return [Interval(s, kw, e, n, bool(c), a, _ids(h), _ids(m), r, v)
                for s, kw, e, n, c, a, h, m, r, v in rows]

    def dispatched(self, start_s: float, end_s: float) -> list[tuple[float, float, int | None]]:
        """(interval start, commitment kW, plan version) of every interval in [start, end)
        in which the leader followed a commitment above zero: what the campus was
        dispatched for, whoever made the plan (a console, another console, the VEN)."""
        rows = self._db.execute(
            "SELECT start_s, commitment_kw, plan_version FROM intervals WHERE start_s >= ? "
            "AND start_s < ? AND commitment_kw > 0 ORDER BY start_s", (start_s, end_s))
        return [(float(s), float(kw), v) for s, kw, v in rows]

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


def _ids(text: str | None) -> tuple[str, ...]:
    return tuple(i for i in (text or "").split(",") if i)


def default_history_path(campus: str) -> Path:
    """``<campus>-meter.sqlite`` in the state directory (edge_agent/config/state.py)."""
    return state_file(campus, "meter.sqlite")


@dataclass(frozen=True)
class MeterReading:
    """The campus meter at one tick, as the history needs it."""

    time_s: float  # campus instant of the tick
    power_kw: float
    complete: bool  # every building's reading of this tick was there
    held: tuple[str, ...] = ()  # buildings whose power is a held last-good value
    modelled: tuple[str, ...] = ()  # ... or the model's counterfactual
    commitment_kw: float | None = None  # the leader's R*(t), when its reading was there
    plan_version: int | None = None


class IntervalAccumulator:
    """Builds 1-min intervals from the meter's readings of each control tick.

    ``add`` takes one reading and returns the interval it completes, if the reading starts a
    new minute.  A reading holds its power for one tick of ``step_s``; an interval is complete
    when it has every tick of its minute, each of them complete and measured.
    """

    def __init__(self, step_s: float, interval_s: float = INTERVAL_S) -> None:
        if not (0 < step_s <= interval_s):
            raise ValueError(f"meter step must be in (0, {interval_s:g}] s, got {step_s}")
        self.step_s, self.interval_s = step_s, interval_s
        self.expected = round(interval_s / step_s)
        self._start: float | None = None
        self._readings: list[MeterReading] = []

    def add(self, reading: MeterReading) -> Interval | None:
        start = math.floor(reading.time_s / self.interval_s + 1e-9) * self.interval_s
        done = None
        if self._start is not None and start != self._start:
            done = self.flush()
        if self._start is None:
            self._start, self._readings = start, []
        self._readings.append(reading)
        return done

    def flush(self) -> Interval | None:
        """The interval in progress as it stands (None if empty); the next reading starts a
        new one."""
        readings, start = self._readings, self._start
        self._start, self._readings = None, []
        if start is None or not readings:
            return None
        # mean of the readings; the energy is that mean over the whole interval (a reading
        # missing at a start or stop is not counted as zero load)
        mean_kw = sum(r.power_kw for r in readings) / len(readings)
        held = tuple(sorted({b for r in readings for b in r.held}))
        modelled = tuple(sorted({b for r in readings for b in r.modelled}))
        plans = [r for r in readings if r.commitment_kw is not None]
        versions = [r.plan_version for r in plans if r.plan_version is not None]
        return Interval(
            start_s=start, mean_kw=mean_kw, energy_kwh=mean_kw * self.interval_s / 3600.0,
            samples=len(readings), held=held, modelled=modelled,
            complete=all(r.complete for r in readings) and len(readings) == self.expected
            and not held and not modelled,
            commitment_kw=sum(r.commitment_kw or 0.0 for r in plans) / len(plans) if plans
            else None, plan_version=max(versions) if versions else None)
