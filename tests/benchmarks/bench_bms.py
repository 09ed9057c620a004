"""The cost of driving buildings over BACnet/IP and Modbus TCP on loopback, printed as tables.

    python tests/benchmarks/bench_bms.py              # about 2 minutes
    python tests/benchmarks/bench_bms.py --ticks 200 --window 15   # shorter
    python tests/benchmarks/bench_bms.py --protocol-only           # (i) only, ~20 s

(i) Round trips per tick against one virtual BMS (deploy/virtual_bms/device.py), with plain
bacpypes3/pymodbus clients doing what an agent does every period: read the zone temperature
(BACnet ReadProperty), read the setpoint's priority array (override detection), read the power
(Modbus FC 4, two registers), write the setpoint and the heartbeat at priority 10 (BACnet
WriteProperty).  p50/p99/max per operation, reads and writes separately, and the whole tick.
(ii) CPU (% of one core) per agent of the six-building campus at time scale 60 (12 ticks/s),
``--plant bms`` against the simulated plant, measured in the same run one after the other over
the same window, plus the virtual BMSs' own CPU (the buildings, not the agents' cost).
No assertions: a report, not a test.  Every process is started and stopped by PID.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from pymodbus.client import AsyncModbusTcpClient

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/: the shared helpers
from support import PY, ROOT, Processes, processes, start_router

from deploy.virtual_bms.campus import (
    VIRTUAL_BMS,
    free_udp_port,
    plan_campus,
    ready,
    start_all,
)
from deploy.virtual_bms.clients import BacnetClient, read_float32
from edge_agent.config.campus import load_campus
from edge_agent.net.session import free_port

CLK_TCK = os.sysconf("SC_CLK_TCK")
SCALE = 60.0


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


async def _ticks(bacnet: int, modbus: int, ticks: int) -> dict[str, list[float]]:
    times: dict[str, list[float]] = {k: [] for k in (
        "BACnet read (zone temperature)", "BACnet read (priority array)",
        "Modbus read (power, FC 4)", "BACnet write (setpoint @10)",
        "BACnet write (heartbeat @10)", "whole tick (5 requests)")}
    names = list(times)
    meter = AsyncModbusTcpClient("127.0.0.1", port=modbus)
    await meter.connect()
    try:
        async with BacnetClient(free_udp_port()) as c:
            for k in range(ticks + 10):
                t = [time.perf_counter()]
                await c.read(bacnet, "analog-input,1")
                t.append(time.perf_counter())
                await c.priority_array(bacnet)
                t.append(time.perf_counter())
                await read_float32(meter)
                t.append(time.perf_counter())
                await c.write(bacnet, "analog-value,1", 25.0 + 0.001 * (k % 100), 10)
                t.append(time.perf_counter())
                await c.write(bacnet, "analog-value,2", float(k), 10)
                t.append(time.perf_counter())
                if k >= 10:  # the first ticks warm the caches and connections
                    for i in range(5):
                        times[names[i]].append(t[i + 1] - t[i])
                    times[names[5]].append(t[5] - t[0])
                await asyncio.sleep(0.02)
            await c.write(bacnet, "analog-value,1", None, 10)
    finally:
        meter.close()
    return times


def protocol_round_trips(directory: Path, ticks: int) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    with processes(directory) as procs:
        bacnet, modbus = free_udp_port(), free_port()
        process = procs.start("bms-B3", [*VIRTUAL_BMS, "--building", "B3",
                                         "--bacnet-address", f"127.0.0.1/32:{bacnet}",
                                         "--device-instance", "3003", "--modbus-port",
                                         str(modbus), "--time-scale", "60",
                                         "--epoch", repr(time.time()),
                                          "--start", "16:00"],
                              stdout_pipe=True)
        if not ready(process, 30.0):
            raise RuntimeError(procs.log("bms-B3"))
        times = asyncio.run(_ticks(bacnet, modbus, ticks))
    print(f"\n(i) round trips on loopback, {ticks} ticks against one virtual BMS [ms]")
    print(f"{'operation':>34} {'p50':>7} {'p99':>7} {'max':>7}")
    for name, values in times.items():
        v = np.array(values) * 1e3
        print(f"{name:>34} {np.percentile(v, 50):7.2f} {np.percentile(v, 99):7.2f} "
              f"{v.max():7.2f}")


def campus_cpu(plant: str, directory: Path, window_s: float) -> dict[str, float]:
    """Router, meter and six agents (and six virtual BMSs for ``bms``) at time scale 60;
    CPU of each process over ``window_s`` wall seconds once everything runs."""
    directory.mkdir(parents=True, exist_ok=True)
    campus = load_campus()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    with processes(directory) as procs:
        start_router(procs, [endpoint])
        warmup = 14.0
        epoch = time.time() + warmup
        common = ["--time-scale", repr(SCALE), "--epoch", repr(epoch), "--start", "15:45",
                  "--duration", repr((window_s + 20.0) * SCALE)]
        extra: dict[str, list[str]] = {b: [] for b in campus.ids}
        if plant == "bms":
            virtual = plan_campus(campus, directory, heartbeat_timeout_s=10.0)
            start_all(virtual, lambda name, command: _piped(procs, name, command),
                      ROOT / "deploy" / "campus.toml", SCALE, epoch, "15:45")
            extra = {b: virtual.agent_arguments(b) for b in campus.ids}
        procs.start("meter", [PY, "-m", "edge_agent.cli.meter", *common,
                              "--zenoh-mode", "client", "--connect", endpoint])
        for b in campus.ids:
            command = [PY, "-m", "edge_agent.cli.agent", *common, "--building", b, "--zenoh-mode",
                       "client", "--connect", endpoint, *extra[b]]
            if b == campus.leader:
                command += ["--scenario", "A"]
            procs.start(b, command)
        time.sleep(max(0.0, epoch - time.time()) + 3.0)
        for name, p in procs.children.items():
            if p.poll() is not None:
                raise RuntimeError(f"{name} exited with {p.returncode}:\n{procs.log(name)}")
        pids = {name: p.pid for name, p in procs.children.items()}
        before = {name: cpu_s(pid) for name, pid in pids.items()}
        t0 = time.monotonic()
        time.sleep(window_s)
        after = {name: cpu_s(pid) for name, pid in pids.items()}
        elapsed = time.monotonic() - t0
    pct = {name: 100.0 * (after[name] - before[name]) / elapsed for name in pids}
    agents = [pct[b] for b in campus.ids]
    bmss = [pct[f"bms-{b}"] for b in campus.ids] if plant == "bms" else [float("nan")]
    return {"agent_mean": float(np.mean(agents)), "agent_max": float(np.max(agents)),
            "bms_mean": float(np.mean(bmss)), "router": pct["router"], "meter": pct["meter"]}


def _piped(procs: Processes, name: str, command: list[str]) -> subprocess.Popen[bytes]:
    return procs.start(name, command, stdout_pipe=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ticks", type=int, default=500)
    parser.add_argument("--window", type=float, default=30.0, metavar="S",
                        help="wall seconds of CPU measurement per campus")
    parser.add_argument("--protocol-only", action="store_true")
    parser.add_argument("--keep", type=Path, help="keep logs here")
    args = parser.parse_args()
    base = args.keep or Path(tempfile.mkdtemp(prefix="bench-bms-"))
    base.mkdir(parents=True, exist_ok=True)
    print(f"host: {os.cpu_count()} cores, python {sys.version.split()[0]}; logs in {base}")
    protocol_round_trips(base / "protocol", args.ticks)
    if args.protocol_only:
        return 0
    rows = {plant: campus_cpu(plant, base / plant, args.window)
            for plant in ("simulated", "bms")}
    ticks_per_s = SCALE / 5.0
    print(f"\n(ii) CPU per process, % of one core, six agents at time scale {SCALE:g} "
          f"({ticks_per_s:g} ticks/s), {args.window:g} s window each")
    print(f"{'plant':>10} {'agent mean':>11} {'agent max':>10} {'ms/tick':>8} "
          f"{'virtual BMS':>12} {'router':>7} {'meter':>6}")
    for plant, r in rows.items():
        print(f"{plant:>10} {r['agent_mean']:11.2f} {r['agent_max']:10.2f} "
              f"{10.0 * r['agent_mean'] / ticks_per_s:8.2f} {r['bms_mean']:12.2f} "
              f"{r['router']:7.2f} {r['meter']:6.2f}")
    extra = rows["bms"]["agent_mean"] - rows["simulated"]["agent_mean"]
    print(f"extra CPU per agent of --plant bms: {extra:+.2f} % of a core at {ticks_per_s:g} "
          f"ticks/s = {10.0 * extra / ticks_per_s:+.2f} ms per tick "
          f"(ratio {rows['bms']['agent_mean'] / rows['simulated']['agent_mean']:.2f}); at the "
          f"campus file's 5 s period that is {extra / ticks_per_s / 5.0:+.3f} % of a core")
    return 0


if __name__ == "__main__":
    sys.exit(main())
