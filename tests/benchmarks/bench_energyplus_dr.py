"""DR on the EnergyPlus campus against what the buildings would have drawn (issue 20, item 3).

    python tests/benchmarks/bench_energyplus_dr.py \\
        [--scenario A B C] [--scale F] [--run LABEL=RECORD_DIR ...] [--jobs 2]

The reference is EnergyPlus itself: each prototype of the EnergyPlus campus
(deploy/energyplus/campus_plant.py; E0 and E2 are the same office_medium, run once and counted
twice) runs the event day (2026-07-15, TMY3 Denver) free-running on its own schedules.  Against
it, per building and for the campus:

* **fixed offset** (the common practice, no agent, no campus file: what a BMS schedule does by
  itself): every conditioned zone's own cooling setpoint +``FIXED_OFFSET_C`` while a scenario
  commits a reduction (A and B: 16:00 to 17:05, the last ramp's end; C: 16:00 to 18:05), the
  window of the simulator's ``--mode fixed-offset``;
* each ``--run LABEL=DIR``: the record directory of a ``campus-launch --plant energyplus`` run
  (e.g. ``--mode paper``, and the default mode), its buildings' facility power rebuilt from
  the records (the HVAC power each agent saw plus the base load its campus file subtracted,
  at the agent's outdoor air).

Reported: the shed (reference − power) against the commitment over [start, end] of the event
(RMS and maximum error, energy), the floor-area-weighted zone temperature against the band of
the commissioned campus file (``--campus``: row setpoint + comfort tolerance; for the fixed
offset also the worst single zone above its own setpoint), and the rebound after the event
(3 h) against the default cap (half the peak commitment, edge_agent/core/recovery.py).

Wall time: the reference and offset runs are 15 EnergyPlus days (sizing and warm-up each),
about 5 min on two cores.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import multiprocessing
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from deploy.energyplus import catalogue
from deploy.energyplus.campus_plant import ENERGYPLUS_CAMPUS, PLANT
from deploy.energyplus.model_file import RunDays
from deploy.energyplus.runner import RunConfig
from deploy.energyplus.trends import Bump, simulate
from edge_agent.clock.calendar import CampusCalendar
from edge_agent.config.campus import CampusConfig, load_campus
from edge_agent.core.base_load import BaseLoad
from edge_agent.core.fixed_offset import FIXED_OFFSET_C
from edge_agent.core.recovery import DEFAULT_CAP_FRACTION
from edge_agent.core.schedule import SCENARIOS, CommitmentSchedule

COMMISSIONED = ENERGYPLUS_CAMPUS.with_name("campus-energyplus-commissioned.toml")
REBOUND_S = 3 * 3600.0  # after the event: long enough for the zones to be back on setpoint
SETTLEMENT_INTERVAL_S = 900.0  # a utility's interval meter (OpenADR reports, settlement)
Window = tuple[float, float] | None  # the offset's [start, end) in UTC s; None: the reference


@dataclass(frozen=True)
class Run:
    """One free-running day of one prototype, per one-minute step ending at ``time_s``."""

    time_s: np.ndarray
    power_kw: np.ndarray  # mean over the minute before time_s
    zone_c: np.ndarray  # floor-area-weighted, at time_s
    zones_c: np.ndarray  # (steps, zones)
    zone_setpoints_c: np.ndarray  # (steps, zones), the own schedules'
    wall_s: float

    @property
    def mid_s(self) -> np.ndarray:
        """The middle of each sample's minute (its power is the minute's mean)."""
        return self.time_s - 30.0


def run_day(model: str, weather: str, day: dt.date, window: Window) -> Run:
    config = RunConfig(model, weather, RunDays(day, 1))
    bumps = [] if window is None else [Bump(window[0], window[1], FIXED_OFFSET_C)]
    with tempfile.TemporaryDirectory(prefix=f"eplus-dr-{model}-") as run_dir:
        samples, wall = simulate(config, bumps, Path(run_dir))
    return Run(np.array([s.time_s for s in samples]),
               np.array([s.facility_power_kw for s in samples]),
               np.array([s.zone_temperature_c for s in samples]),
               np.array([s.zone_temperatures_c for s in samples]),
               np.array([s.own_setpoints_c for s in samples]), wall)


@dataclass(frozen=True)
class Series:
    """One building under one strategy, on the times ``t`` (UTC s)."""

    t: np.ndarray
    shed_kw: np.ndarray  # reference − power
    zone_c: np.ndarray  # weighted zone temperature
    worst: tuple[str, float, float] | None = None  # zone, max above own setpoint, reference's


def offset_series(model: str, reference: Run, offset: Run, watched: np.ndarray) -> Series:
    names = [z.zone for z in catalogue.thermostats(
        catalogue.model_path(model).read_text(errors="replace"))]
    above = offset.zones_c - offset.zone_setpoints_c
    zone = int(np.argmax(above[watched].max(axis=0)))
    before = reference.zones_c - reference.zone_setpoints_c
    return Series(reference.mid_s, reference.power_kw - offset.power_kw, offset.zone_c,
                  (names[zone], float(above[watched, zone].max()),
                   float(before[watched, zone].max())))


def record_series(path: Path, base: BaseLoad, reference: Run) -> Series:
    """A launcher run's building: facility power = the HVAC power the agent saw + the base load
    its campus file subtracted; the reference's minute mean at each tick."""
    rows = [json.loads(line) for line in path.read_text().splitlines()]
    t = np.array([r["time_s"] for r in rows])
    facility = np.array([r["power_kw"] + base(r["time_s"], r["ambient_c"]) for r in rows])
    expected = np.interp(t, reference.mid_s, reference.power_kw)
    return Series(t, expected - facility, np.array([r["temperature_c"] for r in rows]))


@dataclass(frozen=True)
class Outcome:
    mean_shed_kw: float
    shed_kwh: float
    above_band_c: float  # max weighted zone − band top (negative: inside), event and rebound
    rebound_peak_kw: float
    rebound_kwh: float


def event_and_rebound(t: np.ndarray, schedule: CommitmentSchedule
                      ) -> tuple[np.ndarray, np.ndarray, float]:
    """The samples of the event, those of the rebound window after it, and a sample's hours."""
    event = (t >= schedule.start_s) & (t <= schedule.end_s)
    after = (t > schedule.end_s) & (t <= schedule.end_s + REBOUND_S)
    return event, after, float(np.median(np.diff(t))) / 3600.0


def outcome(series: Series, schedule: CommitmentSchedule, band_top_c: float) -> Outcome:
    t, shed = series.t, series.shed_kw
    event, after, step_h = event_and_rebound(t, schedule)
    watched = event | after
    return Outcome(float(shed[event].mean()), float(shed[event].sum() * step_h),
                   float(series.zone_c[watched].max() - band_top_c),
                   float(max(0.0, -shed[after].min())),
                   float(np.clip(-shed[after], 0.0, None).sum() * step_h))


def interval_rms(t: np.ndarray, error: np.ndarray, start_s: float,
                 interval_s: float = SETTLEMENT_INTERVAL_S) -> float:
    """RMS over the event of the error's means over its 15-min intervals from the start: what
    a utility's interval meter sees, without the minute-scale swings of the buildings' own
    compressor staging (which the minute RMS counts in full)."""
    bins = ((t - start_s) // interval_s).astype(int)
    means = [error[bins == k].mean() for k in np.unique(bins)]
    return float(np.sqrt(np.mean(np.square(means))))


def campus_line(label: str, series: list[Series], schedule: CommitmentSchedule) -> str:
    t = series[0].t
    shed = np.sum([np.interp(t, s.t, s.shed_kw) for s in series], axis=0)
    event, after, step_h = event_and_rebound(t, schedule)
    committed = schedule.level(t)
    error = shed[event] - committed[event]
    rms, worst, peak = float(np.sqrt(np.mean(error ** 2))), float(np.abs(error).max()), \
        schedule.peak_kw
    rebound, cap = float(max(0.0, -shed[after].min())), DEFAULT_CAP_FRACTION * peak
    per_interval = interval_rms(t[event], error, schedule.start_s)
    return (f"| {label} | {rms:.1f} ({rms / peak:.1%}) | "
            f"{per_interval:.1f} ({per_interval / peak:.1%}) | "
            f"{worst:.1f} ({worst / peak:.1%}) | "
            f"{shed[event].sum() * step_h:.0f} / {committed[event].sum() * step_h:.0f} | "
            f"{rebound:.0f} / {cap:.0f} ({rebound / cap:.2f}×) |")


def reference_swing(references: list[Run], schedule: CommitmentSchedule,
                    interval_s: float = SETTLEMENT_INTERVAL_S) -> float:
    """RMS over the event of the campus reference's own swing about its centred 15-min mean:
    the buildings' staging on the day without DR.  A run's shed is the reference less its
    power, so this swing is in every run's minute error, uncorrelated with its own: about a
    floor under the minute RMS that no controller can go below."""
    t = references[0].mid_s
    campus = np.sum([np.interp(t, r.mid_s, r.power_kw) for r in references], axis=0)
    width = round(interval_s / float(np.median(np.diff(t))))
    trend = np.convolve(campus, np.ones(width) / width, mode="same")
    event = (t >= schedule.start_s) & (t <= schedule.end_s)
    return float(np.sqrt(np.mean((campus - trend)[event] ** 2)))


def reference_runs(models: list[str], windows: list[Window], weather: str, day: dt.date,
                   jobs: int) -> dict[tuple[str, Window], Run]:
    todo = [(m, w) for m in models for w in windows]
    print(f"{len(todo)} EnergyPlus days ({len(models)} prototypes × {len(windows)} runs), "
          f"{jobs} at a time, {weather}, {day}", file=sys.stderr, flush=True)
    started = time.monotonic()
    runs: dict[tuple[str, Window], Run] = {}
    context = multiprocessing.get_context("spawn")  # one EnergyPlus per fresh process
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = {pool.submit(run_day, m, weather, day, w): (m, w) for m, w in todo}
        for future, key in futures.items():
            runs[key] = future.result()
            print(f"  {key[0]} {'reference' if key[1] is None else 'offset'}: "
                  f"{runs[key].wall_s:.0f} s ({time.monotonic() - started:.0f} s in all)",
                  file=sys.stderr, flush=True)
    return runs


def print_scenario(name: str, schedule: CommitmentSchedule, calendar: CampusCalendar,
                   campus: CampusConfig, offsets: dict[str, Series],
                   launched: dict[str, dict[str, Series]], references: list[Run]) -> None:
    band = {b.id: b.setpoint + b.comfort_tolerance for b in campus.buildings}
    print(f"\n### Scenario {name} ({schedule.describe(calendar)})\n")
    print(f"Fixed offset: every building +{FIXED_OFFSET_C} °C from "
          f"{calendar.format(schedule.start_s)} to {calendar.local(schedule.end_s):%H:%M}.\n")
    print("| id | prototype | strategy | mean shed kW | shed kWh | weighted zone above the band's "
          "top, max °C | worst zone above its setpoint °C (the same zone, reference day) | "
          "rebound peak kW | rebound kWh |")
    print("|---|---|---|---|---|---|---|---|---|")
    for building in campus.ids:
        strategies = {"fixed offset": offsets[building]} | {
            label: runs[building] for label, runs in launched.items()}
        for label, series in strategies.items():
            o = outcome(series, schedule, band[building])
            worst = "–" if series.worst is None else \
                f"{series.worst[1]:+.2f} {series.worst[0]} ({series.worst[2]:+.2f})"
            print(f"| {building} | {PLANT[building]} | {label} | {o.mean_shed_kw:.1f} | "
                  f"{o.shed_kwh:.1f} | {o.above_band_c:+.2f} | {worst} | "
                  f"{o.rebound_peak_kw:.1f} | {o.rebound_kwh:.1f} |")
    print("\n| campus | tracking RMS kW (of the peak) | RMS of 15-min means kW | max error kW | "
          "shed / committed kWh | rebound peak / default cap kW |")
    print("|---|---|---|---|---|---|")
    print(campus_line("fixed offset", [offsets[b] for b in campus.ids], schedule))
    for label, runs in launched.items():
        print(campus_line(label, [runs[b] for b in campus.ids], schedule))
    swing = reference_swing(references, schedule)
    print(f"\nThe reference day's own swing about its 15-min mean over the event: {swing:.1f} kW "
          f"RMS ({swing / schedule.peak_kw:.1%} of the peak). Every run's minute error "
          "holds it, uncorrelated with the run's own: about a floor under the minute RMS.")


def parse_run(text: str) -> tuple[str, Path]:
    label, sep, folder = text.partition("=")
    if not sep or not label or not Path(folder).is_dir():
        raise argparse.ArgumentTypeError(f"--run {text!r}: expected LABEL=RECORD_DIR, an "
                                         "existing directory")
    return label, Path(folder)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--date", type=dt.date.fromisoformat, default=dt.date(2026, 7, 15),
                   help="the event day (default 2026-07-15, a Wednesday)")
    p.add_argument("--weather", default="denver", choices=sorted(catalogue.WEATHER))
    p.add_argument("--scenario", nargs="+", default=sorted(SCENARIOS), choices=sorted(SCENARIOS))
    p.add_argument("--scale", type=float, default=1.0,
                   help="the scenarios' levels × F, as campus-launch --scale (default 1)")
    p.add_argument("--campus", type=Path, default=COMMISSIONED,
                   help="the campus file whose bands and base loads count (default: the "
                        "commissioned one)")
    p.add_argument("--run", type=parse_run, action="append", default=[],
                   metavar="LABEL=DIR", help="a campus-launch --plant energyplus record "
                                             "directory of the first --scenario")
    p.add_argument("--jobs", type=int, default=2, help="EnergyPlus runs at once (default 2)")
    args = p.parse_args(argv)

    campus = load_campus(args.campus)
    calendar = CampusCalendar(RunConfig(PLANT[campus.ids[0]], args.weather,
                                        RunDays(args.date, 1)).zone)
    schedules = {n: SCENARIOS[n].on(calendar, args.date).scaled(args.scale)
                 for n in args.scenario}
    windows = sorted({(s.start_s, s.end_s) for s in schedules.values()})
    models = sorted({PLANT[b] for b in campus.ids})
    started = time.monotonic()
    runs = reference_runs(models, [None, *windows], args.weather, args.date, args.jobs)
    bases = {b.id: BaseLoad.of_building(b, calendar) for b in campus.buildings}
    for name, schedule in schedules.items():
        window = (schedule.start_s, schedule.end_s)
        offsets = {}
        for building in campus.ids:
            reference, offset = runs[(PLANT[building], None)], runs[(PLANT[building], window)]
            watched = (reference.mid_s >= schedule.start_s) & \
                (reference.mid_s <= schedule.end_s + REBOUND_S)
            offsets[building] = offset_series(PLANT[building], reference, offset, watched)
        launched = {} if name != args.scenario[0] else {
            label: {b: record_series(folder / f"{b}.jsonl", bases[b], runs[(PLANT[b], None)])
                    for b in campus.ids} for label, folder in args.run}
        print_scenario(name, schedule, calendar, campus, offsets, launched,
                       [runs[(PLANT[b], None)] for b in campus.ids])
    print(f"\n{time.monotonic() - started:.0f} s wall", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
