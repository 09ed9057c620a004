"""Settlement baselines against the true counterfactual of a simulated 11-day history.

    python tests/benchmarks/bench_baselines.py            # 5 seeds per case
    python tests/benchmarks/bench_baselines.py --seeds 2  # quicker

Each run writes an 11-business-day meter history (``leader_console.settlement.history_sim``: the
thermal model's baseline power at each day's ambient, the daily peak drawn around the campus
profile's 30 °C with 1 °C spread, plus load noise; on the event day Scenario A — 300 kW,
16:00–17:00 — run by the in-process simulator) to a real SQLite file, computes each method's
baseline of 16:00–17:00 from that file, and compares it with the event day's true no-event load
(stored beside the history).  Two cases: an event day like its neighbours (peak at the profile's),
and a hotter event day (+3 °C).  Columns: error of the mean baseline over the event hours (% of the
true counterfactual; mean, and the worst |error| over the seeds), the RMS of the per-interval
(1-min) error, and the credited reduction (baseline − metered) beside the true one, and the day-of
adjustment (CAISO: the ratio, capped to 0.8 … 1.2; PJM: kW added).  Exit status 1 if CAISO 10-in-10
misses 5 % on the day like its neighbours.
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from edge_agent.config.campus import load_campus
from edge_agent.core.schedule import SCENARIOS
from edge_agent.meter.history import MeterHistory, midnight
from leader_console.settlement.baseline import METHODS, EventWindow, day_loads, window_baseline
from leader_console.settlement.history_sim import HistoryOptions, simulate_history, write_history
from leader_console.simulation.simulate import Campus

EVENT_DAY = dt.date(2026, 7, 15)
WINDOW = EventWindow(EVENT_DAY, 16 * 3600.0, 17 * 3600.0)
CASES = {"like its neighbours": 0.0, "hotter by 3 °C": 3.0}
TARGET = 0.05


Row = tuple[float, float, float, float, float, float]


def one_run(campus: Campus, offset_c: float, seed: int, folder: Path) -> dict[str, Row]:
    """method → (mean error fraction, RMS error fraction, credited kW, true reduction kW,
    day-of adjustment, uncapped adjustment)."""
    _, schedule = SCENARIOS["A"]
    options = HistoryOptions(days=11, event_day=EVENT_DAY, event_peak_offset_c=offset_c,
                             seed=seed)
    path = folder / f"history-{offset_c:g}-{seed}.sqlite"
    with MeterHistory(path) as writer:
        write_history(writer, simulate_history(campus, schedule, options), campus.control.step)
    out = {}
    with MeterHistory(path, readonly=True) as history:
        start = midnight(EVENT_DAY)
        truth = history.counterfactual(start + WINDOW.start_s, start + WINDOW.end_s).mean_kw
        metered = day_loads(history, [EVENT_DAY]).kw[0][WINDOW.event_slice]
        for method in METHODS:
            result = window_baseline(history, WINDOW, method)
            b = result.kw
            out[method] = (float(b.mean() / truth.mean() - 1.0),
                           float(np.sqrt(np.mean((b - truth) ** 2)) / truth.mean()),
                           float((b - metered).mean()), float((truth - metered).mean()),
                           result.adjustment, result.uncapped_adjustment)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args()
    campus = Campus.from_config(load_campus())
    started = time.perf_counter()
    results: dict[tuple[str, str], list[Row]] = {}
    with tempfile.TemporaryDirectory() as folder:
        for case, offset in CASES.items():
            for seed in range(args.seeds):
                for method, row in one_run(campus, offset, seed, Path(folder)).items():
                    results.setdefault((case, method), []).append(row)
    print(f"Baselines of {WINDOW.label()} (Scenario A, 300 kW) on simulated 11-day histories, "
          f"{args.seeds} seeds per case, against the true no-event load")
    print(f"{'event day':<22}{'method':<15}{'mean err %':>11}{'worst |err| %':>15}"
          f"{'RMS err %':>11}{'credited kW':>13}{'true red. kW':>14}"
          f"{'adjustment (uncapped)':>24}")
    for (case, method), rows in results.items():
        a = np.array(rows)
        print(f"{case:<22}{method:<15}{100 * a[:, 0].mean():>11.2f}"
              f"{100 * np.abs(a[:, 0]).max():>15.2f}{100 * a[:, 1].mean():>11.2f}"
              f"{a[:, 2].mean():>13.1f}{a[:, 3].mean():>14.1f}"
              f"{a[:, 4].mean():>14.3f} ({a[:, 5].mean():.3f})")
    worst = float(np.abs(np.array(results[("like its neighbours", "caiso-10in10")])[:, 0]).max())
    ok = worst <= TARGET
    print(f"\nCAISO 10-in-10 on the day like its neighbours: worst error {100 * worst:.2f} % "
          f"({'within' if ok else 'MISSES'} the 5 % target); "
          f"{2 * args.seeds} histories written and read in {time.perf_counter() - started:.1f} s")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
