"""The local setpoint loop against EnergyPlus buildings: the kick it meets, and its limit cycle.

    python tests/benchmarks/bench_local_loop.py [--models office_medium hotel_large ...]
        [--jobs 2]

For each prototype of the EnergyPlus campus (its first building in the commissioned campus
file), four free-running EnergyPlus days (2026-07-15, TMY3 Denver), paced by nothing: each zone
timestep asks for the next minute's setpoint offset.

* **own**: the building's own schedule, untouched.
* **±0.1 °C**: from 15:00 the setpoint offset alternates +0.1 / −0.1 °C minute by minute; the
  kick is the meter's swing per °C of it, in the first minute (docs/integrator.md, "A loop that
  cycles detunes itself").
* **loop**, **loop + watch**: the product's :class:`~edge_agent.bms.actuation.LocalLoop`
  with the ``[actuator]`` of the point list ``campus-launch --plant energyplus`` writes
  (deploy/virtual_bms/points.py: tuned from the commissioned row), engaged at 15:00 and
  holding P_ref at the meter it engaged on, ticking every 5 s on a meter that is the previous
  minute's mean; without and with its limit-cycle watch.  Reported: the RMS of meter − P_ref
  over 15:30–16:00, and the detunes.
* **event**: the loop with its watch, P_ref moving as a DR event moves it: down by a tenth of
  the building's draw over 15:20–15:25, then a wiggle of ±1.5 kW/min that turns every 2 min
  (what a follower's consensus ramp does on the campus); the feedforward passed on at once, and
  through its lag (the point list's default ``feedforward_time``).

Wall time: 6 days per prototype, about 20 s each, two at a time: about 3 min for three.
"""

from __future__ import annotations

import argparse
import datetime as dt
import logging
import math
import multiprocessing
import sys
import tempfile
import time
import tomllib
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from deploy.energyplus.campus_plant import ENERGYPLUS_CAMPUS, PLANT
from deploy.energyplus.model_file import RunDays
from deploy.energyplus.runner import NO_COMMAND, Command, RunConfig, Sample, run_offline
from deploy.virtual_bms.points import BmsEndpoints, render_point_list
from edge_agent.bms.actuation import LocalLoop
from edge_agent.bms.oscillation import OscillationWatch
from edge_agent.bms.points import Actuator, parse_points
from edge_agent.config.campus import BuildingConfig, load_campus

COMMISSIONED = ENERGYPLUS_CAMPUS.with_name("campus-energyplus-commissioned.toml")
DAY = dt.date(2026, 7, 15)
START_S = dt.datetime(2026, 7, 15, 21, 0, tzinfo=dt.UTC).timestamp()  # 15:00 MDT
WATCHED_S = (START_S + 1800.0, START_S + 3600.0)  # 15:30–16:00: after the loop's start-up
DITHER_C = 0.1
TICK_S = 5.0
MINUTE_S = 60.0
STRATEGIES = ("own", "dither", "loop", "loop + watch", "event, at once", "event, lagged")
SHED_AT_S = START_S + 1200.0  # 15:20
SHED_SHARE = 0.1  # of the building's draw, over 5 min
WIGGLE_KW_PER_S = 1.5 / 60.0
WIGGLE_TURN_S = 120.0


def event_ramp(t: float, shed_kw: float) -> float:
    """dP_ref/dt of the "event" strategies at ``t`` [kW/s]."""
    if t < SHED_AT_S:
        return 0.0
    if t < SHED_AT_S + 300.0:
        return -shed_kw / 300.0
    return WIGGLE_KW_PER_S if int((t - SHED_AT_S) // WIGGLE_TURN_S) % 2 else -WIGGLE_KW_PER_S


def actuator_for(building: BuildingConfig) -> Actuator:
    """The ``[actuator]`` of the point list ``campus-launch --plant energyplus`` writes for it
    (its endpoints do not matter here)."""
    endpoints = BmsEndpoints(bacnet_port=47808, device_instance=3000, agent_bacnet_port=47809,
                             modbus_port=502)
    text = render_point_list(building, endpoints, 10.0, outdoor_air=True, energyplus=True)
    return parse_points(tomllib.loads(text), f"{building.id}'s point list").actuator


def run_strategy(model: str, building: BuildingConfig, strategy: str
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, float]:
    """(time_s, facility kW) of the day, P_ref at each sample (NaN: no loop), detunes, wall
    s."""
    actuator = actuator_for(building)
    if strategy == "event, at once":
        actuator = actuator.model_copy(update={"feedforward_time": 1e-9})
    loop = LocalLoop(actuator, building.max_power_kw, 1.0)
    if strategy == "loop":
        loop.watch = OscillationWatch(math.inf)
    samples: list[Sample] = []
    references: list[tuple[float, float]] = []  # (the minute's end, P_ref then)
    shed_kw = 0.0

    def command(t: float) -> Command:
        if t < START_S or strategy == "own":
            return NO_COMMAND
        if strategy == "dither":
            return Command.offset(DITHER_C if int((t - START_S) // MINUTE_S) % 2 else -DITHER_C)
        nonlocal shed_kw
        meter = samples[-1].facility_power_kw
        if not loop.engaged:
            loop.engage(meter)
            shed_kw = SHED_SHARE * meter
        output = 0.0
        for k in range(int(MINUTE_S / TICK_S)):
            ramp = event_ramp(t + k * TICK_S, shed_kw) if strategy.startswith("event") else 0.0
            output = loop.update(meter, ramp, TICK_S)
        held = loop.reference.value_kw
        references.append((t + MINUTE_S, math.nan if held is None else held))
        return Command.offset(output)

    config = RunConfig(model, "denver", RunDays(DAY, 1))
    logging.disable(logging.WARNING)  # the detunes are counted, not logged
    with tempfile.TemporaryDirectory(prefix=f"local-loop-{model}-") as run_dir:
        wall = run_offline(config, Path(run_dir), samples.append, command)
    time_s = np.array([s.time_s for s in samples])
    held = np.full(len(time_s), math.nan) if not references else np.interp(
        time_s, [r[0] for r in references], [r[1] for r in references])
    return (time_s, np.array([s.facility_power_kw for s in samples]), held,
            loop.watch.detunes, wall)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", nargs="+", default=["office_medium", "hotel_large",
                                                        "retail_standalone"],
                        choices=sorted(set(PLANT.values())))
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    campus = load_campus(COMMISSIONED)
    building_of = {m: next(b for b in campus.buildings if PLANT[b.id] == m) for m in args.models}
    started = time.monotonic()
    results = {}
    context = multiprocessing.get_context("spawn")  # one EnergyPlus per fresh process
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=context) as pool:
        futures = {(m, s): pool.submit(run_strategy, m, building_of[m], s)
                   for m in args.models for s in STRATEGIES}
        for key, future in futures.items():
            results[key] = future.result()
            print(f"  {key[0]} {key[1]}: {results[key][4]:.0f} s "
                  f"({time.monotonic() - started:.0f} s in all)", file=sys.stderr, flush=True)
    print("| prototype | meter, own kW | ±0.1 °C: meter kW | kick, first minute kW/°C | "
          "the launcher's kick kW/°C | loop: RMS of meter − P_ref kW | loop + watch kW "
          "(detunes) | event, feedforward at once kW | event, feedforward lagged kW |")
    print("|---|---|---|---|---|---|---|---|---|")
    for m in args.models:
        t, own, _, _, _ = results[(m, "own")]
        watched = (t >= WATCHED_S[0]) & (t < WATCHED_S[1])
        low, high = np.percentile(results[(m, "dither")][1][watched], [10, 90])
        gain = actuator_for(building_of[m]).gain
        assert gain is not None
        cells = []
        for s in STRATEGIES[2:]:
            _, power, reference, detunes, _ = results[(m, s)]
            rms = float(np.sqrt(np.mean((power[watched] - reference[watched]) ** 2)))
            cells.append(f"{rms:.1f}" + ("" if s == "loop" else f" ({detunes})"))
        print(f"| {m} | {np.mean(own[watched]):.0f} | {low:.0f} ↔ {high:.0f} | "
              f"{(high - low) / (2 * DITHER_C):.0f} | {0.25 / gain:.0f} | {' | '.join(cells)} |")
    print(f"\n{time.monotonic() - started:.0f} s wall")


if __name__ == "__main__":
    main()
