"""The meter history API (edge_agent/meter/history.py): schema versions and migration, readers
beside a writer, intervals (the SIGKILL test is tests/integration/test_meter_history.py)."""

from __future__ import annotations

import datetime as dt
import sqlite3
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from edge_agent.meter.history import (
    MIGRATIONS,
    SCHEMA_VERSION,
    HistoryError,
    Interval,
    IntervalAccumulator,
    MeterHistory,
    MeterReading,
)


def _interval(start_s: float, kw: float = 500.0, complete: bool = True) -> Interval:
    return Interval(start_s=start_s, mean_kw=kw, energy_kwh=kw / 60.0, samples=12,
                    complete=complete)


def test_append_read_roundtrip_and_survives_reopening(tmp_path: Path) -> None:
    path = tmp_path / "campus-meter.sqlite"
    with MeterHistory(path) as history:
        for k in range(5):
            history.append(_interval(1_000_000.0 + 60 * k, 500.0 + k, complete=k != 3))
        assert history.schema_version == SCHEMA_VERSION
    with MeterHistory(path, readonly=True) as history:
        rows = history.read(1_000_060.0, 1_000_240.0)  # [start, end)
        assert [r.start_s for r in rows] == [1_000_060.0, 1_000_120.0, 1_000_180.0]
        assert [r.complete for r in rows] == [True, True, False]
        assert rows[0] == _interval(1_000_060.0, 501.0)
        arrays = history.read_arrays(0.0, 2e6)
        assert_allclose(arrays.mean_kw, [500, 501, 502, 503, 504])
        assert arrays.complete.tolist() == [True, True, True, False, True]
        assert history.span() == (1_000_000.0, 1_000_240.0)
        assert history.count() == 5
    with MeterHistory(path) as history:  # a restarted meter appends after what is there
        history.append(_interval(1_000_300.0))
        assert history.count() == 6 and history.span() == (1_000_000.0, 1_000_300.0)


def test_file_is_in_wal_mode(tmp_path: Path) -> None:
    path = tmp_path / "h.sqlite"
    MeterHistory(path).close()
    db = sqlite3.connect(path)
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    db.close()


def test_reader_sees_each_committed_interval_while_the_writer_keeps_appending(
        tmp_path: Path) -> None:
    path = tmp_path / "h.sqlite"
    writer = MeterHistory(path)
    reader = MeterHistory(path, readonly=True)
    try:
        for k in range(3):
            writer.append(_interval(60.0 * k))
            assert reader.count() == k + 1  # a second connection sees every commit at once
        # a reader holding a read transaction does not block the writer (WAL), and keeps
        # its snapshot until the transaction ends
        reader._db.execute("BEGIN")
        assert reader.count() == 3
        writer.append(_interval(180.0))
        assert reader.count() == 3
        reader._db.execute("COMMIT")
        assert reader.count() == 4
        with pytest.raises(sqlite3.OperationalError, match="readonly"):
            reader._db.execute("DELETE FROM intervals")
    finally:
        reader.close()
        writer.close()


def test_a_newer_schema_is_refused_with_one_line(tmp_path: Path) -> None:
    path = tmp_path / "h.sqlite"
    MeterHistory(path).close()
    db = sqlite3.connect(path)
    db.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    db.commit()
    db.close()
    for readonly in (False, True):
        with pytest.raises(HistoryError) as error:
            MeterHistory(path, readonly=readonly)
        message = str(error.value)
        assert "\n" not in message
        assert f"schema v{SCHEMA_VERSION + 1} is newer than this program's v{SCHEMA_VERSION}" \
            in message


def test_a_version_1_file_is_migrated_keeping_its_data(tmp_path: Path) -> None:
    path = tmp_path / "h.sqlite"
    db = sqlite3.connect(path)  # a file written by schema v1 (the contract's table only)
    for statement in MIGRATIONS[0]:
        db.execute(statement)
    db.execute("INSERT INTO intervals VALUES (120.0, 10.0, 600.0, 12, 1)")
    db.execute("PRAGMA user_version = 1")
    db.commit()
    db.close()
    with pytest.raises(HistoryError, match="older than v3; open it once for writing"):
        MeterHistory(path, readonly=True)
    with MeterHistory(path) as history:
        assert history.schema_version == SCHEMA_VERSION == 3
        assert history.read(0, 1e9) == [Interval(120.0, 600.0, 10.0, 12, True, None)]
        history.mark_event_day(dt.date(2026, 7, 1), "DR event")
        assert history.event_days() == {dt.date(2026, 7, 1): "DR event"}


def test_missing_or_foreign_files_are_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(HistoryError, match="no meter history at"):
        MeterHistory(tmp_path / "absent.sqlite", readonly=True)
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"this is not a database" * 100)
    with pytest.raises(HistoryError, match="not a usable meter history"):
        MeterHistory(junk)


def test_non_finite_intervals_never_reach_the_file() -> None:
    with pytest.raises(ValueError, match=r"interval\.mean_kw: must be finite"):
        Interval(0.0, float("nan"), 1.0, 12, True)


def test_counterfactual_table(tmp_path: Path) -> None:
    with MeterHistory(tmp_path / "h.sqlite") as history:
        history.store_counterfactual(np.array([0.0, 60.0]), np.array([1.5, 2.5]))
        truth = history.counterfactual(0.0, 120.0)
    assert_allclose(truth.start_s, [0, 60])
    assert_allclose(truth.mean_kw, [1.5, 2.5])


def test_accumulator_builds_minutes_from_ticks() -> None:
    acc = IntervalAccumulator(step_s=5.0)
    out = [acc.add(MeterReading(60.0 + 5 * k, 100.0 + k, complete=True)) for k in range(12)]
    assert out == [None] * 12
    # the next minute's first reading closes it
    first = acc.add(MeterReading(120.0, 0.0, complete=False))
    assert first is not None
    assert first.start_s == 60.0 and first.samples == 12 and first.complete
    assert_allclose(first.mean_kw, 105.5)  # mean of 100 … 111
    assert_allclose(first.energy_kwh, 105.5 / 60.0)
    second = acc.flush()  # one reading, and an incomplete one
    assert second is not None and second.samples == 1 and not second.complete
    assert acc.flush() is None


def test_accumulator_marks_a_minute_with_missing_ticks_incomplete() -> None:
    acc = IntervalAccumulator(step_s=5.0)
    for k in range(6, 12):  # started mid-minute
        acc.add(MeterReading(5.0 * k, 50.0, complete=True))
    partial = acc.add(MeterReading(60.0, 50.0, True))
    assert partial is not None and partial.samples == 6 and not partial.complete
    assert_allclose(partial.energy_kwh, 50.0 / 60.0)


def test_a_held_or_modelled_reading_makes_the_minute_not_measured() -> None:
    """Every reading of the minute there, but one building's was held for two ticks and
    another's modelled once: the interval says who, and is not complete (never a guess)."""
    acc = IntervalAccumulator(step_s=5.0)
    for k in range(12):
        held = ("B3",) if k in (4, 5) else ()
        modelled = ("B1",) if k == 0 else ()
        acc.add(MeterReading(600.0 + 5 * k, 700.0, True, held=held, modelled=modelled,
                             commitment_kw=300.0 if k >= 6 else 0.0, plan_version=1))
    interval = acc.flush()
    assert interval is not None and interval.samples == 12
    assert not interval.complete
    assert interval.held == ("B3",) and interval.modelled == ("B1",)
    assert_allclose(interval.commitment_kw, 150.0)  # the mean of what the leader followed
    assert interval.plan_version == 1


def test_followed_commitment_and_quality_are_stored_and_dispatched_days_found(
        tmp_path: Path) -> None:
    with MeterHistory(tmp_path / "h.sqlite") as history:
        history.append(Interval(600.0, 700.0, 700.0 / 60, 12, False, held=("B3", "B4"),
                                modelled=("B1",), commitment_kw=150.0, plan_version=2))
        history.append(Interval(660.0, 650.0, 650.0 / 60, 12, True, commitment_kw=0.0))
        rows = history.read(0.0, 1e4)
        assert rows[0].held == ("B3", "B4") and rows[0].modelled == ("B1",)
        assert rows[0].commitment_kw == 150.0 and rows[0].plan_version == 2
        assert rows[1].held == () and rows[1].commitment_kw == 0.0
        assert history.dispatched(0.0, 1e4) == [(600.0, 150.0, 2)]


def test_a_version_2_file_is_migrated_to_version_3(tmp_path: Path) -> None:
    path = tmp_path / "v2.sqlite"
    db = sqlite3.connect(path)
    for statements in MIGRATIONS[:2]:
        for statement in statements:
            db.execute(statement)
    db.execute("INSERT INTO intervals (start_s, energy_kwh, mean_kw, samples, complete) "
               "VALUES (60.0, 10.0, 600.0, 12, 1)")
    db.execute("PRAGMA user_version = 2")
    db.commit()
    db.close()
    with MeterHistory(path) as history:
        assert history.schema_version == SCHEMA_VERSION == 3
        (row,) = history.read(0.0, 120.0)
    assert row.complete and row.held == () and row.commitment_kw is None
