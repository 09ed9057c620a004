"""Start a whole local campus with one command: router, campus meter, one agent per building.

    campus-launch                                  # Scenario A, 60x faster than real time
    campus-launch --time-scale 200 --scenario B --mode meter
    campus-launch --plant virtual-bms              # a virtual BMS per building, BACnet and Modbus
    campus-launch --plant energyplus               # ... each one an EnergyPlus prototype
    campus-launch --open-viewer --rrd-dir runs/A   # the Rerun dashboard, its recordings in runs/A

Every building is its own edge-agent process, a client of a router on 127.0.0.1; the launcher
commits the scenario, prints progress from the buildings' states and, at the end, the campus
reduction against the commitment.  Ctrl-C or SIGTERM stops every process it started, by PID.
Virtual BMS: docs/integrator.md, "The virtual BMS"; EnergyPlus buildings: docs/energyplus.md;
dashboard: docs/design.md, "The dashboard".
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import logging
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from contextlib import ExitStack, suppress
from dataclasses import dataclass
from pathlib import Path

from deploy.energyplus.campus_plant import ENERGYPLUS_CAMPUS, PlantError, prototypes_of
from deploy.router_mesh import RouterMesh
from deploy.viewer import has_display, viewer_command
from deploy.virtual_bms.campus import (
    VirtualCampus,
    plan_campus,
    start_all,
)
from edge_agent.cli.args import add_version_argument
from edge_agent.cli.lifecycle import install_stop_handlers, stop_by_pid
from edge_agent.config.campus import DEFAULT_CAMPUS, CampusConfig, load_campus
from edge_agent.core.modes import AGENT_MODES, DEFAULT_MODE, get_mode
from edge_agent.core.schedule import SCENARIOS, CommitmentSchedule
from edge_agent.dashboard.schema import APPLICATION_ID
from edge_agent.dashboard.stream import DashboardStream
from edge_agent.net.session import ZenohOptions, close_session, free_port, open_session, port_open
from leader_console.campus.link import CampusLink
from leader_console.campus.recorder import CampusRecorder
from leader_console.cli.args import scale_factor, typed
from leader_console.decisions.log import DecisionLog
from leader_console.planning.counterfactual import CampusCounterfactual
from leader_console.simulation.recording import campus_blueprint, merge_recordings
from leader_console.simulation.records import assemble
from leader_console.simulation.simulate import LEAD_S, TAIL_S

BMS_WARMUP_S = 5.0  # extra wall seconds before the epoch: the virtual BMSs start first
# --plant energyplus: EnergyPlus sizes each prototype and warms it up before its first step
# (tens of seconds to minutes of CPU per building on a shared machine, docs/energyplus.md)
ENERGYPLUS_WARMUP_S = 300.0



class Launcher:
    def __init__(self, log_dir: Path) -> None:
        self.children: list[tuple[str, subprocess.Popen[bytes]]] = []
        self.log_dir = log_dir

    def start(self, name: str, command: list[str], capture: bool = False
              ) -> subprocess.Popen[bytes]:
        stderr = (self.log_dir / f"{name}.log").open("wb")
        process = subprocess.Popen(command, stdout=subprocess.PIPE if capture else stderr,
                                   stderr=stderr, stdin=subprocess.DEVNULL)
        self.children.append((name, process))
        return process

    def stop_all(self, grace_s: float = 3.0) -> None:
        """SIGTERM each child by its PID, then SIGKILL what is left after ``grace_s``."""
        stop_by_pid(self.children, grace_s, on_kill=lambda name, pid: print(
            f"launcher: {name} (pid {pid}) did not stop, killing it", file=sys.stderr))


def wait_ready(process: subprocess.Popen[bytes], timeout_s: float) -> None:
    assert process.stdout is not None
    done = threading.Event()
    line: list[bytes] = []

    def reader() -> None:
        assert process.stdout is not None
        line.append(process.stdout.readline())
        done.set()

    threading.Thread(target=reader, daemon=True).start()
    if not done.wait(timeout_s) or not line or not line[0].startswith(b"READY"):
        raise RuntimeError("the router did not start")


# --- dashboard ---------------------------------------------------------------------------

def start_viewer(args: argparse.Namespace, viewers: Launcher, timeout_s: float = 20.0
                 ) -> str | None:
    """The gRPC url the processes stream to: ``--viewer``'s, or that of a viewer started here
    (native where a display exists and ``--open-viewer``, else the web viewer); None: none."""
    if args.viewer:
        return str(args.viewer)
    if not (args.open_viewer or args.serve_web):
        return None
    kinds = ["native", "web"] if args.open_viewer and has_display() else ["web"]
    for kind in kinds:
        plan = viewer_command(kind, free_port(), free_port() if kind == "web" else None)
        process = viewers.start(f"viewer-{kind}", plan.command)
        ports = [plan.grpc_port] + ([plan.web_port] if plan.web_port is not None else [])
        deadline = time.monotonic() + timeout_s
        while process.poll() is None and time.monotonic() < deadline:
            if all(port_open("127.0.0.1", port) for port in ports):
                break
            time.sleep(0.1)
        else:
            print(f"launcher: the {kind} viewer did not start; see "
                  f"{viewers.log_dir / f'viewer-{kind}.log'}", file=sys.stderr)
            continue
        print(f"{kind} viewer (pid {process.pid}) listening on {plan.grpc_url}", flush=True)
        if plan.web_url is not None:
            print(f"web viewer: open {plan.web_url}", flush=True)
        return plan.grpc_url
    raise RuntimeError("no viewer could be started")


def dashboard_arguments(name: str, rrd_dir: Path | None, viewer_url: str | None,
                        recording_id: str) -> list[str]:
    """An agent's dashboard flags: its own file, the viewer, the run's recording id."""
    extra: list[str] = []
    if rrd_dir is not None:
        extra += ["--rrd", str(rrd_dir / f"{name}.rrd")]
    if viewer_url is not None:
        extra += ["--viewer", viewer_url]
    return [*extra, "--recording-id", recording_id] if extra else []


def start_recorder(campus: CampusConfig, link: CampusLink, rrd_dir: Path | None,
                   viewer_url: str | None, recording_id: str, schedule: CommitmentSchedule,
                   label: str) -> CampusRecorder | None:
    """The console side: campus power vs baseline vs commitment, plan versions as text
    events, and the blueprint (sent once per viewer connection, and into console.rrd)."""
    if rrd_dir is None and viewer_url is None:
        return None
    stream = DashboardStream(APPLICATION_ID, recording_id,
                             file_path=None if rrd_dir is None else rrd_dir / "console.rrd",
                             grpc_url=viewer_url, blueprint=campus_blueprint(campus.ids))
    recorder = CampusRecorder(campus, stream, schedule, label=label)
    recorder.attach(link)
    return recorder


def merge_run(rrd_dir: Path) -> Path | None:
    """Merge every process's ``.rrd`` of the run into ``DIR/campus.rrd``."""
    output = rrd_dir / "campus.rrd"
    inputs = sorted(p for p in rrd_dir.glob("*.rrd") if p != output)
    if not inputs:
        print(f"launcher: no recordings in {rrd_dir}", file=sys.stderr)
        return None
    try:
        merge_recordings(inputs, output)
    except (RuntimeError, OSError, subprocess.TimeoutExpired) as exc:
        print(f"launcher: merging the recordings failed: {exc}", file=sys.stderr)
        return None
    print(f"recording: {output} ({len(inputs)} processes merged; open it with "
          f"`rerun {output}`)", flush=True)
    return output


def commit_via_console(args: argparse.Namespace, campus_args: list[str], endpoint: str,
                       log: Path, epoch: float, stop: threading.Event) -> None:
    """Commit the scenario with `leader-console start` as soon as the leader publishes: the
    console starts now, while the agents warm up, and waits for the leader's first state."""
    if stop.is_set():
        return
    wait_s = max(0.0, epoch - time.time()) + 30.0
    scale = [] if args.scale is None else ["--scale", repr(args.scale)]
    command = [sys.executable, "-m", "leader_console.cli", "start", "--scenario", args.scenario,
               *scale, "--yes", "--operator", "launcher", "--log", str(log), *campus_args,
               "--wait", f"{wait_s:.0f}", "--zenoh-mode", "client", "--connect", endpoint]
    print(" ".join(["$ leader-console start --scenario", args.scenario, *scale, "--yes"]),
          flush=True)
    # the console waits up to wait_s for the leader, then commits: its own timeout is longer
    result = subprocess.run(command, stdin=subprocess.DEVNULL, timeout=wait_s + 120.0,
                            check=False)
    if result.returncode != 0:
        print(f"launcher: leader-console exited with {result.returncode}", file=sys.stderr)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="campus-launch", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    add_version_argument(parser)
    parser.add_argument("--campus", type=Path, default=None, metavar="FILE",
                        help="the agents' campus file (default: the paper's campus; with "
                             "--plant energyplus deploy/energyplus/campus-energyplus.toml, "
                             "estimated rows until commissioning replaces them)")
    parser.add_argument("--scenario", choices=sorted(SCENARIOS), default="A")
    parser.add_argument("--scale", type=typed(scale_factor, "--scale"), default=None, metavar="F",
                        help="the scenario's levels × F (a campus smaller than the paper's, "
                             "e.g. 0.6: Scenario A at 180 kW); with --plan-via console")
    parser.add_argument("--mode", choices=AGENT_MODES, default=DEFAULT_MODE,
                        help="estimation mode of every agent (the baselines are "
                             "leader-console simulate's)")
    parser.add_argument("--time-scale", type=float, default=60.0, metavar="K")
    parser.add_argument("--plan-via", choices=["console", "agent"], default="console",
                        help="console (default): commit the scenario with `leader-console "
                             "start` once the campus runs, as a manager would; agent: give it "
                             "to the leader at start-up")
    parser.add_argument("--plant", choices=["simulated", "virtual-bms", "energyplus"],
                        default="simulated",
                        help="simulated (default): each agent simulates its building; "
                             "virtual-bms: one virtual BMS per building (eq. (1) of its "
                             "campus-file row: the agents' own model), each agent drives it "
                             "over BACnet/IP and Modbus TCP with its point list; energyplus: "
                             "the same, each BMS an EnergyPlus prototype "
                             "(deploy/energyplus/campus_plant.py)")
    eplus = parser.add_argument_group("--plant energyplus")
    eplus.add_argument("--weather", default="denver", metavar="NAME",
                       help="the TMY3 weather site of every building (default denver)")
    eplus.add_argument("--date", type=_date, default=dt.date(2026, 7, 15),
                       metavar="YYYY-MM-DD",
                       help="the simulated day the scenario runs on (default 2026-07-15, a "
                            "hot Wednesday)")
    eplus.add_argument("--energyplus-warmup", type=float, default=ENERGYPLUS_WARMUP_S,
                       metavar="S",
                       help="wall seconds the EnergyPlus buildings get to size and warm up "
                            f"before the epoch (default {ENERGYPLUS_WARMUP_S:g})")
    parser.add_argument("--heartbeat-timeout", type=float, default=10.0, metavar="S",
                        help="virtual-bms: wall seconds without a heartbeat before a BMS "
                             "releases the DR override (default 10)")
    parser.add_argument("--port", type=int, help="router port on 127.0.0.1 (default: a free one)")
    parser.add_argument("--routers", type=int, default=1, metavar="N",
                        help="N meshed routers (ports --port, --port+1, …); every process "
                             "lists them all and fails over (default 1)")
    parser.add_argument("--warmup", type=float, default=5.0, metavar="S",
                        help="wall seconds between starting the processes and the epoch")
    parser.add_argument("--record-dir", type=Path, help="keep the agents' records and logs here")
    parser.add_argument("--progress", type=float, default=10.0, metavar="S",
                        help="wall seconds between progress lines")
    dash = parser.add_argument_group("dashboard (Rerun)")
    dash.add_argument("--rrd-dir", type=Path, metavar="DIR",
                      help="every process writes DIR/<name>.rrd; merged into DIR/campus.rrd")
    viewer = dash.add_mutually_exclusive_group()
    viewer.add_argument("--viewer", metavar="URL",
                        help="stream to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy")
    viewer.add_argument("--open-viewer", action="store_true",
                        help="start a viewer: native where a display exists, else --serve-web")
    viewer.add_argument("--serve-web", action="store_true",
                        help="start the web viewer on 127.0.0.1 (free ports) and print its "
                             "address")
    return parser


@dataclass(frozen=True)
class Run:
    """What one launch runs: the campus, the scenario, its campus-time window, where to."""

    campus: CampusConfig
    schedule: CommitmentSchedule
    start_s: float  # campus time at the epoch: LEAD_S before the first change
    duration_s: float  # to TAIL_S after the last change has ramped
    record_dir: Path
    endpoint: str  # the (first) router's
    recording_id: str
    mesh: RouterMesh  # every router's endpoint (--routers)


def _date(text: str) -> dt.date:
    try:
        return dt.date.fromisoformat(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a date YYYY-MM-DD") from None


def plan_run(args: argparse.Namespace) -> Run:
    if args.campus is None:
        args.campus = ENERGYPLUS_CAMPUS if args.plant == "energyplus" else DEFAULT_CAMPUS
    campus = load_campus(args.campus)
    # the scenario on today's local date of the campus (EnergyPlus: the simulated --date):
    # the virtual clock starts LEAD_S before
    calendar = campus.calendar
    scenario = SCENARIOS[args.scenario]
    if args.scale is not None:
        scenario = scenario.scaled(args.scale)
    description = scenario.description
    day = args.date if args.plant == "energyplus" else calendar.day_of(time.time())
    schedule = scenario.on(calendar, day)
    start_s = schedule.start_s - LEAD_S
    record_dir = args.record_dir or Path(tempfile.mkdtemp(prefix="campus-"))
    record_dir.mkdir(parents=True, exist_ok=True)
    mesh = RouterMesh.on_loopback(args.routers, args.port)
    run = Run(campus=campus, schedule=schedule, start_s=start_s,
              duration_s=schedule.end_s + TAIL_S - start_s, record_dir=record_dir,
              endpoint=mesh.endpoints[0],
              recording_id=f"{campus.name}-{args.scenario}-{time.strftime('%Y%m%dT%H%M%S')}",
              mesh=mesh)
    print(f"campus {campus.name}: scenario {args.scenario} ({description}), mode {args.mode}, "
          f"{len(campus.ids)} agents, time scale {args.time_scale:g}, "
          f"router{'s' if args.routers > 1 else ''} {', '.join(mesh.endpoints)}, "
          f"plant {args.plant}")
    print(f"records and logs in {record_dir}")
    if args.rrd_dir is not None:
        args.rrd_dir.mkdir(parents=True, exist_ok=True)
    return run


def start_virtual_bms(args: argparse.Namespace, run: Run, launcher: Launcher, epoch: float,
                      stop: threading.Event | None = None) -> VirtualCampus | None:
    """``--plant virtual-bms`` or ``energyplus``: one virtual BMS per building, its point list
    in the run directory (deploy/virtual_bms/campus.py); None for the simulated plant."""
    if args.plant not in ("virtual-bms", "energyplus"):
        return None
    energyplus = args.plant == "energyplus"
    extra = energyplus_arguments(args, run) if energyplus else None
    virtual = plan_campus(run.campus, run.record_dir, args.heartbeat_timeout,
                          outdoor_air=energyplus, energyplus=energyplus)
    if energyplus:
        print(f"starting {len(run.campus.ids)} EnergyPlus buildings (sizing and warm-up take "
              "a while; progress in bms-*.log)", flush=True)
    start_all(virtual, lambda name, command: launcher.start(name, command, capture=True),
              args.campus, args.time_scale, epoch, run.campus.calendar.iso(run.start_s),
              timeout_s=args.energyplus_warmup + 600.0 if energyplus else 30.0, extra=extra,
              stop=stop)
    late = time.time() - epoch
    if late > 0:
        print(f"launcher: the buildings were ready {late:.0f} s after the epoch: the campus "
              f"clock had run {late * args.time_scale / 60:.0f} campus minutes of the lead-in "
              "without agents (raise --energyplus-warmup)", file=sys.stderr, flush=True)
    return virtual


def energyplus_arguments(args: argparse.Namespace, run: Run) -> Callable[[str], list[str]]:
    """Each building's ``--physics energyplus`` arguments (its prototype, the run's weather,
    date and time zone, its own EnergyPlus directory)."""
    models = prototypes_of(run.campus)
    days = max(1, (run.campus.calendar.day_of(run.start_s + run.duration_s) - args.date).days
               + 1)
    return lambda building: [
        "--physics", "energyplus", "--model", models[building], "--weather", args.weather,
        "--date", args.date.isoformat(), "--days", str(days),
        "--time-zone", run.campus.calendar.time_zone,
        "--run-dir", str(run.record_dir / "energyplus" / building),
        "--ready-timeout", repr(args.energyplus_warmup + 600.0)]


def start_processes(args: argparse.Namespace, run: Run, launcher: Launcher,
                    viewer_url: str | None, epoch: float, virtual: VirtualCampus | None = None
                    ) -> dict[str, subprocess.Popen[bytes]]:
    """The campus meter (campus-loop modes) and one agent per building."""
    common = ["--campus", str(args.campus), "--time-scale", str(args.time_scale),
              "--epoch", repr(epoch), "--start", run.campus.calendar.iso(run.start_s),
              "--duration", repr(run.duration_s), "--zenoh-mode", "client",
              *run.mesh.connect_arguments()]
    if get_mode(args.mode).campus_loop:
        launcher.start("meter", [sys.executable, "-m", "edge_agent.cli.meter", *common])
    agents: dict[str, subprocess.Popen[bytes]] = {}
    for building in run.campus.ids:
        command = [sys.executable, "-m", "edge_agent.cli.agent", *common, "--building", building,
                   "--mode", args.mode, "--record", str(run.record_dir / f"{building}.jsonl"),
                   *dashboard_arguments(building, args.rrd_dir, viewer_url, run.recording_id),
                   *(virtual.agent_arguments(building) if virtual is not None else [])]
        if building == run.campus.leader and args.plan_via == "agent":
            command += ["--scenario", args.scenario]
        agents[building] = launcher.start(building, command)
    return agents


def watch(args: argparse.Namespace, run: Run, agents: dict[str, subprocess.Popen[bytes]],
          link: CampusLink, stop: threading.Event) -> None:
    """Progress lines from the buildings' newest states until the agents are done."""
    baseline = CampusCounterfactual.from_config(run.campus)
    while not stop.wait(args.progress):
        if all(p.poll() is not None for p in agents.values()):
            break
        with link.view.lock:
            latest = list(link.view.states.values())
        if latest:
            t = max(m.campus_time_s for m in latest)
            power = sum(m.power_kw for m in latest)
            alive = sum(p.poll() is None for p in agents.values())
            print(f"  {run.campus.calendar.format(t, seconds=True)}  {alive} agents  "
                  f"campus {power:7.1f} kW  "
                  f"reduction ≈ {baseline.total_kw(t) - power:6.1f} kW  commitment "
                  f"{float(run.schedule.level(t)):5.1f} kW", flush=True)


def report(args: argparse.Namespace, run: Run, agents: dict[str, subprocess.Popen[bytes]]
           ) -> int:
    """The committed plans and the campus reduction against the commitment."""
    failed = {b: p.returncode for b, p in agents.items() if p.returncode != 0}
    if failed:
        print(f"agents failed: {failed}; see the logs in {run.record_dir}")
        return 1
    record = assemble({b: run.record_dir / f"{b}.jsonl" for b in run.campus.ids})
    schedule = run.schedule
    if args.plan_via == "console":
        accepted = [d for d in DecisionLog(run.record_dir / "decisions.jsonl").read()[0]
                    if d.acknowledged]
        if not accepted:
            print("nothing was committed: see the console's output above")
            return 1
        schedule = accepted[-1].schedule
        for d in accepted:
            print(f"committed: plan v{d.plan_version} ({d.action}, by {d.operator}, accepted "
                  f"by {run.campus.leader}): {d.schedule.describe(run.campus.calendar)}")
    kpi = record.kpis(schedule)
    stale = int(record.stale.sum())
    print(json.dumps({"scenario": args.scenario, "mode": args.mode, "plant": args.plant,
                      "ticks": len(record.time),
                      "rms_error_kw": round(kpi.rms_error_kw, 3),
                      "max_error_kw": round(kpi.max_error_kw, 3),
                      "rms_error_pct": round(kpi.rms_error_pct, 3),
                      "time_to_5pct_s": kpi.time_to_5pct_s, "stale_inputs": stale}))
    print(f"campus reduction vs commitment: RMS {kpi.rms_error_kw:.2f} kW "
          f"({kpi.rms_error_pct:.2f} % of {schedule.peak_kw:g} kW), max {kpi.max_error_kw:.2f} "
          f"kW; {stale} stale inputs in {len(record.time)} ticks")
    return 0


def close_quietly(recorder: CampusRecorder) -> None:
    with suppress(Exception):  # never keep the processes running over the dashboard
        recorder.close()


def run_campus(args: argparse.Namespace, run: Run, launcher: Launcher, viewers: Launcher,
               stop: threading.Event) -> tuple[dict[str, subprocess.Popen[bytes]], bool]:
    """Router, viewer, processes, the dashboard's campus side, the console's commit, progress;
    returns the agents once they are done, and whether the launcher was stopped first."""
    for name, router_command in run.mesh.commands():
        wait_ready(launcher.start(name, router_command, capture=True), 20.0)
    viewer_url = start_viewer(args, viewers)
    epoch = time.time() + args.warmup + {"virtual-bms": BMS_WARMUP_S,
                                         "energyplus": args.energyplus_warmup
                                         }.get(args.plant, 0.0)
    virtual = start_virtual_bms(args, run, launcher, epoch, stop)
    agents = start_processes(args, run, launcher, viewer_url, epoch, virtual)
    # the dashboard's campus side from the first tick on, before the console commits
    with ExitStack() as stack:
        session = open_session(ZenohOptions(mode="client", connect=list(run.mesh.endpoints)),
                               logging.getLogger("launcher"))
        stack.callback(close_session, session)
        link = CampusLink(session, run.campus)
        stack.callback(link.close)
        recorder = start_recorder(run.campus, link, args.rrd_dir, viewer_url, run.recording_id,
                                  run.schedule, label=f"Scenario {args.scenario}: ")
        if recorder is not None:
            stack.callback(close_quietly, recorder)
        if args.plan_via == "console":
            commit_via_console(args, campus_args=["--campus", str(args.campus)],
                               endpoint=run.endpoint, log=run.record_dir / "decisions.jsonl",
                               epoch=epoch, stop=stop)
        watch(args, run, agents, link, stop)
        interrupted = stop.is_set()
        if not interrupted:
            for process in agents.values():
                process.wait()
    return agents, interrupted


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.scale is not None and args.plan_via != "console":
        parser.error("--scale needs --plan-via console (the leader's --scenario is unscaled)")
    run = plan_run(args)
    stop = install_stop_handlers(threading.Event())
    launcher = Launcher(run.record_dir)
    viewers = Launcher(run.record_dir)  # stopped after the processes that stream to them
    try:
        agents, interrupted = run_campus(args, run, launcher, viewers, stop)
    except (RuntimeError, PlantError) as exc:
        print(f"launcher: {exc}", file=sys.stderr)
        return 130 if stop.is_set() else 1
    finally:  # an EnergyPlus building winds its run down first: a longer grace
        launcher.stop_all(10.0 if args.plant == "energyplus" else 3.0)
        viewers.stop_all()
        if args.rrd_dir is not None:
            merge_run(args.rrd_dir)
    if interrupted:
        print("stopped; every process the launcher started has exited")
        return 130
    return report(args, run, agents)


if __name__ == "__main__":
    sys.exit(main())
