"""Accuracy and speed of every estimation mode, printed as tables.

    python tests/benchmarks/bench_core.py            # full: 5 conditions x 3 scenarios x all modes
    python tests/benchmarks/bench_core.py --quick    # 2 conditions, one speed repeat

(i) Accuracy.  One table per scenario (A, B, C of the paper); rows are the modes of
``edge_agent.core.modes.MODES``, columns the RMS commitment error [kW] (and % of the scenario's
peak commitment) outside the settling windows (``leader_console.simulation.kpi``) under five sensor
/ model conditions, then the comfort spread max and the input sign reversals per hour under the
reference condition (noise 0.01 °C).  Explicit modes (forward Euler on the sign terms or a finite
difference: ``discretization == "explicit"``, except the baselines, which integrate nothing) run
at step 1 s, since they are inaccurate at the campus's 5 s; the others at the campus file's step.
Each cell is the mean over ``--seeds`` seeds (default 3; 1 with ``--quick``) of the noise and
model-error draws; a deterministic condition (no noise, no model error) runs once.

(ii) Speed.  Wall time of ``simulate()`` for the 6-building campus over Scenario C at the
default mode's step, and for a synthetic campus of 1000 buildings; best of a few repeats,
against the targets (6 buildings < 0.3 s, 1000 buildings < 1 s).  No assertions: this is a
report, not a test.
"""

from __future__ import annotations

import argparse
import datetime as dt
import math
import os
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from edge_agent.config.campus import load_campus
from edge_agent.core.modes import BASELINE_ESTIMATORS, DEFAULT_MODE, MODES, EstimationMode
from edge_agent.core.schedule import SCENARIOS, CommitmentSchedule
from leader_console.simulation.kpi import commitment_tracking, event_kpis
from leader_console.simulation.simulate import Campus, SimulationOptions, simulate

DAY = dt.date(2026, 7, 15)  # the scenarios' day: a summer weekday of the campus

EXPLICIT_STEP_S = 1.0
SPEED_TARGETS_S = {6: 0.3, 1000: 1.0}


@dataclass(frozen=True)
class Condition:
    label: str
    sensor_noise: float  # °C std
    quantization: float  # °C
    model_error: float  # fraction


REFERENCE = Condition("noise .01", 0.01, 0.0, 0.0)
CONDITIONS = (
    Condition("noise 0", 0.0, 0.0, 0.0),
    REFERENCE,
    Condition("noise .03", 0.03, 0.0, 0.0),
    Condition("quant 0.1", 0.01, 0.1, 0.0),
    Condition("model 15%", 0.01, 0.0, 0.15),
)
QUICK_CONDITIONS = (REFERENCE, CONDITIONS[-1])


def needs_fine_step(mode: EstimationMode) -> bool:
    """Explicit sign terms or a finite difference: accurate only at 1 s."""
    return mode.discretization == "explicit" and mode.estimator not in BASELINE_ESTIMATORS


def step_for(mode: EstimationMode) -> float | None:
    return EXPLICIT_STEP_S if needs_fine_step(mode) else None


@dataclass
class Cell:
    rms_kw: float = math.nan
    rms_pct: float = math.nan
    spread: float = math.nan
    reversals_per_h: float = math.nan
    variation_kw_per_h: float = math.nan
    error: str = ""

    def accuracy(self) -> str:
        if self.error:
            return "error"
        return format_accuracy(self.rms_kw, self.rms_pct)


def format_accuracy(rms_kw: float, rms_pct: float) -> str:
    return f"{rms_kw:6.1f} {rms_pct:4.0f}%" if rms_pct >= 9.5 else \
        f"{rms_kw:6.2f} {rms_pct:4.1f}%"


def no_action_error(schedule: CommitmentSchedule, step: float) -> tuple[float, float]:
    """RMS error [kW, %] of a campus that ignores the commitment, on the simulator's grid."""
    options = SimulationOptions()
    start = schedule.start_s - options.lead_s
    steps = int(np.ceil((schedule.end_s + options.tail_s - start) / step))
    grid = start + step * np.arange(steps, dtype=np.float64)
    tracking = commitment_tracking(grid, np.zeros(steps), schedule)
    return tracking.rms_error_kw, tracking.rms_error_pct


def run_cell(campus: Campus, scenario: str, mode: EstimationMode, condition: Condition,
             seeds: list[int]) -> Cell:
    """The mean KPIs over ``seeds``."""
    random = condition.sensor_noise > 0 or condition.model_error > 0
    runs = [run_one(campus, scenario, mode, condition, seed)
            for seed in (seeds if random else seeds[:1])]
    failed = [run for run in runs if run.error]
    if failed:
        return failed[0]
    def mean(name: str) -> float:
        return float(np.mean([getattr(run, name) for run in runs]))

    return Cell(rms_kw=mean("rms_kw"), rms_pct=mean("rms_pct"), spread=mean("spread"),
                reversals_per_h=mean("reversals_per_h"),
                variation_kw_per_h=mean("variation_kw_per_h"))


def run_one(campus: Campus, scenario: str, mode: EstimationMode, condition: Condition,
            seed: int) -> Cell:
    schedule = SCENARIOS[scenario].on(campus.calendar, DAY)
    options = SimulationOptions(mode=mode.name, sensor_noise=condition.sensor_noise,
                                quantization=condition.quantization,
                                model_error=condition.model_error, seed=seed,
                                step=step_for(mode))
    try:
        kpis = event_kpis(simulate(campus, schedule, options), scenario)
    except Exception as exc:  # a report: show the failure in its cell and carry on
        return Cell(error=f"{type(exc).__name__}: {exc}")
    return Cell(rms_kw=kpis["commitment"]["rms_error_kw"],
                rms_pct=kpis["commitment"]["rms_error_pct"],
                spread=kpis["comfort"]["comfort_spread_max"],
                reversals_per_h=kpis["actuation"]["input_sign_reversals_per_h"],
                variation_kw_per_h=kpis["actuation"]["power_variation_kw_per_h"])


def accuracy_tables(campus: Campus, conditions: tuple[Condition, ...], scenarios: list[str],
                    modes: list[str], seeds: list[int], out: Callable[[str], None]) -> float:
    started = time.perf_counter()
    default_step = campus.control.step
    out("(i) ACCURACY: RMS commitment error outside the settling windows, kW (% of peak)")
    out(f"    step: {EXPLICIT_STEP_S:g} s for the explicit modes "
        f"({', '.join(m for m in modes if needs_fine_step(MODES[m]))}), "
        f"{default_step:g} s (campus file) for the others")
    out(f"    mean over seeds {seeds} where the condition is random")
    for c in conditions:
        out(f"    {c.label:<10} = sensor noise {c.sensor_noise:g} °C, quantization "
            f"{c.quantization:g} °C, model error (R, C) ±{c.model_error:g}")
    out(f"    at {REFERENCE.label}: spread = max over the event of max_i ε_i − min_i ε_i; "
        f"rev/h = sign reversals of u per hour (building mean); TV = total variation of the "
        f"buildings' power, kW/h")
    out("    'no action' = the error of a campus that ignores the commitment (RMS of R*)")
    errors: list[str] = []
    for scenario in scenarios:
        description = SCENARIOS[scenario].description
        schedule = SCENARIOS[scenario].on(campus.calendar, DAY)
        out("")
        out(f"Scenario {scenario}: {description} (peak {schedule.peak_kw:g} kW)")
        header = f"{'mode':<15}{'step':>5} " + "".join(f"{c.label:>14}" for c in conditions) \
            + f"{'spread':>9}{'rev/h':>7}{'TV kW/h':>9}"
        out(header)
        out("-" * len(header))
        idle = format_accuracy(*no_action_error(schedule, default_step))
        out(f"{'(no action)':<15}{default_step:>4g}s " + f"{idle:>14}" * len(conditions))
        for name in modes:
            mode = MODES[name]
            cells = {c.label: run_cell(campus, scenario, mode, c, seeds) for c in conditions}
            for label, cell in cells.items():
                if cell.error:
                    errors.append(f"{scenario} {name} {label}: {cell.error}")
            reference = cells.get(REFERENCE.label, next(iter(cells.values())))
            step = step_for(mode) or default_step
            out(f"{name:<15}{step:>4g}s " + "".join(f"{cells[c.label].accuracy():>14}"
                                                    for c in conditions)
                + f"{reference.spread:>9.4f}{reference.reversals_per_h:>7.0f}"
                + f"{reference.variation_kw_per_h:>9.0f}")
    for line in errors:
        out(f"  ERROR {line}")
    return time.perf_counter() - started


def time_simulation(campus: Campus, scenario: str, repeats: int) -> tuple[float, float, int]:
    """Best total simulate() wall time, its stepping loop alone, and the number of steps."""
    schedule = SCENARIOS[scenario].on(campus.calendar, DAY)
    best_total, best_loop, steps = math.inf, math.inf, 0
    for _ in range(repeats):
        started = time.perf_counter()
        # the event's horizon (the recovery's first 30 min), as before recovery existed
        result = simulate(campus, schedule, SimulationOptions(mode=DEFAULT_MODE,
                                                              follow_recovery=False))
        best_total = min(best_total, time.perf_counter() - started)
        best_loop = min(best_loop, result.wall_time_s)
        steps = len(result.time)
    return best_total, best_loop, steps


def speed_table(campus: Campus, repeats: int, out: Callable[[str], None]) -> None:
    scenario = "C"
    step = campus.control.step
    out("")
    out(f"(ii) SPEED: simulate() over Scenario {scenario}, mode {DEFAULT_MODE} (default), "
        f"step {step:g} s, best of {repeats}")
    out(f"    python {platform.python_version()}, numpy {np.__version__}, "
        f"{os.cpu_count()} CPUs, {platform.machine()}")
    header = (f"{'campus':<22}{'steps':>7}{'total s':>9}{'loop s':>8}{'target s':>10}"
              f"{'total/target':>14}{'sim time/wall':>15}{'µs/step/bldg':>14}")
    out(header)
    out("-" * len(header))
    campuses: list[tuple[str, Campus | None, str]] = [(f"{campus.name} (6)", campus, "")]
    try:
        from leader_console.simulation.synthetic import synthetic_campus
    except ImportError as exc:
        campuses.append(("synthetic (1000)", None, f"leader_console.simulation.synthetic: {exc}"))
    else:
        campuses.append(("synthetic (1000)", synthetic_campus(1000, 0), ""))
    # warm-up: imports, first-call allocations
    simulate(campus, SCENARIOS["A"].on(campus.calendar, DAY), SimulationOptions(mode=DEFAULT_MODE))
    for label, candidate, problem in campuses:
        if candidate is None:
            out(f"{label:<22}  not available ({problem})")
            continue
        n = len(candidate.params)
        total, loop, steps = time_simulation(candidate, scenario, repeats)
        target = SPEED_TARGETS_S.get(n, math.nan)
        simulated = steps * candidate.control.step
        verdict = "ok" if total < target else "OVER"
        out(f"{label:<22}{steps:>7}{total:>9.3f}{loop:>8.3f}{target:>10.2f}"
            f"{total / target:>13.2f}x{simulated / total:>14.0f}x"
            f"{1e6 * loop / (steps * n):>14.2f}  {verdict}")
    out("    total = the whole simulate() call; loop = its stepping loop "
        "(SimulationResult.wall_time_s); sim time/wall = how much faster than real time")
    out("    horizon: the event and 30 min after it (follow_recovery=False); the recovery "
        "table is tests/benchmarks/bench_recovery.py")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    parser.add_argument("--quick", action="store_true",
                        help=f"only {REFERENCE.label} and model error 15 %%, one speed repeat")
    parser.add_argument("--scenarios", default="ABC", help="subset of ABC (default: all)")
    parser.add_argument("--modes", default=",".join(MODES),
                        help="comma-separated modes (default: every mode in MODES)")
    parser.add_argument("--seeds", type=int, default=None,
                        help="seeds 0..N-1 per random condition (default 3, --quick 1)")
    parser.add_argument("--no-speed", action="store_true", help="skip the speed table")
    parser.add_argument("--no-accuracy", action="store_true", help="skip the accuracy tables")
    args = parser.parse_args(argv)
    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    unknown = [m for m in modes if m not in MODES]
    scenarios = [s for s in args.scenarios.upper() if s in SCENARIOS]
    if unknown or not scenarios:
        parser.error(f"unknown modes {unknown} or no scenario in {args.scenarios!r}")

    def out(line: str) -> None:
        print(line, flush=True)

    seeds = list(range(args.seeds if args.seeds is not None else 1 if args.quick else 3))
    if not seeds:
        parser.error("--seeds must be at least 1")
    started = time.perf_counter()
    campus = Campus.from_config(load_campus())
    extra: dict[str, Any] = {}
    if not args.no_accuracy:
        conditions = QUICK_CONDITIONS if args.quick else CONDITIONS
        extra["accuracy_s"] = accuracy_tables(campus, conditions, scenarios, modes, seeds,
                                              out)
    if not args.no_speed:
        speed_table(campus, 1 if args.quick else 3, out)
    out("")
    out(f"benchmark wall time {time.perf_counter() - started:.1f} s"
        + (f" (accuracy {extra['accuracy_s']:.1f} s)" if extra else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
