"""Try docs/deploy.md as a new user would: a secure campus on several "hosts" (root only).

    sudo .venv/bin/python deploy/try_multihost.py                  # Scenario A at 50x, ~3 min
    sudo .venv/bin/python deploy/try_multihost.py --time-scale 20 --keep runs/multihost
    sudo .venv/bin/python deploy/try_multihost.py --real-time      # the units' own commands, ~2 min

Every host is a network namespace on one LAN (deploy/netns_lab.py): two meshed routers
(``router-1``, ``router-2``), three agent hosts with two buildings each, and an operations host
with the campus meter, the console and one Rerun viewer (gRPC + web, on the LAN address).  It
follows the guide's steps: certificates for the campus (make_certs.py --router ×2), routers with
mTLS + access control, agents with their own certificates and ``--plant-state``, every agent
streaming to the one viewer, the meter, and ``leader-console start --scenario A`` from the
operations host.  It checks that a plain tcp endpoint off the host is refused, and at the end
that the campus delivered Scenario A within 2 % of the commitment (RMS), and that each agent
host's dashboards reached the viewer.  Exit 0 when every check passes.  Every process is
stopped by its PID, every namespace deleted.

``--real-time`` runs what the systemd units run instead: routers, agents and the meter with
exactly their unit's ExecStart= (deploy/units.py: no clock argument, no epoch, no record),
started one by one in random order a second or so apart, as systemd on several hosts would.
It checks that ``leader-console status --check`` finds no problem once all are up, that a
50 kW commitment starting 25 s later (30 s ramp, 75 s plateau) is delivered within 5 % (the campus
reduction of ``status --json`` against the commitment, sampled over the plateau), and that the
meter's history (its unit's ``--history``, in the unit's state directory) has every 1-min
interval complete from the first whole minute after all were up: every building's reading of
every tick was there, so the independently started processes agreed on the ticks.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

from deploy.netns_lab import LabError, NetnsLab
from deploy.units import exec_start
from edge_agent.cli.args import add_version_argument
from edge_agent.cli.lifecycle import stop_by_pid
from edge_agent.clock.calendar import CampusCalendar
from edge_agent.config.campus import DEFAULT_CAMPUS, load_campus
from edge_agent.core.schedule import SCENARIOS, CommitmentSchedule
from edge_agent.meter.history import INTERVAL_S, MeterHistory
from leader_console.simulation.recording import rerun_executable
from leader_console.simulation.records import assemble

PY = sys.executable
LEAD_S, TAIL_S = 900.0, 1800.0
AGENT_HOSTS = ("host-a", "host-b", "host-c")
HOSTS = ["router-1", "router-2", *AGENT_HOSTS, "ops"]
VIEWER_PORT, WEB_PORT = 9876, 9090


class Children:
    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.list: list[tuple[str, subprocess.Popen[bytes]]] = []

    def start(self, name: str, command: list[str], stdout_pipe: bool = False,
              env: dict[str, str] | None = None) -> subprocess.Popen[bytes]:
        log = (self.log_dir / f"{name}.log").open("wb")
        process = subprocess.Popen(command, stdout=subprocess.PIPE if stdout_pipe else log,
                                   stderr=log, stdin=subprocess.DEVNULL, env=env)
        self.list.append((name, process))
        return process

    def log(self, name: str) -> str:
        return (self.log_dir / f"{name}.log").read_text(errors="replace")


def step(text: str) -> None:
    print(f"\n== {text}", flush=True)


def show(command: list[str]) -> None:
    print("$ " + " ".join(command), flush=True)


def place(campus_ids: list[str]) -> dict[str, str]:
    """Buildings spread over the agent hosts, two by two (B0 B1 on host-a, …)."""
    return {b: AGENT_HOSTS[(i // 2) % len(AGENT_HOSTS)] for i, b in enumerate(campus_ids)}


def make_certificates(lab: NetnsLab, tls: Path, campus: Path) -> None:
    command = [PY, "-m", "deploy.secure.make_certs", "--out", str(tls), "--campus",
               str(campus), "--router", lab.address("router-1"),
               "--router", lab.address("router-2")]
    show(command)
    subprocess.run(command, check=True)


def check_plain_refused(lab: NetnsLab, campus: Path) -> bool:
    step("2. secure by default: a plain tcp endpoint off the host is refused")
    command = [*lab.prefix("host-a"), PY, "-m", "edge_agent.cli.agent", "--campus", str(campus),
               "--building", "B1", "--connect", f"tcp/{lab.address('router-1')}:7447"]
    show(command[4:])
    result = subprocess.run(command, capture_output=True, text=True, timeout=60, check=False)
    lines = result.stderr.strip().splitlines()
    print(f"exit {result.returncode}: {lines[-1] if lines else ''}")
    return result.returncode == 2 and len(lines) == 1


def start_routers(lab: NetnsLab, children: Children, tls: Path) -> None:
    for name in ("router-1", "router-2"):
        command = [PY, "-m", "edge_agent.cli.router", "--config", str(tls / f"{name}.json5")]
        show(command)
        process = children.start(name, [*lab.prefix(name), *command], stdout_pipe=True)
        assert process.stdout is not None
        if not process.stdout.readline().startswith(b"READY"):
            raise LabError(f"{name} did not start:\n{children.log(name)}")


def start_viewer(lab: NetnsLab, children: Children) -> str:
    ops = lab.address("ops")
    command = [rerun_executable(), "--bind", ops, "--port", str(VIEWER_PORT), "--serve-web",
               "--web-viewer-port", str(WEB_PORT), "--memory-limit", "10%"]
    show(command)
    children.start("viewer", [*lab.prefix("ops"), *command])
    time.sleep(2.0)
    print(f"web viewer: http://{ops}:{WEB_PORT} (inside the lab's namespaces)")
    return f"rerun+http://{ops}:{VIEWER_PORT}/proxy"


def dashboards_sent(log: str) -> int:
    found = re.findall(r"dashboard: (\d+) snapshots sent", log)
    return int(found[-1]) if found else 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m deploy.try_multihost", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_version_argument(parser)
    parser.add_argument("--campus", type=Path, default=DEFAULT_CAMPUS)
    parser.add_argument("--time-scale", type=float, default=50.0, metavar="K")
    parser.add_argument("--keep", type=Path, metavar="DIR",
                        help="keep certificates, records and logs here (default: a temp dir)")
    parser.add_argument("--no-viewer", action="store_true", help="skip the Rerun viewer")
    parser.add_argument("--real-time", action="store_true",
                        help="run the systemd units' own commands at real time (no clock "
                             "argument), a 50 kW commitment for a minute; ~2.5 min")
    args = parser.parse_args(argv)
    work = args.keep or Path(tempfile.mkdtemp(prefix="campus-multihost-"))
    work.mkdir(parents=True, exist_ok=True)
    campus = load_campus(args.campus)
    calendar = campus.calendar
    schedule = SCENARIOS["A"].on(calendar, calendar.day_of(time.time()))
    try:
        with NetnsLab(HOSTS) as lab:
            if args.real_time:
                return run_real_time(args, lab, work, campus.ids, calendar)
            return run(args, lab, work, campus.ids, schedule, calendar)
    except LabError as exc:
        print(f"try_multihost: {exc}", file=sys.stderr)
        return 2


def run(args: argparse.Namespace, lab: NetnsLab, work: Path, ids: list[str],
        schedule: CommitmentSchedule, calendar: CampusCalendar) -> int:
    print(f"lab: {', '.join(f'{h} {lab.address(h)}' for h in HOSTS)}; files in {work}")
    tls = work / "tls"
    step("1. certificates and configurations (docs/deploy.md §2)")
    make_certificates(lab, tls, args.campus)
    children = Children(work)
    checks = {"plain tcp refused": check_plain_refused(lab, args.campus)}
    try:
        step("3. two meshed routers (§3)")
        start_routers(lab, children, tls)
        viewer = None if args.no_viewer else start_viewer(lab, children)
        step("4. agents on their hosts, the meter and the console (§4-§6)")
        start_s = schedule.start_s - LEAD_S
        duration = schedule.end_s + TAIL_S - start_s
        epoch = time.time() + 8.0
        recording = f"multihost-{time.strftime('%Y%m%dT%H%M%S')}"
        clock = ["--time-scale", repr(args.time_scale), "--epoch", repr(epoch),
                 "--start", calendar.iso(start_s), "--duration", repr(duration)]
        hosts = place(ids)
        for b in ids:
            command = [PY, "-m", "edge_agent.cli.agent", "--campus", str(args.campus),
                       "--building", b, "--config", str(tls / f"{b}.json5"),
                       "--plant-state", str(work / f"{b}.plant.json"),
                       "--record", str(work / f"{b}.jsonl"), *clock]
            if viewer is not None:
                command += ["--viewer", viewer, "--recording-id", recording]
            print(f"[{hosts[b]}] ", end="")
            show(command)
            children.start(b, [*lab.prefix(hosts[b]), *command])
        meter = [PY, "-m", "edge_agent.cli.meter", "--campus", str(args.campus),
                 "--config", str(tls / "meter.json5"), *clock]
        print("[ops] ", end="")
        show(meter)
        children.start("meter", [*lab.prefix("ops"), *meter])
        # the console starts now, while the agents warm up, and waits for the leader's first
        # state: started after the epoch, its own start-up would eat the lead at 100x
        wait_s = max(0.0, epoch - time.time()) + 30.0
        console = [PY, "-m", "leader_console.cli", "start", "--campus", str(args.campus),
                   "--scenario", "A", "--yes", "--operator", "try_multihost",
                   "--log", str(work / "decisions.jsonl"), "--wait", f"{wait_s:.0f}",
                   "--config", str(tls / "console.json5")]
        print("[ops] ", end="")
        show(console)
        result = subprocess.run([*lab.prefix("ops"), *console], timeout=120, check=False)
        checks["plan accepted"] = result.returncode == 0
        wall = duration / args.time_scale
        print(f"campus running: {calendar.format(start_s)}–"
              f"{calendar.format(start_s + duration)} in {wall:.0f} s of wall time", flush=True)
        for b in ids:
            code = dict(children.list)[b].wait(timeout=wall + 120.0)
            checks[f"{b} exit 0"] = code == 0
        step("5. results")
        record = assemble({b: work / f"{b}.jsonl" for b in ids})
        kpi = record.kpis(schedule)
        print(f"campus reduction vs commitment: RMS {kpi.rms_error_kw:.2f} kW "
              f"({kpi.rms_error_pct:.2f} % of {schedule.peak_kw:g} kW), max "
              f"{kpi.max_error_kw:.2f} kW; {int(record.stale.sum())} stale inputs in "
              f"{len(record.time)} ticks")
        checks["Scenario A within 2 %"] = kpi.rms_error_pct < 2.0
        if viewer is not None:
            for host in AGENT_HOSTS:
                sent = {b: dashboards_sent(children.log(b)) for b in ids if hosts[b] == host}
                print(f"{host}: snapshots sent to the viewer {sent}")
                checks[f"{host} streamed to the viewer"] = all(n > 0 for n in sent.values())
        summary = {"rms_error_pct": round(kpi.rms_error_pct, 3),
                   "rms_error_kw": round(kpi.rms_error_kw, 3), "checks": checks}
        print(json.dumps(summary))
    finally:
        stop_by_pid(children.list, 5.0)
    for name, ok in checks.items():
        print(f"  {'PASS' if ok else 'FAIL'}  {name}")
    return 0 if all(checks.values()) else 1


# --real-time: a short commitment soon after all are up, within the ramp-limited ceiling (60 kW
# for a 30 s ramp on the embedded campus in the afternoon: B1 binds)
REAL_TIME_KW, REAL_TIME_LEAD_S, REAL_TIME_RAMP_S, REAL_TIME_FOR_S = 50.0, 25.0, 30.0, 105.0
LAB_HOUR = 16  # local hour of the lab's campus at real time: the embedded ambient's 30 °C


def afternoon_zone(now_s: float, hour: int = LAB_HOUR) -> str:
    """A fixed-offset zone (``Etc/GMT±N``) where it is ``hour`` o'clock (± 30 min) at ``now_s``.

    At real time the campus's local hour is the wall clock's: in its own zone at night the
    embedded campus (ambient 21-25 °C) draws next to nothing, so its ceiling is 0 kW and a
    commitment is refused (seen in CI at 21:41 Pacific).  The lab's copy of the campus file
    runs where it is afternoon now instead.
    """
    offset = round(hour - (now_s % 86_400.0) / 3_600.0)
    offset = (offset + 12) % 24 - 12  # −12 … +11 h
    return "Etc/GMT" if offset == 0 else f"Etc/GMT{-offset:+d}"  # POSIX sign: GMT-2 is UTC+2


def with_time_zone(campus_toml: str, zone: str) -> str:
    """The campus file's text with its top-level ``time_zone`` set to ``zone``."""
    lines = campus_toml.splitlines()
    first_table = next((i for i, line in enumerate(lines) if line.lstrip().startswith("[")),
                       len(lines))
    entry = f"time_zone = {json.dumps(zone)}"
    for i, line in enumerate(lines[:first_table]):
        if line.split("=")[0].strip() == "time_zone":
            lines[i] = entry
            break
    else:
        lines.insert(first_table, entry)
    return "\n".join(lines) + "\n"


def run_real_time(args: argparse.Namespace, lab: NetnsLab, work: Path, ids: list[str],
                  calendar: CampusCalendar) -> int:
    """The units' own commands at real time (module docstring); exit 0 if every check passes."""
    print(f"lab: {', '.join(f'{h} {lab.address(h)}' for h in HOSTS)}; files in {work}")
    etc, venv = work / "etc", Path(sys.executable).parent.parent
    tls = etc / "tls"
    step("1. certificates and /etc/campus-dr (docs/deploy.md §2)")
    etc.mkdir(parents=True, exist_ok=True)
    zone = afternoon_zone(time.time())
    (etc / "campus.toml").write_text(with_time_zone(args.campus.read_text(), zone))
    calendar = CampusCalendar(zone)
    print(f"the lab's campus runs in {zone}, where it is {calendar.format(time.time())} now: "
          "a cooling load to shed whatever the hour this runs at")
    make_certificates(lab, tls, args.campus)
    site = {"CAMPUS": str(etc / "campus.toml"), "MODE": "meter-campus"}

    def unit(name: str, host: str, instance: str = "") -> tuple[list[str], dict[str, str]]:
        """The unit's command on ``host``, and its environment (the host's own /var/lib)."""
        state_root = work / "var-lib" / host
        (state_root / "campus-dr").mkdir(parents=True, exist_ok=True)
        argv = exec_start(name, instance=instance, environment=site, venv=venv,
                          etc_dir=etc, state_root=state_root)
        return argv, {**os.environ, "CAMPUS_DR_STATE": str(state_root / "campus-dr")}

    children = Children(work)
    checks = {"plain tcp refused": check_plain_refused(lab, args.campus)}
    try:
        step("3. the routers' units (§3)")
        for name in ("router-1", "router-2"):
            argv, env = unit("campus-dr-router@.service", name, name)
            show(argv)
            process = children.start(name, [*lab.prefix(name), *argv], stdout_pipe=True,
                                     env=env)
            assert process.stdout is not None
            if not process.stdout.readline().startswith(b"READY"):
                raise LabError(f"{name} did not start:\n{children.log(name)}")
        step("4. the agents' and the meter's units, one by one in random order (§4, §5)")
        hosts = place(ids)
        order = [*ids, "meter"]
        random.shuffle(order)
        for name in order:
            host = "ops" if name == "meter" else hosts[name]
            argv, env = (unit("campus-dr-meter.service", host) if name == "meter"
                         else unit("edge-agent@.service", host, name))
            print(f"[{host}] ", end="")
            show(argv)
            children.start(name, [*lab.prefix(host), *argv], env=env)
            time.sleep(random.uniform(0.5, 2.0))
        console_env = unit("campus-dr-meter.service", "ops")[1]
        console = [PY, "-m", "leader_console.cli"]
        zenoh = ["--campus", site["CAMPUS"], "--config", str(tls / "console.json5")]
        step("5. leader-console status --check until every building is up (§10)")
        up = _wait_all_up(lab, [*console, "status", "--check", *zenoh], console_env)
        checks["status --check finds no problem"] = up is not None
        if up is None:
            return _report(checks)
        start = time.time() + REAL_TIME_LEAD_S
        step(f"6. a {REAL_TIME_KW:g} kW commitment from {calendar.format(start)}")
        commit = [*console, "start", *zenoh, "--reduce", f"{REAL_TIME_KW:g}kW",
                  "--start", calendar.iso(start), "--ramp", f"{REAL_TIME_RAMP_S:g}s",
                  "--for", f"{REAL_TIME_FOR_S:g}s", "--yes", "--operator", "try_multihost",
                  "--log", str(work / "decisions.jsonl"), "--wait", "20"]
        show(commit)
        result = subprocess.run([*lab.prefix("ops"), *commit], env=console_env, timeout=120,
                                check=False)
        checks["plan accepted"] = result.returncode == 0
        reductions = _sample_reduction(lab, [*console, "status", "--json", *zenoh],
                                       console_env, start)
        print(f"campus reduction over the plateau: "
              f"{', '.join(f'{r:.1f}' for r in reductions)} kW")
        delivered = sum(reductions) / len(reductions) if reductions else 0.0
        checks[f"{REAL_TIME_KW:g} kW delivered within 5 %"] = \
            abs(delivered - REAL_TIME_KW) <= 0.05 * REAL_TIME_KW
        checks["meter history complete since all were up"] = _history_complete(
            work / "var-lib" / "ops" / "campus-dr", up, time.time())
    finally:
        stop_by_pid(children.list, 5.0)
    return _report(checks)


def _wait_all_up(lab: NetnsLab, check: list[str], env: dict[str, str],
                 timeout_s: float = 90.0) -> float | None:
    """The instant ``status --check`` first exits 0, None if it never does within timeout."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        result = subprocess.run([*lab.prefix("ops"), *check], env=env, capture_output=True,
                                text=True, timeout=60, check=False)
        if result.returncode == 0:
            print("no problem: every building alive, the meter complete")
            return time.time()
        time.sleep(2.0)
    print(f"status --check still finds problems:\n{result.stdout}")
    return None


def _sample_reduction(lab: NetnsLab, status: list[str], env: dict[str, str],
                      start: float) -> list[float]:
    """Campus baseline − campus power from ``status --json``, five times over the plateau."""
    plateau = (start + REAL_TIME_RAMP_S + 25.0, start + REAL_TIME_FOR_S - 5.0)
    found = []
    for k in range(5):
        time.sleep(max(0.0, plateau[0] + k * (plateau[1] - plateau[0]) / 4 - time.time()))
        result = subprocess.run([*lab.prefix("ops"), *status], env=env, capture_output=True,
                                text=True, timeout=30, check=False)
        if result.returncode == 0:
            snapshot = json.loads(result.stdout)
            found.append(snapshot["campus_baseline_kw"] - snapshot["campus_power_kw"])
    return found


def _history_complete(state_dir: Path, since: float, until: float) -> bool:
    """Every whole 1-min interval of the meter's history between the two instants complete."""
    files = sorted(state_dir.glob("*-meter.sqlite"))
    if not files:
        print(f"no meter history in {state_dir}")
        return False
    first = (since // INTERVAL_S + 1) * INTERVAL_S
    last = (until // INTERVAL_S) * INTERVAL_S  # the interval being built is not complete yet
    intervals = MeterHistory(files[0], readonly=True).read(first, last)
    print(f"{files[0].name}: {len(intervals)} intervals from {first:.0f} to {last:.0f}, "
          f"{sum(i.complete for i in intervals)} complete")
    return len(intervals) >= 1 and all(i.complete for i in intervals)


def _report(checks: dict[str, bool]) -> int:
    for name, ok in checks.items():
        print(f"  {'PASS' if ok else 'FAIL'}  {name}")
    print(json.dumps({"checks": checks}))
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
