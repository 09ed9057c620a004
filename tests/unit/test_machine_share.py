"""The workers' share of the machine (tests/machine_share.py), with threads of one process
standing for the workers (they read and write the run's state file as workers do)."""

from __future__ import annotations

import threading
import time
import uuid

import machine_share
from machine_share import machine_share as share

Span = tuple[str, float, float]


def _hold(run: str, load: float, seconds: float, spans: list[Span], name: str,
          room: float = 2.0) -> threading.Thread:
    def body() -> None:
        with share(load, run, room):
            started = time.monotonic()
            time.sleep(seconds)
            spans.append((name, started, time.monotonic()))

    thread = threading.Thread(target=body)
    thread.start()
    return thread


def _overlap(a: Span, b: Span) -> bool:
    return a[1] < b[2] and b[1] < a[2]


def _run(*holders: tuple[str, float, float, float]) -> dict[str, Span]:
    """Start (name, load, seconds, delay before the next) in order; their spans by name."""
    run, spans, threads = uuid.uuid4().hex, [], []
    for name, load, seconds, delay in holders:
        threads.append(_hold(run, load, seconds, spans, name))
        time.sleep(delay)
    for thread in threads:
        thread.join(10.0)
    return {name: (name, a, b) for name, a, b in spans}


def test_loads_that_fit_run_together_and_one_that_does_not_waits() -> None:
    spans = _run(("a", 0.8, 0.6, 0.05), ("b", 0.8, 0.6, 0.05), ("c", 0.8, 0.2, 0.0))
    assert _overlap(spans["a"], spans["b"])  # 1.6 of 2 cores
    assert not _overlap(spans["c"], spans["a"]) and not _overlap(spans["c"], spans["b"])
    assert spans["c"][1] >= min(spans["a"][2], spans["b"][2])


def test_a_small_load_fills_the_room_beside_a_waiting_big_one() -> None:
    spans = _run(("big", 1.5, 0.6, 0.05), ("bigger", 2.0, 0.2, 0.05), ("small", 0.4, 0.2, 0.0))
    assert _overlap(spans["big"], spans["small"])  # 1.9: it fits, the waiting 2.0 does not
    assert spans["bigger"][1] >= spans["big"][2]


def test_a_whole_machine_load_runs_alone() -> None:
    spans = _run(("a", 0.3, 0.4, 0.05), ("alone", 2.0, 0.2, 0.05), ("b", 0.3, 0.2, 0.0))
    assert not any(_overlap(spans["alone"], spans[n]) for n in ("a", "b"))


def test_the_oldest_waiter_goes_first_once_it_has_waited_long_enough(monkeypatch) -> None:
    monkeypatch.setattr(machine_share, "PATIENCE_S", 0.1)
    spans = _run(("a", 1.0, 0.5, 0.05), ("whole", 2.0, 0.2, 0.2), ("late", 0.5, 0.2, 0.0))
    # "late" fits beside "a" but arrives after "whole" has waited its patience: it waits
    assert spans["late"][1] >= spans["whole"][2]


def test_without_a_run_nothing_is_held() -> None:
    spans: list[Span] = []
    threads = [_hold("", 2.0, 0.2, spans, "a"), _hold("", 2.0, 0.2, spans, "b")]
    for thread in threads:
        thread.join(5.0)
    assert _overlap(spans[0], spans[1])
