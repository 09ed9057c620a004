"""Runtime of the edge agents as separate processes over Zenoh on this host, printed as tables.

    python tests/benchmarks/bench_runtime.py           # about 6 minutes
    python tests/benchmarks/bench_runtime.py --quick   # about 2 minutes, fewer agents

(i) Latency on loopback: a neighbour's publication → the message validated in the receiving
agent's inbox, ready for its control update (p50/p99/max over every in-edge of the 6-building
campus), and tick → the agent's own state published (wake-up jitter + one control update).
By design (determinism, docs/keys.md) the control update of tick k uses the tick k − 1 states,
so the end-to-end lag is one period plus the latency reported here.
(ii) CPU (% of one core) and RSS per agent at the campus file's rate (5 s, real time), at 1 Hz
(time scale 5) and at time scale 60 (12 Hz).
(iii) How many agents one host carries at 1 Hz and at time scale 60: a campus of N copies of
Table 1's buildings (binary-tree graph, every agent a zenoh client of one router), N bounded;
"carried" means under 1 % stale inputs (a neighbour's state of the previous tick missing at
the update) and tick lateness p99 under one period.
No assertions: a report, not a test.  Every process is started and stopped by PID.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from edge_agent.cli.lifecycle import stop_by_pid
from edge_agent.net.session import free_port

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
CLK_TCK = os.sysconf("SC_CLK_TCK")
PAGE = os.sysconf("SC_PAGE_SIZE")



def campus_file(n: int, directory: Path) -> Path:
    """N copies of Table 1's six buildings; B_i hears B_(i-1)//2 (a binary tree from B0)."""
    text = (ROOT / "deploy" / "campus.toml").read_text()
    blocks = re.findall(r"\[\[buildings\]\]\n(.*?)(?=\n\[)", text, flags=re.S)
    head = text.split("[[buildings]]", 1)[0].replace('name = "ucr-campus"',
                                                     f'name = "bench-{n}"')
    tail = text[text.index("[ambient]"):]
    parts = [head]
    for i in range(n):
        body = re.sub(r'id = "B\d+"', f'id = "B{i}"', blocks[i % len(blocks)].strip())
        parts.append(f"[[buildings]]\n{body}\n")
    edges = ",\n".join(f'    {{ from = "B{(i - 1) // 2}", to = "B{i}" }}' for i in range(1, n))
    parts.append(f'[graph]\nedges = [\n{edges},\n]\n\n' if n > 1 else "")
    parts.append(tail)
    path = directory / f"campus-{n}.toml"
    path.write_text("\n".join(parts))
    return path


@dataclass
class Sample:
    cpu_s: float
    rss_kb: float


def proc_sample(pid: int) -> Sample:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / CLK_TCK
    rss = int(fields[21]) * PAGE / 1024
    return Sample(cpu, rss)


class Run:
    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self.children: dict[str, subprocess.Popen[bytes]] = {}

    def start(self, name: str, command: list[str], stdout_pipe: bool = False
              ) -> subprocess.Popen[bytes]:
        log = (self.directory / f"{name}.log").open("wb")
        process = subprocess.Popen(command, stderr=log,
                                   stdout=subprocess.PIPE if stdout_pipe else log,
                                   stdin=subprocess.DEVNULL, cwd=ROOT)
        self.children[name] = process
        return process

    def stop(self) -> None:
        stop_by_pid(list(self.children.items()), grace_s=5.0)

    def summary(self, name: str) -> dict[str, Any] | None:
        for line in (self.directory / f"{name}.log").read_text(errors="replace").splitlines():
            if " summary " in line:
                return dict(json.loads(line.split(" summary ", 1)[1]))
        return None


def run_agents(n: int, time_scale: float, window_s: float, directory: Path,
               start_gap_s: float = 0.15) -> dict[str, Any]:
    """N agents (mode "meter": no meter process) of a campus of N buildings, measured over
    ``window_s`` wall seconds once every agent runs."""
    directory.mkdir(parents=True, exist_ok=True)
    campus = campus_file(n, directory)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    run = Run(directory)
    try:
        router = run.start("router", [PY, "-m", "edge_agent.cli.router", "--listen",
                                      endpoint, "--log-level", "warning"], stdout_pipe=True)
        assert router.stdout is not None
        ready: list[bytes] = []
        reader = threading.Thread(target=lambda: ready.append(router.stdout.readline()  # type: ignore[union-attr]
                                                              ), daemon=True)
        reader.start()
        reader.join(20)
        if not ready or not ready[0].startswith(b"READY"):
            raise RuntimeError("router did not start")
        # processes start staggered (imports cost ~1 s of CPU each); the epoch is after all
        warmup = 3.0 + n * max(start_gap_s, 0.6)
        epoch = time.time() + warmup
        for i in range(n):
            building = f"B{i}"
            command = [PY, "-m", "edge_agent.cli.agent", "--campus", str(campus), "--building",
                       building, "--mode", "meter", "--time-scale", repr(time_scale),
                       "--epoch", repr(epoch), "--start", "16:00", "--connect", endpoint,
                       "--record", str(directory / f"{building}.jsonl")]
            if i == 0:
                command += ["--scenario", "A"]
            run.start(building, command)
            time.sleep(start_gap_s)
        time.sleep(max(0.0, epoch - time.time()) + 2.0)
        pids = {name: p.pid for name, p in run.children.items()}
        before = {name: proc_sample(pid) for name, pid in pids.items()}
        t0 = time.monotonic()
        time.sleep(window_s)
        after = {name: proc_sample(pid) for name, pid in pids.items()}
        elapsed = time.monotonic() - t0
    finally:
        run.stop()
    agents = [f"B{i}" for i in range(n)]
    cpu = np.array([(after[a].cpu_s - before[a].cpu_s) / elapsed * 100 for a in agents])
    rss = np.array([after[a].rss_kb / 1024 for a in agents])
    router_cpu = (after["router"].cpu_s - before["router"].cpu_s) / elapsed * 100
    period = 5.0 / time_scale
    lateness: list[float] = []
    stale = inputs = ticks = 0
    for a in agents:
        rows = [json.loads(line) for line in
                (directory / f"{a}.jsonl").read_text().splitlines() if line.strip()]
        for row in rows[2:]:  # skip the first ticks (connections settling)
            ticks += 1
            lags = list(row["neighbour_lag"].values())
            inputs += len(lags)
            stale += sum(1 for v in lags if v != 0)
            wall = epoch + (row["time_s"] - 16 * 3600.0) / time_scale
            lateness.append(row["update_wall_s"] - wall)
    # per-message latencies are summarised by each agent: median of p50s, max of p99s
    latency_rows = [run.summary(a) for a in agents]
    p50 = [s["latency_ms"]["p50"] for s in latency_rows if s and s["latency_ms"]["n"]]
    p99 = [s["latency_ms"]["p99"] for s in latency_rows if s and s["latency_ms"]["n"]]
    worst = [s["latency_ms"]["max"] for s in latency_rows if s and s["latency_ms"]["n"]]
    late = np.array(lateness) * 1e3
    return {
        "n": n, "time_scale": time_scale, "period_ms": period * 1e3, "window_s": elapsed,
        "cpu_pct_mean": float(cpu.mean()), "cpu_pct_max": float(cpu.max()),
        "cpu_pct_total": float(cpu.sum() + router_cpu), "router_cpu_pct": router_cpu,
        "rss_mb_mean": float(rss.mean()), "rss_mb_max": float(rss.max()),
        "latency_p50_ms": float(np.median(p50)) if p50 else float("nan"),
        "latency_p99_ms": float(np.max(p99)) if p99 else float("nan"),
        "latency_max_ms": float(np.max(worst)) if worst else float("nan"),
        "tick_p50_ms": float(np.percentile(late, 50)) if late.size else float("nan"),
        "tick_p99_ms": float(np.percentile(late, 99)) if late.size else float("nan"),
        "stale_pct": 100.0 * stale / inputs if inputs else float("nan"), "ticks": ticks,
    }


def carried(result: dict[str, Any]) -> bool:
    return bool(result["stale_pct"] < 1.0 and result["tick_p99_ms"] < result["period_ms"])


def sleep_jitter(period_s: float = 0.025, count: int = 200) -> tuple[float, float]:
    """Overshoot of a bare time.sleep on this host (p50, p99 ms): the floor of tick lateness."""
    overshoot = []
    for _ in range(count):
        start = time.perf_counter()
        time.sleep(period_s)
        overshoot.append(time.perf_counter() - start - period_s)
    values = np.array(overshoot) * 1e3
    return float(np.percentile(values, 50)), float(np.percentile(values, 99))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--keep", type=Path, help="keep logs and records here")
    parser.add_argument("--part", choices=["all", "latency", "capacity"], default="all")
    parser.add_argument("--scales", default="5,60", help="time scales of part (iii)")
    args = parser.parse_args()
    base = args.keep or Path(tempfile.mkdtemp(prefix="bench-runtime-"))
    quick = args.quick
    print(f"host: {os.cpu_count()} cores, python {sys.version.split()[0]}; logs in {base}")
    jitter = sleep_jitter()
    print(f"bare time.sleep(25 ms) overshoot on this host: p50 {jitter[0]:.2f} ms, "
          f"p99 {jitter[1]:.2f} ms (the floor of every figure below)\n")

    if args.part in ("all", "latency"):
        latency_table(base, quick)
    if args.part in ("all", "capacity"):
        capacity_table(base, quick, [float(v) for v in args.scales.split(",")])
    print("\nCPU capacity estimate: agents per host ≈ 200 % / (CPU % per agent) on 2 cores; "
          "memory: 24 GB / RSS per agent.")
    return 0


def latency_table(base: Path, quick: bool) -> None:
    print("(i) latency and (ii) CPU/RSS, 6-building campus (tree graph), one router, loopback")
    header = (f"{'rate':>22} {'pub→inbox p50/p99/max ms':>26} {'tick→published p50/p99 ms':>26} "
              f"{'CPU %/agent':>12} {'RSS MB':>7} {'stale %':>8}")
    print(header)
    for label, scale, window in (("5 s real time", 1.0, 30.0 if quick else 60.0),
                                 ("1 Hz (scale 5)", 5.0, 20.0 if quick else 40.0),
                                 ("12 Hz (scale 60)", 60.0, 15.0 if quick else 30.0)):
        r = run_agents(6, scale, window, base / f"six-{scale:g}")
        print(f"{label:>22} {r['latency_p50_ms']:8.2f}/{r['latency_p99_ms']:6.2f}/"
              f"{r['latency_max_ms']:6.1f}      {r['tick_p50_ms']:8.2f}/{r['tick_p99_ms']:7.2f}"
              f"      {r['cpu_pct_mean']:10.2f} {r['rss_mb_mean']:7.1f} {r['stale_pct']:8.2f}",
              flush=True)


def capacity_table(base: Path, quick: bool, scales: list[float]) -> None:
    print("\n(iii) agents on this host (one process each, all zenoh clients of one router)")
    print(f"{'rate':>18} {'N':>4} {'CPU % total':>12} {'CPU %/agent':>12} {'RSS MB/agent':>13} "
          f"{'tick p99 ms':>12} {'stale %':>8} {'carried':>8}")
    plans = ((5.0, (12, 24) if quick else (12, 24, 50, 100)),
             (60.0, (6, 12) if quick else (6, 12, 24, 50)))
    for scale, sizes in plans:
        if scale not in scales:
            continue
        label = "1 Hz (scale 5)" if scale == 5.0 else "scale 60 (12 Hz)"
        for n in sizes:
            r = run_agents(n, scale, 15.0 if quick else 25.0, base / f"n{n}-{scale:g}")
            print(f"{label:>18} {n:4d} {r['cpu_pct_total']:12.1f} {r['cpu_pct_mean']:12.2f} "
                  f"{r['rss_mb_mean']:13.1f} {r['tick_p99_ms']:12.2f} {r['stale_pct']:8.2f} "
                  f"{'yes' if carried(r) else 'no':>8}", flush=True)
            if not carried(r):
                break


if __name__ == "__main__":
    sys.exit(main())
