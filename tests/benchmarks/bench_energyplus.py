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

CAMPUS = ["office_large", "hospital", "school_secondary", "hotel_large", "office_medium",
          "retail_standalone"]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("models", nargs="*", default=CAMPUS)
    p.add_argument("--date", type=dt.date.fromisoformat, default=dt.date(2026, 7, 15))
    p.add_argument("--weather", default="denver")
    p.add_argument("--days", type=int, default=1)
    args = p.parse_args()
    print(f"{args.weather}, {args.days} day(s) from {args.date}")
    print(f"{'model':<18} {'zones':>5} {'area m2':>9} {'design kW':>9} {'peak kW':>8} "
          f"{'at (local)':>10} {'mean kW':>8} {'occ. zone C':>11} {'wall s':>7}")
    total: np.ndarray | None = None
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
    assert total is not None
    print(f"campus coincident peak {total.max():.0f} kW, daily mean {total.mean():.0f} kW")


if __name__ == "__main__":
    main()
