"""A district in seconds: ``simulate --synthetic N --scenario C`` at 1,000 to 100,000 buildings.

    .venv/bin/python tests/benchmarks/bench_district.py                      # ~5 min at 2 cores
    .venv/bin/python tests/benchmarks/bench_district.py --sizes 1000,10000 --no-baseline
    .venv/bin/python tests/benchmarks/bench_district.py --skip-district     # tables 2 and 3

Every case is one ``leader-console simulate`` process (``python -m leader_console.cli``, text
output: the per-building JSON of ``--json`` alone costs 5 s at 10,000 buildings), whose wall
time is measured here and whose CPU time and peak RSS come from ``os.wait4`` (the child's own
rusage).  Each process's address space is capped (``RLIMIT_AS``, ``--memory-cap-gb``) so that a
mistake cannot take the machine down.

Two tables, side by side in one run:

1. District: this tree's code (streamed KPIs: no --plot/--rrd) against the baseline, the code
   of ``--baseline-src`` (default: main's code, exported with ``git archive`` into a temporary
   directory; give an older checkout to compare with it).  The code before issue 23 kept
   every (T, n) history, so the baseline is not run above ``--baseline-max`` buildings (such
   histories do not fit: the reason is printed; raise it for a baseline that streams too).
   ``--history full`` of this tree would not be an honest baseline: it also plans the
   recovery once, and its step loop is faster.
2. Recovery overhead: the same command with and without ``--no-recovery`` at 6 buildings (the
   campus file) and 1,000, for this tree and the baseline.  The recovery simulates the
   campus's return to comfort, ~2 h more than the run without it (the steps column), so the
   table gives the ratio of the whole runs and that of their cost per simulated step.
3. Recovery at the price of a step: in one process (``simulate()`` and the KPIs, no import
   or start-up), the run with the recovery against the run without it over the same
   simulated horizon (its tail lengthened by the recovery's): what planning and following the
   recovery cost, apart from simulating the ~2 h that the campus takes to return to comfort.

Targets (issue 23): 10,000 buildings ≤ 5 s and ≤ 1 GB peak RSS, 100,000 ≤ 60 s and ≤ 4 GB,
recovery ≤ 20 % on top of the run without it.  The machine is shared: the load average is
printed before and after, and the CPU column is what the process itself used.
"""

from __future__ import annotations

import argparse
import os
import re
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from installed import as_installed

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
TARGETS = {10_000: (5.0, 1.0), 100_000: (60.0, 4.0)}  # wall s, peak GB
# the baseline's peak RSS grows with its (T, n) histories: 6.7 GB at 10,000 buildings (issue 23)
BASELINE_PEAK_GB_PER_BUILDING = 6.7e-4


@dataclass(frozen=True)
class Case:
    wall_s: float
    cpu_s: float
    peak_mb: float
    steps: int | None
    ok: bool
    note: str = ""


def capped(limit_bytes: int) -> Callable[[], None]:
    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit_bytes, limit_bytes))
    return apply


def run_case(src: Path, args: list[str], cap_gb: float) -> Case:
    """One ``simulate`` process of the code at ``src``."""
    env = {**os.environ, "PYTHONPATH": str(src)}  # threads as a user's run has them
    command = [PY, "-m", "leader_console.cli", "simulate", "--scenario", "C", *args]
    started = time.perf_counter()
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        process = subprocess.Popen(command, stdout=out, stderr=err, env=env, cwd=src,
                                   preexec_fn=capped(int(cap_gb * 2**30)))
        _, status, usage = os.wait4(process.pid, 0)
        process.returncode = os.waitstatus_to_exitcode(status)
        wall = time.perf_counter() - started
        out.seek(0)
        text = out.read().decode(errors="replace")
        err.seek(0)
        error = err.read().decode(errors="replace").strip().splitlines()
    match = re.search(r"for (\d+) steps", text)
    note = "" if process.returncode == 0 else \
        f"exit {process.returncode}: {error[-1] if error else '?'}"
    return Case(wall_s=wall, cpu_s=usage.ru_utime + usage.ru_stime,
                peak_mb=usage.ru_maxrss / 1024.0, steps=int(match.group(1)) if match else None,
                ok=process.returncode == 0, note=note[:90])


def best(src: Path, args: list[str], cap_gb: float, repeat: int) -> Case:
    """The run of least CPU time: on a shared machine the least disturbed one."""
    cases = [run_case(src, args, cap_gb) for _ in range(repeat)]
    return min(cases, key=lambda c: (not c.ok, c.cpu_s))


def export_main(into: Path) -> Path:
    """main's code as committed, without a work tree of its own."""
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", "main"], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def load() -> str:
    return " ".join(f"{x:.1f}" for x in os.getloadavg())


def cell(case: Case | None) -> str:
    if case is None:
        return f"{'not run':>28}"
    if not case.ok:
        return f"{'failed':>28}"
    return f"{case.wall_s:8.1f} s {case.cpu_s:7.1f} s {case.peak_mb / 1024:6.2f} GB"


def verdict(n: int, case: Case | None) -> str:
    if n not in TARGETS or case is None or not case.ok:
        return ""
    wall, gb = TARGETS[n]
    met = case.wall_s <= wall and case.peak_mb / 1024 <= gb
    return f"{'meets' if met else 'MISSES'} ≤ {wall:g} s, ≤ {gb:g} GB"


def district_table(sizes: list[int], src: Path, baseline: Path | None, baseline_max: int,
                   cap_gb: float, repeat: int) -> None:
    print(f"\n(1) DISTRICT: simulate --scenario C --synthetic N (text output); "
          f"wall, CPU, peak RSS; cap {cap_gb:g} GB per process")
    print(f"  {'N':>7}  {'this tree: wall  CPU  peak':>28}  {'baseline: wall  CPU  peak':>28}"
          f"  target")
    notes = []
    for n in sizes:
        new = best(src, ["--synthetic", str(n)], cap_gb, repeat if n < 100_000 else 1)
        old: Case | None = None
        if baseline is not None and n <= baseline_max:
            old = best(baseline, ["--synthetic", str(n)], cap_gb, repeat)
        elif baseline is not None:
            need = BASELINE_PEAK_GB_PER_BUILDING * n
            notes.append(f"baseline at {n}: not run (--baseline-max {baseline_max}): code "
                         f"that keeps every (T, n) history would peak at ~{need:.0f} GB "
                         f"({BASELINE_PEAK_GB_PER_BUILDING * 1e4:.1f} GB per 10,000 buildings, "
                         f"issue 23's measure), above the {cap_gb:g} GB cap")
        for case, who in ((new, "this tree"), (old, "baseline")):
            if case is not None and not case.ok:
                notes.append(f"{who} at {n}: {case.note}")
        print(f"  {n:>7}  {cell(new)}  {cell(old)}  {verdict(n, new)}", flush=True)
    for note in notes:
        print(f"  note: {note}")


def recovery_table(src: Path, baseline: Path | None, cap_gb: float, repeat: int) -> None:
    print("\n(2) RECOVERY OVERHEAD: the same run with and without --no-recovery "
          f"(least CPU of {repeat}); ratios of the whole runs' wall and CPU times, and of the CPU "
          "time per simulated step")
    print(f"  {'code':<10}{'N':>6}  {'with: wall  CPU  steps':>24}  "
          f"{'without: wall  CPU  steps':>26}  {'wall':>5} {'CPU':>5} {'CPU/step':>8}"
          "  target ≤ 1.20 (CPU)")
    for who, tree in (("this tree", src), ("baseline", baseline)):
        if tree is None:
            continue
        for n in (6, 1000):
            size = [] if n == 6 else ["--synthetic", str(n)]
            args = [*size, "--sensor-noise", "0.01"]
            on = best(tree, args, cap_gb, repeat)
            off = best(tree, [*args, "--no-recovery"], cap_gb, repeat)
            if not (on.ok and off.ok and on.steps and off.steps):
                print(f"  {who:<10}{n:>6}  failed: {on.note or off.note}")
                continue
            cpu = on.cpu_s / off.cpu_s
            per_step = (on.cpu_s / on.steps) / (off.cpu_s / off.steps)
            print(f"  {who:<10}{n:>6}  {on.wall_s:6.2f} s {on.cpu_s:6.2f} s {on.steps:5d}  "
                  f"{off.wall_s:8.2f} s {off.cpu_s:6.2f} s {off.steps:5d}  "
                  f"{on.wall_s / off.wall_s:5.2f} {cpu:5.2f} {per_step:8.2f}  "
                  f"run {'meets' if cpu <= 1.2 else 'misses'}, per step "
                  f"{'meets' if per_step <= 1.2 else 'misses'}", flush=True)


def equal_horizon_child(n: int, repeat: int) -> None:
    """In this process: the recovery's run against the run without it over the same
    simulated horizon (its tail lengthened by the recovery's), least CPU of ``repeat`` each,
    alternating; prints one JSON line."""
    import dataclasses
    import datetime as dt
    import json

    from edge_agent.config.campus import load_campus
    from edge_agent.core.recovery import RecoveryChoice
    from edge_agent.core.schedule import SCENARIOS
    from leader_console.planning.feasibility import feasibility
    from leader_console.simulation.kpi import event_kpis
    from leader_console.simulation.rebound import tail_of
    from leader_console.simulation.simulate import Campus, SimulationOptions, simulate
    from leader_console.simulation.synthetic import synthetic_campus

    config = load_campus()
    reference = Campus.from_config(config)
    campus = reference if n == 6 else synthetic_campus(n, 0, base=config)
    schedule = SCENARIOS["C"].on(campus.calendar, dt.date(2026, 7, 15))
    if n != 6:  # scaled as `simulate --synthetic` scales it
        ambient = float(campus.ambient(schedule.start_s))
        factor = float(campus.params.counterfactual_power(ambient).sum()
                       / reference.params.counterfactual_power(ambient).sum())
        ceiling = feasibility(schedule.scaled(factor), campus.params, campus.leader,
                              campus.ambient).ceiling_kw
        factor = min(factor, 0.8 * ceiling / schedule.peak_kw)
        schedule = schedule.scaled(factor)
    options = SimulationOptions(sensor_noise=0.01)
    off_schedule = schedule.model_copy(update={"recovery": RecoveryChoice(enabled=False)})
    on_cpu, off_cpu, steps = [], [], (0, 0)
    for _ in range(repeat):
        started = time.process_time()
        on = simulate(campus, schedule, options, history="kpis")
        event_kpis(on)
        on_cpu.append(time.process_time() - started)
        longer = dataclasses.replace(options, tail_s=options.tail_s + tail_of(on.recovery_plan))
        started = time.process_time()
        off = simulate(campus, off_schedule, longer, history="kpis")
        event_kpis(off)
        off_cpu.append(time.process_time() - started)
        steps = (len(on.time), len(off.time))
    print(json.dumps({"on": min(on_cpu), "off": min(off_cpu), "steps": steps}))


def equal_horizon_table(src: Path, cap_gb: float, repeat: int) -> None:
    import json
    print("\n(3) RECOVERY AT THE PRICE OF A STEP: in one process, simulate() + KPIs with the "
          "recovery against without it over the same simulated horizon (least CPU of "
          f"{repeat}, alternating)")
    print(f"  {'N':>6}  {'steps':>11}  {'with':>8}  {'without':>8}  {'ratio':>6}  target ≤ 1.20")
    for n in (6, 1000):
        env = {**os.environ, "PYTHONPATH": str(src)}
        done = subprocess.run([PY, __file__, "--child-equal-horizon", str(n),
                               "--recovery-repeat", str(repeat)], env=env, cwd=src,
                              capture_output=True, text=True,
                              preexec_fn=capped(int(cap_gb * 2**30)))
        if done.returncode != 0:
            print(f"  {n:>6}  failed: {done.stderr.strip().splitlines()[-1:]}")
            continue
        figures = json.loads(done.stdout.strip().splitlines()[-1])
        ratio = figures["on"] / figures["off"]
        steps = "/".join(map(str, figures["steps"]))
        print(f"  {n:>6}  {steps:>11}  {figures['on']:6.2f} s  {figures['off']:6.2f} s  "
              f"{ratio:6.2f}  {'meets' if ratio <= 1.2 else 'misses'}", flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="1000,10000,100000",
                        help="campus sizes of table 1, comma-separated (default %(default)s)")
    parser.add_argument("--baseline-src", type=Path, default=None, metavar="DIR",
                        help="a checkout of the code to compare with (default: main's code, "
                             "exported into a temporary directory)")
    parser.add_argument("--no-baseline", action="store_true", help="this tree's code only")
    parser.add_argument("--baseline-max", type=int, default=1000, metavar="N",
                        help="largest campus the baseline runs (default %(default)s: at "
                             "10,000 it needs ~6.7 GB, more than a helper may use here)")
    parser.add_argument("--memory-cap-gb", type=float, default=8.0, metavar="GB",
                        help="address-space cap of every process (default %(default)s)")
    parser.add_argument("--repeat", type=int, default=1,
                        help="least CPU of this many runs (100,000: always one)")
    parser.add_argument("--recovery-repeat", type=int, default=5,
                        help="best of this many in table 2 (default %(default)s)")
    parser.add_argument("--skip-district", action="store_true", help="no table 1")
    parser.add_argument("--skip-recovery", action="store_true", help="no table 2")
    parser.add_argument("--skip-equal-horizon", action="store_true", help="no table 3")
    parser.add_argument("--child-equal-horizon", type=int, default=None, metavar="N",
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child_equal_horizon is not None:
        equal_horizon_child(args.child_equal_horizon, args.recovery_repeat)
        return 0
    try:
        sizes = [int(s) for s in args.sizes.split(",") if s]
    except ValueError:
        parser.error(f"--sizes: not a list of integers: {args.sizes!r}")
    if not sizes or min(sizes) < 1:
        parser.error("--sizes needs positive campus sizes")
    if args.baseline_src is not None and not (args.baseline_src / "leader_console").is_dir():
        parser.error(f"--baseline-src: no leader_console package in {args.baseline_src}")
    print(f"bench_district: {os.cpu_count()} cores, load average {load()} at the start")
    with tempfile.TemporaryDirectory(prefix="bench-district-") as scratch:
        baseline: Path | None = None
        if not args.no_baseline:
            baseline = args.baseline_src or export_main(Path(scratch))
            print(f"  baseline: {'main (git archive)' if args.baseline_src is None else baseline}")
        as_installed(ROOT, *([baseline] if baseline is not None else []))
        if not args.skip_district:
            district_table(sizes, ROOT, baseline, args.baseline_max, args.memory_cap_gb,
                           args.repeat)
        if not args.skip_recovery:
            recovery_table(ROOT, baseline, args.memory_cap_gb, args.recovery_repeat)
        if not args.skip_equal_horizon:
            equal_horizon_table(ROOT, args.memory_cap_gb, args.recovery_repeat)
    print(f"\n  load average {load()} at the end (2 cores shared: wall times above the CPU "
          "column waited for a core)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
