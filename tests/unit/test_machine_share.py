"""The workers' readers–writer lock (tests/machine_share.py), with threads of one process
(``flock`` locks belong to open files, so two threads contend as two workers would)."""

from __future__ import annotations

import threading
import time
import uuid

from machine_share import machine_share


def _hold(run: str, exclusive: bool, seconds: float, spans: list[tuple[str, float, float]],
          name: str) -> threading.Thread:
    def body() -> None:
        with machine_share(exclusive, run):
            started = time.monotonic()
            time.sleep(seconds)
            spans.append((name, started, time.monotonic()))

    thread = threading.Thread(target=body)
    thread.start()
    return thread


def _overlap(a: tuple[str, float, float], b: tuple[str, float, float]) -> bool:
    return a[1] < b[2] and b[1] < a[2]


def test_shared_holders_run_together_an_exclusive_one_alone() -> None:
    run = uuid.uuid4().hex
    spans: list[tuple[str, float, float]] = []
    threads = [_hold(run, False, 0.3, spans, "shared-1"), _hold(run, False, 0.3, spans, "shared-2")]
    time.sleep(0.05)
    threads.append(_hold(run, True, 0.2, spans, "exclusive"))
    time.sleep(0.05)  # arrives while the exclusive one waits: must not overtake it
    threads.append(_hold(run, False, 0.1, spans, "shared-late"))
    for thread in threads:
        thread.join(5.0)
    by_name = {name: (name, a, b) for name, a, b in spans}
    assert _overlap(by_name["shared-1"], by_name["shared-2"])
    exclusive = by_name["exclusive"]
    assert not any(_overlap(exclusive, span) for name, span in by_name.items()
                   if name != "exclusive")
    assert by_name["shared-late"][1] >= exclusive[2]  # the turnstile: after the exclusive one


def test_without_a_run_nothing_is_locked() -> None:
    spans: list[tuple[str, float, float]] = []
    threads = [_hold("", True, 0.2, spans, "a"), _hold("", True, 0.2, spans, "b")]
    for thread in threads:
        thread.join(5.0)
    assert _overlap(spans[0], spans[1])
