"""What one process of the campus costs: memory, import time, start to its first state.

    python tests/benchmarks/bench_footprint.py              # about 2 minutes
    python tests/benchmarks/bench_footprint.py --repeat 5   # more starts per variant

Side by side in one run, against one router on loopback:

- the floor: a process that imports zenoh, numpy and pydantic and opens one client session
  (and the floor + rerun, the reference of the agent with a dashboard); and both floors with
  their packages in use: one pydantic model validating one message, one Rerun recording
  saved to a file with 100 scalars (what any program of these packages pays);
- the agent without a dashboard (``edge-agent``, the simulated building);
- the agent with a dashboard (``--rrd``: Rerun loaded, a recording written);
- the BMS agent (``--plant bms`` against a virtual BMS over BACnet/IP and Modbus TCP);
- the campus meter.

For each: the import time of its program's module (the best of ``--repeat`` fresh
interpreters), the time from ``Popen`` to its first message on the campus (at real time, the
law of production: an agent publishes the state of the tick in progress at once; the meter
publishes at the next tick), and its RSS after 100 ticks (all of them running together at
time scale 25, the RSS read from /proc).  Ratios against the floor are of this run.  No
assertions: a report (issue 23's targets are printed beside the figures).

Every process runs as installed, from compiled bytecode (tests/benchmarks/installed.py).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import zenoh
from installed import as_installed

from deploy.launch import Launcher, wait_ready
from deploy.router_mesh import RouterMesh
from deploy.virtual_bms.campus import bms_command, plan_campus, ready
from edge_agent.config.campus import DEFAULT_CAMPUS, load_campus
from edge_agent.net import keys

PY = sys.executable
ROOT = Path(__file__).resolve().parents[2]
SCALE = 25.0
TICKS = 100
FLOOR = """
import sys, time
t = time.perf_counter()
import zenoh, numpy, pydantic
if "rerun" in sys.argv[2]:
    import rerun
imported = time.perf_counter() - t
if "in use" in sys.argv[2]:  # one model validates one message; one recording gets 100 scalars
    class Message(pydantic.BaseModel):
        version: int
        value: float
    Message.model_validate_json('{"version": 1, "value": 0.5}')
    if "rerun" in sys.argv[2]:
        stream = rerun.RecordingStream("floor")
        stream.save(sys.argv[3])
        for k in range(100):
            stream.set_time("campus_time", timestamp=1.7e9 + 5.0 * k)
            stream.log("floor/value", rerun.Scalars(float(k)))
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", '["%s"]')
conf.insert_json5("scouting/multicast/enabled", "false")
session = zenoh.open(conf)
try:
    publisher = session.declare_publisher("dr/%s/building/floor/state")
    publisher.put(b"{}")
    print(f"IMPORTED {imported:.4f}", flush=True)
    time.sleep(float(sys.argv[1]))
finally:
    session.close()
"""
# the floors: the (its packages imported, one session open), and the same with the
# packages in use, as any program of them uses them: pydantic builds its validators (and
# imports most of itself) at the first model, Rerun starts its batcher and file sink at the
# first recording.  What those cost is the packages', not the agent's: the ratios are printed
# against both.
FLOORS = ("floor", "floor + rerun", "floor, in use", "floor + rerun, in use")
# what each variant's process imports before it runs (the dashboard and the BMS clients load
# lazily, with their flags)
MODULES = {"floor": "zenoh, numpy, pydantic", "floor + rerun": "zenoh, numpy, pydantic, rerun",
           "floor, in use": "zenoh, numpy, pydantic",
           "floor + rerun, in use": "zenoh, numpy, pydantic, rerun",
           "agent": "edge_agent.cli.agent",
           "agent + dashboard": "edge_agent.cli.agent, edge_agent.dashboard_feed",
           "BMS agent": "edge_agent.cli.agent, edge_agent.bms.open_plant",
           "meter": "edge_agent.cli.meter"}


def rss_mb(pid: int) -> tuple[float, float]:
    """(VmRSS, VmHWM) of a process, MB."""
    fields = dict(line.split(":", 1) for line in
                  Path(f"/proc/{pid}/status").read_text().splitlines() if ":" in line)
    return (int(fields["VmRSS"].split()[0]) / 1024, int(fields["VmHWM"].split()[0]) / 1024)


def import_time(module: str, repeat: int) -> float:
    """The best of ``repeat`` fresh interpreters importing ``module``."""
    code = f"import {module}"
    best = float("inf")
    for _ in range(repeat):
        done = subprocess.run([PY, "-c", "import time; t = time.perf_counter(); " + code
                               + "; print(time.perf_counter() - t)"],
                              capture_output=True, text=True, check=True, cwd=ROOT)
        best = min(best, float(done.stdout.split()[-1]))
    return best


class FirstMessage:
    """When the first message of each sender arrives, and how many each sent."""

    def __init__(self, session: zenoh.Session, campus: str) -> None:
        self.first: dict[str, float] = {}
        self.count: dict[str, int] = {}
        self.lock = threading.Lock()
        self._subs = [session.declare_subscriber(keys.all_building_state(campus), self._on),
                      session.declare_subscriber(keys.campus_meter(campus), self._on)]

    def _on(self, sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        sender = "meter" if key.endswith("meter/campus") else key.split("/")[-2]
        with self.lock:
            self.first.setdefault(sender, time.time())
            self.count[sender] = self.count.get(sender, 0) + 1

    def wait(self, sender: str, timeout_s: float, count: int = 1) -> bool:
        deadline = time.time() + timeout_s
        while time.time() < deadline:
            with self.lock:
                if self.count.get(sender, 0) >= count:
                    return True
            time.sleep(0.01)
        return False

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()  # type: ignore[no-untyped-call]


def commands(endpoint: str, directory: Path, bms_args: list[str], clock: list[str]
             ) -> dict[str, tuple[str, list[str]]]:
    """variant → (the sender it publishes as, its command line)."""
    zenoh_args = ["--zenoh-mode", "client", "--connect", endpoint, "--insecure"]
    agent = [PY, "-m", "edge_agent.cli.agent", *zenoh_args, *clock]
    return {
        "agent": ("B1", [*agent, "--building", "B1"]),
        "agent + dashboard": ("B2", [*agent, "--building", "B2", "--rrd",
                                     str(directory / "B2.rrd")]),
        "BMS agent": ("B3", [*agent, "--building", "B3", *bms_args]),
        "meter": ("meter", [PY, "-m", "edge_agent.cli.meter", *zenoh_args, *clock]),
    }


def start_times(watch: Callable[[], FirstMessage], procs: Launcher, endpoint: str,
                directory: Path, bms_args: list[str], repeat: int) -> dict[str, list[float]]:
    """Popen → first message at real time, ``repeat`` starts of each variant, one at a time."""
    found: dict[str, list[float]] = {}
    for run in range(repeat):
        for variant, (sender, command) in commands(endpoint, directory, bms_args,
                                                   ["--duration", "30"]).items():
            seen = watch()
            try:
                started = time.time()
                process = procs.start(f"{variant}-{run}", command)
                timeout = 15.0 if sender != "meter" else 20.0
                if seen.wait(sender, timeout):
                    found.setdefault(variant, []).append(seen.first[sender] - started)
                process.terminate()
                process.wait(10)
            finally:
                seen.close()
    return found


def memory_after_ticks(session: zenoh.Session, campus: str, procs: Launcher, endpoint: str,
                       directory: Path, bms_args: list[str]) -> dict[str, tuple[float, float]]:
    """RSS after TICKS ticks, every variant running at once at SCALE."""
    epoch = time.time() + 6.0
    clock = ["--time-scale", repr(SCALE), "--epoch", repr(epoch), "--start",
             "2026-07-15T15:00", "--duration", repr((TICKS + 40) * 5.0)]
    seen = FirstMessage(session, campus)
    try:
        floors = {name: procs.start(name, [PY, "-c", FLOOR % (endpoint, campus),
                                           repr(6.0 + (TICKS + 20) * 5.0 / SCALE), name,
                                           str(directory / f"floor-{index}.rrd")])
                  for index, name in enumerate(FLOORS)}
        running = {v: (s, procs.start(f"{v}-ticks", c))
                   for v, (s, c) in commands(endpoint, directory, bms_args, clock).items()}
        for variant, (sender, _) in running.items():
            if not seen.wait(sender, 6.0 + (TICKS + 15) * 5.0 / SCALE, TICKS + 1):
                raise RuntimeError(f"{variant} did not publish {TICKS} ticks")
        out = {v: rss_mb(p.pid) for v, (_, p) in running.items()}
        out |= {name: rss_mb(p.pid) for name, p in floors.items()}
        return out
    finally:
        seen.close()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=3, help="starts per variant (default 3)")
    parser.add_argument("--keep", type=Path, help="keep logs here")
    args = parser.parse_args()
    base = args.keep or Path(tempfile.mkdtemp(prefix="bench-footprint-"))
    base.mkdir(parents=True, exist_ok=True)
    campus = load_campus()
    print(f"host: {os.cpu_count()} cores, python {sys.version.split()[0]}, load "
          f"{os.getloadavg()[0]:.1f}; logs in {base}")
    as_installed(ROOT)
    imports = {v: import_time(m, args.repeat) for v, m in MODULES.items()}
    mesh = RouterMesh.on_loopback(1)
    endpoint = mesh.endpoints[0]
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", f'["{endpoint}"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    procs = Launcher(base)
    try:
        for name, command in mesh.commands():
            wait_ready(procs.start(name, [*command, "--insecure"], capture=True), 20.0)
        virtual = plan_campus(campus, base, heartbeat_timeout_s=30.0)
        bms = procs.start("bms-B3", bms_command(virtual, "B3", DEFAULT_CAMPUS, 1.0, time.time(),
                                                "2026-07-15T15:00"), capture=True)
        if not ready(bms, 30.0):
            raise RuntimeError(f"the virtual BMS did not start (see {base}/bms-B3.log)")
        bms_args = virtual.agent_arguments("B3")
        session = zenoh.open(conf)
        try:
            starts = start_times(lambda: FirstMessage(session, campus.name), procs, endpoint,
                                 base, bms_args, args.repeat)
            memory = memory_after_ticks(session, campus.name, procs, endpoint, base, bms_args)
        finally:
            session.close()  # type: ignore[no-untyped-call]
    finally:
        procs.stop_all()
    floor_rss = memory["floor"][0]
    print(f"\n{'process':<20}{'import s':>9}{'× floor':>8}{'start → first msg s':>21}"
          f"{f'RSS after {TICKS} ticks MB':>25}{'× floor':>8}{'peak MB':>9}")
    for variant in MODULES:
        rss, peak = memory[variant]
        first = starts.get(variant)
        first_text = "—" if variant in FLOORS else (
            "none" if not first else f"{min(first):.2f} (median {statistics.median(first):.2f})")
        print(f"{variant:<20}{imports[variant]:>9.3f}{imports[variant] / imports['floor']:>8.2f}"
              f"{first_text:>21}{rss:>25.1f}{rss / floor_rss:>8.2f}{peak:>9.1f}")
    with_rerun, in_use, rerun_in_use = (memory[f][0] for f in FLOORS[1:])
    agent, dashboard = memory["agent"][0], memory["agent + dashboard"][0]
    print(f"\nthe agent: {agent / floor_rss:.2f} × floor, {agent / in_use:.2f} × (floor, in use)"
          f"\nthe agent with a dashboard: {dashboard / with_rerun:.2f} × (floor + rerun), "
          f"{dashboard / rerun_in_use:.2f} × (floor + rerun, in use)")
    print("targets (issue 23): agent RSS ≤ 1.4 × floor and import < 0.4 s; with a dashboard "
          "≤ 1.15 × (floor + rerun); start to first state ≤ 1.5 s at real time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
