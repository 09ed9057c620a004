"""EnergyPlus prototypes on one hot day: floor area, design cooling, peak power, wall time.

    PYTHONPATH=$PWD python tests/benchmarks/bench_energyplus.py [--date 2026-07-15] \\
        [--weather denver] [--days 1] [MODEL ...]

One free-running run per prototype (default: the six of deploy/energyplus/
campus-energyplus.toml), one after another; prints a table and the campus's coincident peak.
A run's wall time includes EnergyPlus's sizing and warm-up, a fixed cost per run; the per-day
cost is (wall of a --days N run − wall of a 1-day run) / (N − 1).
"""

from __future__ import annotations

import argparse
import datetime as dt
import tempfile
from pathlib import Path

import numpy as np

from deploy.energyplus.model_file import RunDays
from deploy.energyplus.runner import PrototypeRun, RunConfig, Sample
from deploy.energyplus.sizing import design_cooling_kw

CAMPUS = ["office_medium", "hotel_large", "school_primary", "retail_standalone",
          "retail_stripmall"]  # E0 and E2 are both office_medium


COP = 3.0  # placeholder: the prototypes' DX coils are rated about 3-3.5
RC_HOURS = 3.0  # placeholder thermal time constant R*C of eq. (1)
TCLS = 10


def estimated_row(model: str, samples: list[Sample], local: list[dt.datetime],
                  design_kw: float | None) -> str:
    """A campus-file row for ``model``, *estimated* (to be replaced by commissioning): the own
    occupied setpoint (median 10-17 h), rated power covering the design cooling at COP and
    1.3x the day's peak, R such that eq. (1)'s baseline at the day's hottest hour equals the
    day's peak facility power, C from RC_HOURS, the ramp 10 % of the rated power per minute."""
    day = [s for s, t in zip(samples, local, strict=True) if 10 <= t.hour < 17]
    setpoint = float(np.median([s.own_setpoint_c for s in day]))
    peak = max(s.facility_power_kw for s in samples)
    hottest = max(s.outdoor_air_c for s in samples)
    rated = max((design_kw or 0.0) / COP, 1.3 * peak) / TCLS
    resistance = TCLS * (hottest - setpoint) / (COP * peak)
    return (f'[[buildings]]\nid = "?"\ndescription = "{model} (EnergyPlus prototype; '
            f'estimated)"\ncop = {COP}\ncomfort_tolerance = "2 degC"\n'
            f'setpoint = "{setpoint:.1f} degC"\n'
            f'thermal_resistance = "{resistance:.3f} degC/kW"\n'
            f'thermal_capacitance = "{RC_HOURS / resistance:.2f} kWh/degC"\n'
            f'tcl_count = {TCLS}\nrated_power_per_tcl = "{rated:.1f} kW"\n'
            f'ramp_limit = "{0.1 * TCLS * rated:.1f} kW/min"\n')


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("models", nargs="*", default=CAMPUS)
    p.add_argument("--date", type=dt.date.fromisoformat, default=dt.date(2026, 7, 15))
    p.add_argument("--weather", default="denver")
    p.add_argument("--days", type=int, default=1)
    p.add_argument("--campus-rows", action="store_true",
                   help="also print each prototype's estimated campus-file row (TOML) and the "
                        "day's hourly outdoor air, as deploy/energyplus/campus-energyplus.toml "
                        "was made")
    args = p.parse_args()
    print(f"{args.weather}, {args.days} day(s) from {args.date}")
    print(f"{'model':<18} {'zones':>5} {'area m2':>9} {'design kW':>9} {'peak kW':>8} "
          f"{'at (local)':>10} {'mean kW':>8} {'occ. zone C':>11} {'wall s':>7}")
    total: np.ndarray | None = None
    rows: list[str] = []
    outdoor: list[tuple[dt.datetime, float]] = []
    import time
    from zoneinfo import ZoneInfo
    for model in args.models:
        samples: list[Sample] = []
        config = RunConfig(model, args.weather, RunDays(args.date, args.days))
        run_dir = Path(tempfile.mkdtemp(prefix=f"bench-eplus-{model}-"))
        run = PrototypeRun(config, run_dir, samples.append)
        started = time.monotonic()
        run.start()
        run.join()
        wall = time.monotonic() - started
        power = np.array([s.facility_power_kw for s in samples])
        peak = int(np.argmax(power))
        zone = ZoneInfo(config.zone)
        local = [dt.datetime.fromtimestamp(s.time_s, zone) for s in samples]
        occupied = [s.zone_temperature_c for s, t in zip(samples, local, strict=True)
                    if 9 <= t.hour < 17]
        design = design_cooling_kw(run_dir / "eplusout.eio")
        print(f"{model:<18} {len(run.zone_names):>5} {sum(run.floor_areas_m2):>9.0f} "
              f"{design if design is not None else float('nan'):>9.0f} {power[peak]:>8.1f} "
              f"{local[peak]:%H:%M} {power.mean():>8.1f} {np.mean(occupied):>11.2f} "
              f"{wall:>7.1f}", flush=True)
        total = power if total is None else total + power
        if args.campus_rows:
            rows.append(estimated_row(model, samples, local, design))
            print(rows[-1], flush=True)
            outdoor = [(t, s.outdoor_air_c) for s, t in zip(samples, local, strict=True)
                       if t.minute == 0]
    assert total is not None
    if args.campus_rows:
        print("profile = [")
        for t, c in outdoor:
            print(f'    {{ time = "{t:%H:%M}", temperature = "{c:.1f} degC" }},')
        print("]")
    print(f"campus coincident peak {total.max():.0f} kW, daily mean {total.mean():.0f} kW")


if __name__ == "__main__":
    main()
