"""Commission the EnergyPlus campus: every building's campus-file row from its trend log.

    python -m deploy.energyplus.commission_campus --out campus-commissioned.toml
    python -m deploy.energyplus.commission_campus --start 2026-06-30 --days 15 --jobs 2 \\
        --work runs/commissioning --out deploy/energyplus/campus-energyplus.toml

What an integrator does on a real campus, with EnergyPlus standing in for the buildings: each
prototype of the campus (``campus_plant.PLANT``) is run offline over ``--days`` days from
``--start`` with a bump test on every day (setpoint +1 °C for 30 min from ``--bump-at``), as
its BMS would log it (``python -m deploy.energyplus.trends``); then ``leader-console
commission`` fits each building's row from its log (the last day held out and reported) and
writes it into the campus file, one building after another.  The agents' campus file then comes
only from the buildings' trends: nothing of EnergyPlus's own model is read.  The default days
are the fortnight before the launcher's event day (Wednesday 2026-07-15), Tuesday 30 June to
Tuesday 14 July: days as hot as the event's among them, and cooler ones, so that the base
load's outdoor-air slope of each hour is fitted, not extrapolated (docs/commissioning.md, "The
base load").

Progress goes to stderr; each building's fit report is kept in ``--work``.  Exit status 0, 1 if
a run or a fit failed (its log named), 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import datetime as dt
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from deploy.energyplus.campus_plant import ENERGYPLUS_CAMPUS, prototypes_of
from edge_agent import __version__
from edge_agent.config.campus import ConfigError, load_campus

PY = sys.executable
HEADER = """\
# The EnergyPlus campus of `campus-launch --plant energyplus`: what the AGENTS believe about six
# ASHRAE 90.1-2019 prototype buildings on TMY3 Denver weather (deploy/energyplus/campus_plant.py
# says which prototype each id is; docs/energyplus.md, "The campus").
#
# COMMISSIONED: every building row was fitted by `leader-console commission` from the building's
# BMS trend log alone ({days} day(s) from {start}, a +1 degC bump test of 30 min at {bump_at} each
# day, the last day held out), written by `python -m deploy.energyplus.commission_campus`
# (campus-dr {version}).  Each row says what was fitted and from which data.
"""


class CommissionError(RuntimeError):
    """A trend run or a fit that failed; the message names its log."""


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m deploy.energyplus.commission_campus",
                                description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--campus", type=Path, default=ENERGYPLUS_CAMPUS, metavar="FILE",
                   help="the campus file whose rows are replaced (default: the launcher's)")
    p.add_argument("--out", type=Path, required=True, metavar="FILE",
                   help="the commissioned campus file")
    p.add_argument("--weather", default="denver", help="TMY3 weather site (default denver)")
    p.add_argument("--start", type=dt.date.fromisoformat, default=dt.date(2026, 6, 30),
                   metavar="YYYY-MM-DD", help="first logged local day (default 2026-06-30)")
    p.add_argument("--days", type=int, default=15, help="logged days, ≥ 2 (default 15)")
    p.add_argument("--bump-at", default="14:00", metavar="HH:MM",
                   help="local start of each day's bump test (default 14:00)")
    p.add_argument("--tolerance", default="2 degC",
                   help="comfort tolerance of every row (default '2 degC')")
    p.add_argument("--jobs", type=int, default=2, help="EnergyPlus runs at once (default 2)")
    p.add_argument("--work", type=Path, metavar="DIR",
                   help="trend logs, EnergyPlus files and fit reports (default: a temporary "
                        "directory)")
    return p


BUMP_C = 1.0  # each day's bump test: every zone's cooling setpoint +1 °C for 30 min


def bumps(start: dt.date, days: int, at: str) -> list[str]:
    return [f"{start + dt.timedelta(days=d)}T{at}/30min/+{BUMP_C:g}" for d in range(days)]


def trend_log(model: str, args: argparse.Namespace, work: Path) -> Path:
    """Run ``model`` offline and write its trend log; CommissionError names the log."""
    out, log = work / f"{model}.csv", work / f"{model}.trends.log"
    command = [PY, "-m", "deploy.energyplus.trends", "--model", model, "--weather",
               args.weather, "--start", args.start.isoformat(), "--days", str(args.days),
               "--out", str(out), "--run-dir", str(work / f"eplus-{model}")]
    for bump in bumps(args.start, args.days, args.bump_at):
        command += ["--bump", bump]
    started = time.monotonic()
    with log.open("w") as handle:
        code = subprocess.run(command, stdout=handle, stderr=subprocess.STDOUT).returncode
    if code != 0:
        raise CommissionError(f"the trend run of {model} failed (exit {code}): see {log}")
    print(f"commission-campus: {model}: {args.days} day(s) logged in "
          f"{time.monotonic() - started:.0f} s", file=sys.stderr, flush=True)
    return out


def fit(building: str, trends: Path, campus: Path, out: Path, tolerance: str,
        work: Path) -> None:
    """``leader-console commission`` of ``building``: ``campus`` with its row fitted to
    ``out``; the report in ``work``."""
    report = work / f"{building}.commission.log"
    command = [PY, "-m", "leader_console.cli", "commission", building, "--trends",
               str(trends), "--campus", str(campus), "--campus-out", str(out),
               "--out", str(work / f"{building}.toml"), "--tolerance", tolerance,
               "--bump-size", f"{BUMP_C:g} degC"]
    with report.open("w") as handle:
        code = subprocess.run(command, stdout=handle, stderr=subprocess.STDOUT).returncode
    if code != 0:
        raise CommissionError(f"commissioning {building} failed (exit {code}): see {report}")
    print(f"commission-campus: {building} fitted ({report})", file=sys.stderr, flush=True)


DESCRIPTION = ('description = "six EnergyPlus prototypes in Denver, rows commissioned from '
               'their trend logs"\n')


def with_header(text: str, header: str) -> str:
    """``text`` with its leading comment block replaced by ``header`` and its campus
    description saying that the rows are commissioned."""
    lines = text.splitlines(keepends=True)
    body = 0
    while body < len(lines) and lines[body].startswith("#"):
        body += 1
    lines = [DESCRIPTION if line.startswith("description = ") and "rows estimated" in line
             else line for line in lines[body:]]
    return header + "".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.days < 2:
        print("commission-campus: --days must be at least 2 (one to fit, one held out)",
              file=sys.stderr)
        return 2
    try:
        campus = load_campus(args.campus)
        models = prototypes_of(campus)
    except (ConfigError, ValueError) as exc:  # the campus file's, and PlantError
        print(f"commission-campus: {exc}", file=sys.stderr)
        return 2
    work = args.work or Path(tempfile.mkdtemp(prefix="commission-campus-"))
    work.mkdir(parents=True, exist_ok=True)
    print(f"commission-campus: {len(campus.ids)} buildings, {len(set(models.values()))} "
          f"prototypes, {args.days} day(s) from {args.start}; files in {work}",
          file=sys.stderr, flush=True)
    try:
        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            logs = dict(zip(sorted(set(models.values())), pool.map(
                lambda m: trend_log(m, args, work), sorted(set(models.values()))), strict=True))
        current = args.campus
        for building in campus.ids:
            staged = work / f"campus-after-{building}.toml"
            fit(building, logs[models[building]], current, staged, args.tolerance, work)
            current = staged
    except CommissionError as exc:
        print(f"commission-campus: {exc}", file=sys.stderr)
        return 1
    header = HEADER.format(days=args.days, start=args.start, bump_at=args.bump_at,
                           version=__version__)
    args.out.write_text(with_header(current.read_text(), header))
    load_campus(args.out)  # it loads, as every row did on its own
    print(f"commission-campus: wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
