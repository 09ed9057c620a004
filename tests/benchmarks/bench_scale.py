"""Scale: ≥ 100 agent processes over ≥ 4 hosts (network namespaces) behind 2 meshed routers.

    sudo .venv/bin/python tests/benchmarks/bench_scale.py                 # 100 agents, ~8 min
    sudo .venv/bin/python tests/benchmarks/bench_scale.py --agents 40 --duration 120

A synthetic campus (``leader_console.simulation.synthetic``: Table 1-like buildings, a random
spanning tree rooted at B0 plus 20 % extra edges) is written as a campus TOML file and run as one
``edge-agent`` process per building, spread round-robin over ``--hosts`` agent namespaces of one
LAN (``deploy/netns_lab.py``), every agent a client of two meshed routers (each in its own
namespace) with the secure profile (``make_certs.py --router`` ×2: mTLS and the access control of N
buildings), the campus meter on an operations host.  The leader follows a small commitment from the
first minute (``--schedule``).  At the stated time scale (default 1: real time, the campus file's 5
s step) it prints:

- late inputs: an in-neighbour's state (or, at the leader, the campus meter) that is not of the
  previous tick when the control update runs, per tick and as % of all inputs (target < 0.1 %);
- router CPU (% of one core, over the run's ticks) and RSS;
- agent RSS (median, max, sum), PSS (the same with shared pages divided among the processes
  that share them: the sum is what they take together) and CPU;
- the host's memory in use (MemTotal − MemAvailable), more than before the start.

No assertions: a report.  Every process is stopped by its PID, every namespace deleted.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[2]

from installed import as_installed  # noqa: E402

from deploy.netns_lab import NetnsLab  # noqa: E402
from edge_agent.cli.lifecycle import stop_by_pid  # noqa: E402
from edge_agent.config.campus import DEFAULT_CAMPUS, load_campus  # noqa: E402
from edge_agent.core.modes import DEFAULT_MODE, get_mode  # noqa: E402
from edge_agent.core.schedule import Change, CommitmentSchedule  # noqa: E402
from leader_console.simulation.records import read_record  # noqa: E402
from leader_console.simulation.simulate import Campus  # noqa: E402
from leader_console.simulation.synthetic import synthetic_campus  # noqa: E402

PY = sys.executable
TICKS_PER_S = 100  # /proc/<pid>/stat clock ticks (USER_HZ)
STARTUP_TICKS = 3


def campus_toml(campus: Campus, base_file: Path) -> str:
    """A campus file of ``campus``'s buildings and graph; ambient, control and sensors are
    ``base_file``'s (the synthetic campus's are the default campus's)."""
    p = campus.params
    lines = ["schema_version = 1", f'name = "{campus.name}"',
             'description = "synthetic campus (simulation/synthetic.py) for bench_scale"',
             f'leader = "{p.ids[campus.graph.leader]}"', ""]
    for i, b in enumerate(p.ids):
        lines += ["[[buildings]]", f'id = "{b}"', f"cop = {p.cop[i]:g}",
                  f'comfort_tolerance = "{p.tolerance[i]:g} degC"',
                  f'setpoint = "{p.setpoint[i]:g} degC"',
                  f'thermal_resistance = "{p.resistance[i]:.6g} degC/kW"',
                  f'thermal_capacitance = "{p.capacitance[i] / 3600.0:.6g} kWh/degC"',
                  f"tcl_count = {int(p.tcl_count[i])}",
                  f'rated_power_per_tcl = "{p.max_power[i] / p.tcl_count[i]:g} kW"',
                  f'ramp_limit = "{p.ramp_limit[i] * 60.0:.6g} kW/min"', ""]
    g = campus.graph
    lines += ["[graph]", "edges = ["] + [
        f'    {{ from = "{p.ids[s]}", to = "{p.ids[t]}" }},'
        for s, t in zip(g.source, g.target, strict=True)] + ["]", ""]
    text = base_file.read_text()
    lines.append(text[text.index("[ambient]"):])
    return "\n".join(lines)


def proc_cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS_PER_S  # utime, stime


def proc_mb(pid: int, file: str, field: str) -> float:
    """``field`` (in kB) of ``/proc/<pid>/<file>``, in MB; NaN if the process is gone."""
    try:
        for line in Path(f"/proc/{pid}/{file}").read_text().splitlines():
            if line.startswith(f"{field}:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def proc_rss_mb(pid: int) -> float:
    return proc_mb(pid, "status", "VmRSS")


def proc_pss_mb(pid: int) -> float:
    """Proportional set size: the process's private pages plus its share of the pages it
    shares (libzenoh, numpy, Python's own), so that the sum over processes is the memory
    they take together; RSS counts every shared page once per process."""
    return proc_mb(pid, "smaps_rollup", "Pss")


def used_mb() -> float:
    """The host's memory in use: MemTotal − MemAvailable."""
    info = {line.split(":")[0]: int(line.split()[1])
            for line in Path("/proc/meminfo").read_text().splitlines()}
    return (info["MemTotal"] - info["MemAvailable"]) / 1024.0


def late_inputs(records: dict[str, list[dict[str, Any]]], campus_loop: bool,
                from_tick: int = 0) -> tuple[int, int, int]:
    """(late, inputs, ticks) from tick ``from_tick`` on: inputs not of the previous tick at the
    update (a neighbour heard nothing from yet counts as late)."""
    late = inputs = 0
    ticks = 0
    for rows in records.values():
        rows = [r for r in rows if r["tick"] >= from_tick]
        ticks = max(ticks, len(rows))
        for row in rows:
            for lag in row["neighbour_lag"].values():
                inputs += 1
                late += lag != 0
            if campus_loop and row["commitment_kw"] is not None:
                inputs += 1
                late += row["meter_lag"] != 0
    return late, inputs, ticks


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", type=int, default=100)
    parser.add_argument("--hosts", type=int, default=4, help="agent namespaces (default 4)")
    parser.add_argument("--time-scale", type=float, default=1.0)
    parser.add_argument("--duration", type=float, default=300.0, metavar="S",
                        help="campus seconds (default 300: 60 ticks of 5 s)")
    parser.add_argument("--warmup", type=float, default=0.0, metavar="S",
                        help="wall seconds between starting the agents and the epoch "
                             "(default: 1.5 s per agent, they start on 2 cores)")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--keep", type=Path, metavar="DIR")
    args = parser.parse_args()
    as_installed(ROOT)  # the agents run from bytecode, as installed
    work = args.keep or Path(tempfile.mkdtemp(prefix="bench-scale-"))
    work.mkdir(parents=True, exist_ok=True)
    campus = synthetic_campus(args.agents, seed=args.seed)
    campus_file = work / "campus.toml"
    campus_file.write_text(campus_toml(campus, DEFAULT_CAMPUS))
    config = load_campus(campus_file)
    ids = list(config.ids)
    hosts = [f"host-{i + 1}" for i in range(args.hosts)]
    mode = get_mode(DEFAULT_MODE)
    warmup = args.warmup or 1.5 * len(ids) + 10.0  # ~1.2 s of CPU each to start
    epoch = time.time() + warmup
    used_before = used_mb()
    start_s = float(epoch)  # the campus clock is the wall clock, from the epoch on
    schedule = CommitmentSchedule(changes=(
        Change(time_s=start_s + 60.0, level_kw=0.02 * float(np.sum(campus.params.max_power)),
               ramp_s=120.0),))
    (work / "schedule.json").write_text(schedule.model_dump_json())
    print(f"{len(ids)} agents ({len(campus.graph.source)} edges) on {args.hosts} hosts, "
          f"2 meshed routers (mTLS + access control), mode {DEFAULT_MODE}, time scale "
          f"{args.time_scale:g} (period {config.control.step / args.time_scale:g} s), "
          f"{args.duration:g} campus s; files in {work}", flush=True)
    with NetnsLab(["router-1", "router-2", *hosts, "ops"], subnet=89) as lab:
        tls = work / "tls"
        subprocess.run([PY, "-m", "deploy.secure.make_certs", "--out",
                        str(tls), "--campus", str(campus_file),
                        "--router", lab.address("router-1"), "--router", lab.address("router-2")],
                       check=True, capture_output=True)
        children: list[tuple[str, subprocess.Popen[bytes]]] = []

        def start(name: str, host: str, command: list[str], pipe: bool = False
                  ) -> subprocess.Popen[bytes]:
            log = (work / f"{name}.log").open("wb")
            process = subprocess.Popen([*lab.prefix(host), *command], stderr=log,
                                       stdout=subprocess.PIPE if pipe else log,
                                       stdin=subprocess.DEVNULL)
            children.append((name, process))
            return process

        try:
            routers = {}
            for name in ("router-1", "router-2"):
                routers[name] = start(name, name, [PY, "-m", "edge_agent.cli.router",
                                                   "--config", str(tls / f"{name}.json5")],
                                      pipe=True)
                ready = routers[name].stdout
                assert ready is not None and ready.readline().startswith(b"READY")
            clock = ["--time-scale", repr(args.time_scale), "--epoch", repr(epoch),
                     "--start", config.calendar.iso(start_s), "--duration",
                     repr(args.duration)]
            start("meter", "ops", [PY, "-m", "edge_agent.cli.meter", "--campus",
                                   str(campus_file), "--config", str(tls / "meter.json5"),
                                   *clock])
            agents = {}
            for i, b in enumerate(ids):
                command = [PY, "-m", "edge_agent.cli.agent", "--campus", str(campus_file),
                           "--building", b, "--mode", DEFAULT_MODE,
                           "--config", str(tls / f"{b}.json5"),
                           "--record", str(work / f"{b}.jsonl"), "--log-level", "warning",
                           *clock]
                if b == config.leader:
                    command += ["--schedule", str(work / "schedule.json")]
                agents[b] = start(b, hosts[i % len(hosts)], command)
            print(f"started {len(ids)} agents; epoch in {epoch - time.time():.0f} s",
                  flush=True)
            time.sleep(max(0.0, epoch - time.time()))
            cpu0 = {n: proc_cpu_s(p.pid) for n, p in routers.items()}
            agent_cpu0 = {b: proc_cpu_s(p.pid) for b, p in agents.items() if p.poll() is None}
            t0 = time.time()
            time.sleep(args.duration / args.time_scale * 0.9)
            window = time.time() - t0
            router_cpu = {n: 100.0 * (proc_cpu_s(p.pid) - cpu0[n]) / window
                          for n, p in routers.items()}
            router_rss = {n: proc_rss_mb(p.pid) for n, p in routers.items()}
            rss = [proc_rss_mb(p.pid) for p in agents.values() if p.poll() is None]
            pss = [proc_pss_mb(p.pid) for p in agents.values() if p.poll() is None]
            router_pss = {n: proc_pss_mb(p.pid) for n, p in routers.items()}
            host_used = used_mb() - used_before
            agent_cpu = [100.0 * (proc_cpu_s(agents[b].pid) - c) / window
                         for b, c in agent_cpu0.items() if agents[b].poll() is None]
            codes = {b: p.wait(timeout=120) for b, p in agents.items()}
        finally:
            stop_by_pid(children, 5.0)
    failed = {b: c for b, c in codes.items() if c != 0}
    records = {b: read_record(work / f"{b}.jsonl") for b in ids
               if (work / f"{b}.jsonl").exists()}
    late, inputs, ticks = late_inputs(records, mode.campus_loop)
    # the first ticks: the last agents started are still declaring their subscriptions
    steady = late_inputs(records, mode.campus_loop, from_tick=STARTUP_TICKS)
    table = [
        ("agents / agent hosts / routers", f"{len(ids)} / {args.hosts} / 2"),
        ("period (wall)", f"{config.control.step / args.time_scale:g} s"),
        ("ticks per agent", f"{ticks}"),
        ("agents exited non-zero", f"{len(failed)} {failed if failed else ''}"),
        ("inputs (in-edges + leader's meter) × ticks", f"{inputs}"),
        ("late inputs", f"{late} ({late / max(ticks, 1):.2f} per tick, "
                        f"{100.0 * late / max(inputs, 1):.3f} % of inputs)"),
        (f"late inputs from tick {STARTUP_TICKS} on",
         f"{steady[0]} of {steady[1]} ({100.0 * steady[0] / max(steady[1], 1):.3f} %)"),
        ("router CPU, % of one core", ", ".join(f"{n} {v:.1f}" for n, v in router_cpu.items())),
        ("router RSS", ", ".join(f"{n} {v:.0f} MB" for n, v in router_rss.items())),
        ("router PSS", ", ".join(f"{n} {v:.0f} MB" for n, v in router_pss.items())),
        ("agent RSS median / max / sum", f"{statistics.median(rss):.0f} / {max(rss):.0f} / "
                                         f"{sum(rss) / 1024:.1f} GB"),
        ("agent PSS median / max / sum", f"{statistics.median(pss):.0f} / {max(pss):.0f} / "
                                         f"{sum(pss) / 1024:.1f} GB"),
        ("host memory in use, more than before the start", f"{host_used / 1024:.1f} GB"),
        ("agent CPU median / max, % of one core", f"{statistics.median(agent_cpu):.2f} / "
                                                  f"{max(agent_cpu):.2f}"),
    ]
    width = max(len(k) for k, _ in table)
    for key, value in table:
        print(f"{key:<{width}}  {value}")
    print(json.dumps({"agents": len(ids), "hosts": args.hosts, "time_scale": args.time_scale,
                      "ticks": ticks, "late": late, "inputs": inputs,
                      "late_pct": 100.0 * late / max(inputs, 1),
                      "late_after_startup": steady[0], "inputs_after_startup": steady[1],
                      "router_cpu_pct": router_cpu,
                      "agent_rss_mb_median": statistics.median(rss),
                      "agent_rss_gb_sum": sum(rss) / 1024, "agent_pss_gb_sum": sum(pss) / 1024,
                      "host_used_gb": host_used / 1024, "failed": failed}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
