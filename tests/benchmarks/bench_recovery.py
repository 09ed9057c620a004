"""After the event: the recovery leg against today's return to baseline and a thermostat snap-back.

    python tests/benchmarks/bench_recovery.py              # Scenarios A, B, C, noise 0.01 °C
    python tests/benchmarks/bench_recovery.py --noise 0    # noise-free

Rows per scenario, side by side in one run on the paper's campus (deploy/campus.toml):

- ``recovery`` (the default, beyond the paper): the leader's trajectory brings ε_ref back to its
  pre-event value holding the campus at most ``cap`` kW above baseline (default: half of the
  peak commitment), the consensus takes every building with it;
- ``off`` (today before issue 13): every building returns to its baseline *power*; rooms drift
  back over R·C (7–19 h);
- ``snap-back``: a thermostat's recovery, each building cooling at its ramp limit (up to rated
  power) until it is back at its setpoint, from the state the event left it in.

Columns: rebound peak above the day-of baseline [kW] and as a fraction of the cap; time until
every building is within the tolerance (0.01 in ε) of its pre-event comfort index, measured
and predicted (analytic, edge_agent/core/recovery.py); energy paid back [kWh]; the largest
|ε_i − ε_i,pre| 30 min after the event; the event's tracking RMS (% of peak).  The issue's
check: with the default cap the rebound peak is within 5 % of the cap (never above) and the
time to comfort within ±10 % of the prediction (``ok`` / ``MISS``).  Not a test: a report.
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
import time
from typing import Any

import numpy as np

from edge_agent.config.campus import load_campus
from edge_agent.core.recovery import RecoveryChoice
from edge_agent.core.schedule import SCENARIOS
from leader_console.simulation.kpi import event_kpis
from leader_console.simulation.rebound import pre_event_comfort, snap_back
from leader_console.simulation.simulate import Campus, SimulationOptions, SimulationResult, simulate

DAY = dt.date(2026, 7, 15)  # the scenarios' day: a summer weekday of the campus


def gap_after(result: SimulationResult, seconds: float) -> float:
    schedule = result.schedule
    k = min(int(np.searchsorted(result.time, schedule.end_s + seconds)), len(result.time) - 1)
    pre = pre_event_comfort(result.time, result.comfort_index, schedule.start_s)
    return float(np.abs(result.comfort_index[k] - pre).max())


def minutes(seconds: float | None) -> str:
    return "never" if seconds is None else f"{seconds / 60:.0f}"


def rows_for(campus: Campus, scenario: str, noise: float) -> list[dict[str, Any]]:
    schedule = SCENARIOS[scenario].on(campus.calendar, DAY)
    options = SimulationOptions(sensor_noise=noise)
    on = simulate(campus, schedule, options)
    kon = event_kpis(on, scenario)
    off_schedule = schedule.model_copy(update={"recovery": RecoveryChoice(enabled=False)})
    off = simulate(campus, off_schedule, options)
    koff = event_kpis(off, scenario)
    snap = snap_back(off, tolerance=schedule.recovery.tolerance)
    rec = kon["recovery"]
    cap = rec["cap_kw"]
    return [
        {"row": "recovery", "peak": rec["rebound_peak_kw"], "cap": cap,
         "back": rec["time_to_comfort_s"], "predicted": rec["predicted_time_to_comfort_s"],
         "energy": rec["energy_paid_back_kwh"], "gap30": gap_after(on, 1800.0),
         "rms": kon["commitment"]["rms_error_pct"]},
        {"row": "off", "peak": koff["recovery"]["rebound_peak_kw"], "cap": cap,
         "back": koff["recovery"]["time_to_comfort_s"], "predicted": None,
         "energy": koff["recovery"]["energy_paid_back_kwh"], "gap30": gap_after(off, 1800.0),
         "rms": koff["commitment"]["rms_error_pct"]},
        {"row": "snap-back", "peak": snap["rebound_peak_kw"], "cap": cap,
         "back": snap["time_to_comfort_s"], "predicted": None,
         "energy": snap["energy_paid_back_kwh"], "gap30": float("nan"), "rms": float("nan")},
    ]


def verdict(row: dict[str, Any]) -> str:
    if row["row"] != "recovery":
        return ""
    peak_ok = 0.95 * row["cap"] <= row["peak"] <= row["cap"]
    time_ok = row["back"] is not None and abs(row["back"] - row["predicted"]) <= \
        0.1 * row["predicted"]
    return ("ok" if peak_ok else "MISS peak") + (", ok" if time_ok else ", MISS time")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--noise", type=float, default=0.01, help="sensor noise std, °C")
    parser.add_argument("--scenarios", default="ABC")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    campus = Campus.from_config(load_campus())
    print(f"RECOVERY after the event, mode meter-campus, sensor noise {args.noise:g} °C, "
          "tolerance 0.01 in ε; times in minutes after the last change has ramped")
    header = (f"{'scenario':<9}{'recovery':<11}{'peak kW':>9}{'cap kW':>8}{'peak/cap':>9}"
              f"{'back min':>9}{'pred min':>9}{'back/pred':>10}{'kWh':>7}{'gap +30min':>11}"
              f"{'RMS %':>7}  check")
    print(header)
    print("-" * len(header))
    for scenario in args.scenarios.upper():
        if scenario not in SCENARIOS:
            parser.error(f"unknown scenario {scenario!r}")
        for row in rows_for(campus, scenario, args.noise):
            ratio = "" if row["predicted"] is None or row["back"] is None else \
                f"{row['back'] / row['predicted']:.3f}"
            print(f"{scenario:<9}{row['row']:<11}{row['peak']:>9.1f}{row['cap']:>8.0f}"
                  f"{row['peak'] / row['cap']:>9.3f}{minutes(row['back']):>9}"
                  f"{minutes(row['predicted']) if row['predicted'] else '':>9}{ratio:>10}"
                  f"{row['energy']:>7.0f}{row['gap30']:>11.4f}{row['rms']:>7.2f}  "
                  f"{verdict(row)}")
    print("    off: back to baseline power, 'never' = not within the 30 min tail (ε drifts back "
          "over R·C); snap-back: time is one-sided (ε_i down to within tolerance, it then "
          "overshoots below the setpoint)")
    print(f"({time.perf_counter() - started:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
