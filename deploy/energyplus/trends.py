"""The BMS trend log of an EnergyPlus prototype, run offline: one row per simulated minute.

    python -m deploy.energyplus.trends --model office_medium --weather denver \\
        --start 2026-07-13 --days 3 --bump 2026-07-15T14:00/30min/+1 --out trends.csv

Columns (a stable format, docs/energyplus.md "The trend log"): ``time_utc`` (ISO 8601 with
``Z``, the start of the minute), ``zone_temperature_c`` and ``cooling_setpoint_c`` (the
effective one: a bump's, else the building's own schedule; both floor-area-weighted means of
the conditioned zones), ``facility_power_kw`` (mean over the minute before ``time_utc``),
``outdoor_air_c``.  A bump ``LOCAL_START/DURATION/OFFSET`` raises (or lowers) every conditioned
zone's own cooling setpoint by OFFSET K from LOCAL_START (campus local time) for DURATION.
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import re
import sys
import tempfile
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from deploy.energyplus import catalogue
from deploy.energyplus.model_file import RunDays
from deploy.energyplus.runner import (
    NO_COMMAND,
    Command,
    EnergyPlusError,
    RunConfig,
    Sample,
    run_offline,
)
from edge_agent.cli.args import add_version_argument

COLUMNS = ("time_utc", "zone_temperature_c", "cooling_setpoint_c", "facility_power_kw",
           "outdoor_air_c")
_DURATION = re.compile(r"^(\d+(?:\.\d+)?)\s*(s|min|h)$")
_UNIT_S = {"s": 1.0, "min": 60.0, "h": 3600.0}


@dataclass(frozen=True)
class Bump:
    """A setpoint offset [K] on every zone's own schedule over [start_s, end_s) (UTC s)."""

    start_s: float
    end_s: float
    offset_k: float

    @classmethod
    def parse(cls, text: str, time_zone: str) -> Bump:
        """``2026-07-15T14:00/30min/+1``: local start, duration (s, min, h), offset K."""
        parts = text.split("/")
        if len(parts) != 3:
            raise ValueError(f"--bump {text!r}: expected LOCAL_START/DURATION/OFFSET, "
                             "e.g. 2026-07-15T14:00/30min/+1")
        try:
            start = dt.datetime.fromisoformat(parts[0])
        except ValueError:
            raise ValueError(f"--bump {text!r}: {parts[0]!r} is no local date and time "
                             "(YYYY-MM-DDTHH:MM)") from None
        if start.tzinfo is None:
            start = start.replace(tzinfo=ZoneInfo(time_zone))
        duration = _DURATION.match(parts[1].strip())
        if duration is None or float(duration[1]) <= 0:
            raise ValueError(f"--bump {text!r}: duration {parts[1]!r} is not like 30min, 1h, "
                             "90s")
        try:
            offset = float(parts[2])
        except ValueError:
            raise ValueError(f"--bump {text!r}: offset {parts[2]!r} is not a number of K"
                             ) from None
        if not -5.0 <= offset <= 5.0:
            raise ValueError(f"--bump {text!r}: offset {offset:g} K is outside -5…+5 K")
        begin = start.timestamp()
        return cls(begin, begin + float(duration[1]) * _UNIT_S[duration[2]], offset)


def command_at(bumps: Sequence[Bump], t: float) -> Command:
    """The sum of the bumps in force at ``t``; none outside every bump."""
    active = [b.offset_k for b in bumps if b.start_s <= t < b.end_s]
    return Command.offset(sum(active)) if active else NO_COMMAND


def iso_utc(t: float) -> str:
    return dt.datetime.fromtimestamp(round(t), dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def row(sample: Sample) -> list[str]:
    return [iso_utc(sample.time_s), f"{sample.zone_temperature_c:.3f}",
            f"{sample.cooling_setpoint_c:.3f}", f"{sample.facility_power_kw:.3f}",
            f"{sample.outdoor_air_c:.2f}"]


def write_csv(samples: Iterable[Sample], out: TextIO) -> int:
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(COLUMNS)
    n = 0
    for sample in samples:
        writer.writerow(row(sample))
        n += 1
    return n


class Progress:
    """A line on stderr per simulated day."""

    def __init__(self, days: int, time_zone: str) -> None:
        self.days, self.zone = days, ZoneInfo(time_zone)
        self.started = time.monotonic()
        self.day: dt.date | None = None
        self.done = 0

    def __call__(self, sample: Sample) -> None:
        day = dt.datetime.fromtimestamp(sample.time_s, self.zone).date()
        if self.day is not None and day != self.day:
            self.done += 1
            print(f"trends: {self.day} simulated ({self.done}/{self.days} days, "
                  f"{time.monotonic() - self.started:.1f} s)", file=sys.stderr, flush=True)
        self.day = day


def simulate(config: RunConfig, bumps: Sequence[Bump], run_dir: Path,
             progress: Progress | None = None) -> tuple[list[Sample], float]:
    samples: list[Sample] = []

    def keep(sample: Sample) -> None:
        samples.append(sample)
        if progress is not None:
            progress(sample)

    wall = run_offline(config, run_dir, keep, lambda t: command_at(bumps, t))
    return samples, wall


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m deploy.energyplus.trends", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    add_version_argument(p)
    p.add_argument("--model", default="office_medium", choices=sorted(catalogue.PROTOTYPES),
                   help="prototype (default office_medium)")
    p.add_argument("--weather", default="denver", choices=sorted(catalogue.WEATHER),
                   help="TMY3 weather site (default denver)")
    p.add_argument("--start", type=dt.date.fromisoformat, default=dt.date(2026, 7, 15),
                   metavar="YYYY-MM-DD", help="first local day (default 2026-07-15)")
    p.add_argument("--days", type=int, default=1, help="days to simulate (default 1)")
    p.add_argument("--bump", action="append", default=[], metavar="START/DURATION/OFFSET",
                   help="a setpoint offset on every zone, e.g. 2026-07-15T14:00/30min/+1 "
                        "(local time; repeatable)")
    p.add_argument("--time-zone", metavar="IANA",
                   help="campus time zone (default: the weather site's)")
    p.add_argument("--out", type=Path, default=Path("trends.csv"), metavar="FILE",
                   help="the trend log (default trends.csv; '-' for stdout)")
    p.add_argument("--run-dir", type=Path, metavar="DIR",
                   help="EnergyPlus's files (default: a temporary directory, kept on error)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        config = RunConfig(args.model, args.weather, RunDays(args.start, args.days),
                           args.time_zone)
        ZoneInfo(config.zone)
        bumps = [Bump.parse(b, config.zone) for b in args.bump]
    except (ValueError, ZoneInfoNotFoundError, catalogue.CatalogueError) as exc:
        print(f"trends: {exc}", file=sys.stderr)
        return 2
    run_dir = args.run_dir or Path(tempfile.mkdtemp(prefix=f"eplus-{args.model}-"))
    print(f"trends: {args.model} in {args.weather}, {args.days} day(s) from {args.start} "
          f"({config.zone}), {len(bumps)} bump(s); EnergyPlus in {run_dir}",
          file=sys.stderr, flush=True)
    try:
        samples, wall = simulate(config, bumps, run_dir, Progress(args.days, config.zone))
    except (EnergyPlusError, catalogue.CatalogueError, OSError) as exc:
        print(f"trends: {exc}", file=sys.stderr)
        return 1
    if args.out == Path("-"):
        n = write_csv(samples, sys.stdout)
    else:
        with args.out.open("w", newline="") as out:
            n = write_csv(samples, out)
    peak = max(s.facility_power_kw for s in samples)
    print(f"trends: {n} rows to {args.out}; peak {peak:.1f} kW; {wall:.1f} s wall "
          f"({wall / args.days:.1f} s per simulated day)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
