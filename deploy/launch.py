"""Start a whole local campus with one command: router, campus meter, one agent per building.

    python deploy/launch.py                       # Scenario A, 60x faster than real time
    python deploy/launch.py --time-scale 200 --scenario B --mode meter

Every building runs as its own ``edge-agent`` process over Zenoh (clients of a Python router on
127.0.0.1); the leader follows the scenario's schedule.  The launcher prints progress from the
buildings' published states and, at the end, the campus reduction against the commitment.
Ctrl-C or SIGTERM stops every process it started (by PID), then it exits.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType

import numpy as np
import zenoh

from edge_agent import keys
from edge_agent.config import DEFAULT_CAMPUS, CampusConfig, load_campus
from edge_agent.modes import DEFAULT_MODE, MODES, get_mode
from edge_agent.net import ZenohOptions, close_session, open_session
from edge_agent.records import assemble
from edge_agent.thermal import AmbientProfile, BuildingParameters
from edge_agent.units import format_clock
from edge_agent.wire import BuildingState, Decoder
from leader_console.schedule import SCENARIOS

ROUTER = Path(__file__).resolve().parent / "router.py"
LEAD_S, TAIL_S = 900.0, 1800.0  # as leader_console.simulate's defaults


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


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
        for _, process in reversed(self.children):
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for name, process in self.children:
            try:
                process.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                print(f"launcher: {name} (pid {process.pid}) did not stop, killing it",
                      file=sys.stderr)
                process.kill()
                process.wait()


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


class Monitor:
    """Campus power from the buildings' published states (a monitor, not an observer)."""

    def __init__(self, campus: CampusConfig) -> None:
        self.ids = campus.ids
        self.decoder = Decoder()
        self.latest: dict[str, BuildingState] = {}

    def on_state(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        building = keys.building_of(key)
        message = self.decoder.decode(sample.payload.to_bytes(), BuildingState, key,
                                      expected_sender=building)
        if message is not None:
            self.latest[message.sender] = message


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--campus", type=Path, default=DEFAULT_CAMPUS)
    parser.add_argument("--scenario", choices=sorted(SCENARIOS), default="A")
    parser.add_argument("--mode", choices=list(MODES), default=DEFAULT_MODE,
                        help="estimation mode of every agent")
    parser.add_argument("--time-scale", type=float, default=60.0, metavar="K")
    parser.add_argument("--port", type=int, help="router port on 127.0.0.1 (default: a free one)")
    parser.add_argument("--warmup", type=float, default=5.0, metavar="S",
                        help="wall seconds between starting the processes and the epoch")
    parser.add_argument("--record-dir", type=Path, help="keep the agents' records and logs here")
    parser.add_argument("--progress", type=float, default=10.0, metavar="S",
                        help="wall seconds between progress lines")
    args = parser.parse_args(argv)

    campus = load_campus(args.campus)
    mode = get_mode(args.mode)
    description, schedule = SCENARIOS[args.scenario]
    start_s = schedule.start_s - LEAD_S
    duration = schedule.end_s + TAIL_S - start_s
    record_dir = args.record_dir or Path(tempfile.mkdtemp(prefix="campus-"))
    record_dir.mkdir(parents=True, exist_ok=True)
    port = args.port or free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    print(f"campus {campus.name}: scenario {args.scenario} ({description}), mode {args.mode}, "
          f"{len(campus.ids)} agents, time scale {args.time_scale:g}, router {endpoint}")
    print(f"records and logs in {record_dir}")

    stop = threading.Event()

    def handler(signum: int, _frame: FrameType | None) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    launcher = Launcher(record_dir)
    session: zenoh.Session | None = None
    agents: dict[str, subprocess.Popen[bytes]] = {}
    interrupted = False
    try:
        router = launcher.start("router", [sys.executable, str(ROUTER), "--listen", endpoint],
                                capture=True)
        wait_ready(router, 20.0)
        epoch = time.time() + args.warmup
        common = ["--campus", str(args.campus), "--time-scale", str(args.time_scale),
                  "--epoch", repr(epoch), "--start", format_clock(start_s),
                  "--duration", repr(duration), "--zenoh-mode", "client", "--connect", endpoint]
        if mode.campus_loop:
            launcher.start("meter", [sys.executable, "-m", "edge_agent.meter", *common])
        for building in campus.ids:
            command = [sys.executable, "-m", "edge_agent.cli", *common, "--building", building,
                       "--mode", args.mode, "--record", str(record_dir / f"{building}.jsonl")]
            if building == campus.leader:
                command += ["--scenario", args.scenario]
            agents[building] = launcher.start(building, command)
        session = open_session(ZenohOptions(mode="client", connect=[endpoint]),
                               logging.getLogger("launcher"))
        monitor = Monitor(campus)
        _sub = session.declare_subscriber(keys.all_building_state(campus.name),
                                          monitor.on_state)
        params = BuildingParameters.from_config(campus.buildings)
        ambient = AmbientProfile.from_config(campus.ambient)
        while not stop.wait(args.progress):
            if all(p.poll() is not None for p in agents.values()):
                break
            if monitor.latest:
                t = max(m.campus_time_s for m in monitor.latest.values())
                power = sum(m.power_kw for m in monitor.latest.values())
                baseline = float(np.sum(params.baseline_power(float(ambient(t)))))
                alive = sum(p.poll() is None for p in agents.values())
                print(f"  {format_clock(t)}  {alive} agents  campus {power:7.1f} kW  "
                      f"reduction ≈ {baseline - power:6.1f} kW  commitment "
                      f"{float(schedule.level(t)):5.1f} kW", flush=True)
        interrupted = stop.is_set()
        if not interrupted:
            for process in agents.values():
                process.wait()
    except RuntimeError as exc:
        print(f"launcher: {exc}", file=sys.stderr)
        return 1
    finally:
        if session is not None:
            close_session(session)
        launcher.stop_all()
    if interrupted:
        print("stopped; every process the launcher started has exited")
        return 130
    failed = {b: p.returncode for b, p in agents.items() if p.returncode != 0}
    if failed:
        print(f"agents failed: {failed}; see the logs in {record_dir}")
        return 1
    record = assemble({b: record_dir / f"{b}.jsonl" for b in campus.ids})
    kpi = record.kpis(schedule)
    stale = int(record.stale.sum())
    print(json.dumps({"scenario": args.scenario, "mode": args.mode, "ticks": len(record.time),
                      "rms_error_kw": round(kpi.rms_error_kw, 3),
                      "max_error_kw": round(kpi.max_error_kw, 3),
                      "rms_error_pct": round(kpi.rms_error_pct, 3),
                      "time_to_5pct_s": kpi.time_to_5pct_s, "stale_inputs": stale}))
    print(f"campus reduction vs commitment: RMS {kpi.rms_error_kw:.2f} kW "
          f"({kpi.rms_error_pct:.2f} % of {schedule.peak_kw:g} kW), max {kpi.max_error_kw:.2f} "
          f"kW; {stale} stale inputs in {len(record.time)} ticks")
    return 0


if __name__ == "__main__":
    sys.exit(main())
