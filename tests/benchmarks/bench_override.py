"""An operator overrides one building mid-event over the virtual BMS: what the campus delivers.

    python tests/benchmarks/bench_override.py                   # B1 on its own setpoint, ~2.5 min
    python tests/benchmarks/bench_override.py --building B3 --hold

Router, campus meter, six virtual BMSes (BACnet/IP and Modbus TCP on loopback) and six agents
(``--plant bms``, mode meter-campus), Scenario A at 30x, campus 15:57-16:59.  An operator's
workstation (a BACnet client) writes priority 8 on one building's setpoint from 16:20 to 16:34:
its own setpoint (default; the building returns to its baseline) or, with ``--hold``, where DR
had it.  Overriding B1 also cuts B3 off (B1 is its only in-neighbour): both stop following, the
others carry their shares, and both catch up on the others' comfort after the release.

Prints the campus reduction's error against the 300 kW commitment (RMS, maximum, mean) over
the event from its first ramp, before, during and after the override.  No assertions: a
report (issue 20 item 5's check: within 3 % from the first ramp on).
"""

from __future__ import annotations

import argparse
import asyncio
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/: the shared helpers
from campus_time import at, scenario_schedule
from operator_workstation import Override, override, start_bms_campus
from support import processes, run_campus

from deploy.virtual_bms.campus import free_udp_port
from deploy.virtual_bms.clients import BacnetClient
from edge_agent.config.campus import load_campus

SCALE = 30.0
WINDOW = (at("15:57"), at("16:59"))
ON, OFF = at("16:20"), at("16:34")
WARMUP_S = 20.0
HEARTBEAT_S = 4.0


def run(building: str, hold: bool, work: Path) -> Any:
    """One campus run with the override; its record."""
    campus = load_campus()
    seen: dict[str, Any] = {}
    errors: list[BaseException] = []
    with processes(work) as procs:
        bms = start_bms_campus(procs, campus, work, SCALE, WINDOW[0], HEARTBEAT_S, WARMUP_S)
        clock, virtual = bms.clock, bms.virtual
        port = virtual.endpoints[building].bacnet_port

        async def operator() -> None:
            async with BacnetClient(free_udp_port()) as c:
                await override(c, clock, port, Override(building, ON, OFF, hold), seen)

        def script() -> None:
            try:
                asyncio.run(operator())
            except BaseException as exc:  # reported after the run
                errors.append(exc)

        thread = threading.Thread(target=script, daemon=True)
        thread.start()
        result = run_campus(procs, campus, work, "meter-campus", SCALE, lambda _: bms.endpoint,
                            epoch=bms.epoch, agent_args=virtual.agent_arguments, timeout_s=300.0,
                            window=WINDOW)
        thread.join(30.0)
    if errors:
        raise SystemExit(f"bench_override: the operator's writes failed: {errors[0]}")
    return result.record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--building", default="B1", help="the building overridden (B1)")
    parser.add_argument("--hold", action="store_true",
                        help="hold the setpoint where DR had it (default: its own setpoint)")
    parser.add_argument("--keep", type=Path, help="keep the records and logs here")
    args = parser.parse_args()
    schedule = scenario_schedule("A")
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        began = time.monotonic()
        record = run(args.building, args.hold, work)
        wall = time.monotonic() - began
    reduction = record.reduction(schedule.start_s)
    commitment = np.array([schedule.level_at(float(t)) for t in record.time])
    kind = "held where DR had it" if args.hold else "its own setpoint"
    print(f"\noverride at 8 on {args.building} ({kind}) 16:20-16:34, Scenario A over the "
          f"virtual BMS at {SCALE:g}x ({wall:.0f} s wall); error of the campus reduction "
          f"against the commitment, % of {schedule.peak_kw:g} kW\n")
    print("| window | ticks | RMS % | max kW | mean % |\n|---|---|---|---|---|")
    for name, lo, hi in (("from the first ramp", schedule.start_s, WINDOW[1]),
                         ("before the override", schedule.start_s, ON),
                         ("the override", ON, OFF), ("after the release", OFF, WINDOW[1])):
        span = (record.time >= lo) & (record.time < hi)
        error = reduction[span] - commitment[span]
        print(f"| {name} 16:{int((lo - at('16:00')) // 60):02d}-"
              f"16:{int((hi - at('16:00')) // 60):02d} | {int(span.sum())} | "
              f"{100 * np.sqrt(np.mean(error**2)) / schedule.peak_kw:.2f} | "
              f"{np.abs(error).max():.1f} | {100 * error.mean() / schedule.peak_kw:+.2f} |")


if __name__ == "__main__":
    main()
