"""The facility manager drives the local multi-process campus with the console commands.

Router, campus meter and six edge agents run as separate processes on loopback with an
accelerated clock and no plan; every event is committed, revised and extended with
``leader-console`` processes, exactly as a manager would type them:

  Scenario C  start 300 kW 16:00 for 2 h, then extend --add 200kW --at 17:00
  Scenario B  start 300 kW 18:45 for 1 h, then revise --to 100kW --at 18:47

(Scenario A, a plain start, is what Scenario C begins with.)  Scenario B starts 45 min after
Scenario C ends: C has no recovery, and its rebound lasts about 25 min, while B's day-of
baseline is adjusted over the 10 min before B (a rebound's tail there shifted it by 7 kW).
The campus file is the embedded one with the ambient held at 30 °C all evening, so that the
events fit in one run (with the real evening's cooling, a late 300 kW event can be above the
ceiling and is refused, as it should be).

Also: an infeasible request is refused with the ceiling and the binding building named, even
with --yes; killing a console mid-event does not stop the event, and a new console shows the
active plan. The delivered reduction is checked against each accepted plan.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from campus_time import at, iso
from support import PY, hot_evening, processes, start_router

from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import load_campus
from edge_agent.core.modes import DEFAULT_MODE
from edge_agent.net.session import free_port
from leader_console.decisions.log import DecisionLog
from leader_console.simulation.kpi import commitment_tracking, day_of_baseline
from leader_console.simulation.records import assemble

pytestmark = pytest.mark.integration

SCALE = 200.0
START, END = at("15:15"), at("20:00")


def test_console_drives_scenarios_a_b_c(tmp_path: Path) -> None:
    campus_file = hot_evening(tmp_path)
    campus_config = load_campus(campus_file)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log_path = tmp_path / "decisions.jsonl"
    clock = CampusClock(epoch=time.time() + 6.0, origin_s=START, time_scale=SCALE)
    common = ["--time-scale", repr(SCALE), "--epoch", repr(clock.epoch),
              "--start", iso(START), "--duration", repr(END - START),
              "--campus", str(campus_file)]
    zenoh = ["--zenoh-mode", "client", "--connect", endpoint]

    def console(*args: str, timeout: float = 60.0, online: bool = True
                ) -> subprocess.CompletedProcess[str]:
        return subprocess.run([PY, "-m", "leader_console.cli", *args, "--log", str(log_path),
                               "--campus", str(campus_file), *(zenoh if online else [])],
                              capture_output=True, text=True, timeout=timeout,
                              stdin=subprocess.DEVNULL)

    def until(clock_text: str) -> None:
        clock.sleep_until(at(clock_text))

    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        procs.start("meter", [PY, "-m", "edge_agent.cli.meter", *common, *zenoh])
        for building in campus_config.ids:
            procs.start(building, [PY, "-m", "edge_agent.cli.agent", *common, "--building",
                                   building, "--mode", DEFAULT_MODE, *zenoh,
                                   "--record", str(tmp_path / f"{building}.jsonl")])
        until("15:16")

        refused = console("start", "--no-recovery",  # back-to-back events: no recovery between
                          "--reduce", "700kW", "--start", "16:00", "--for", "1h",
                          "--yes")
        assert refused.returncode == 3, refused
        assert "ceiling" in refused.stderr and "B1" in refused.stderr
        assert "--override-ceiling" in refused.stderr
        assert not log_path.exists()  # nothing decided, nothing published

        ran = console("start", "--no-recovery", "--reduce", "300kW", "--start", "16:00",
                      "--for", "2h", "--yes")
        assert ran.returncode == 0, ran.stdout + ran.stderr
        assert "plan v1 accepted" in ran.stdout
        ran = console("extend", "--add", "200kW", "--at", "17:00", "--yes")
        assert ran.returncode == 0, ran.stdout + ran.stderr
        assert "plan v2 accepted" in ran.stdout
        ran = console("resend")  # what a restarted leader would need; this one already has it
        assert ran.returncode == 0 and "plan v2 followed" in ran.stdout, ran.stderr

        # a console watching the event is killed mid-event; the event goes on
        until("16:30")
        watcher = procs.start("watch", [PY, "-m", "leader_console.cli", "status", "--watch",
                                        "--log", str(log_path), "--campus", str(campus_file),
                                        *zenoh])
        time.sleep(2.0)
        watcher.send_signal(signal.SIGKILL)
        watcher.wait(5)
        until("17:30")
        status = console("status", "--json")
        assert status.returncode == 0, status.stderr
        view: dict[str, Any] = json.loads(status.stdout)
        assert view["plan_version"] == 2 and view["active_plan"]["plan_version"] == 2
        assert abs(view["commitment_kw"] - 500.0) < 1e-6
        assert all(b["alive"] for b in view["buildings"])

        until("18:10")
        ran = console("start", "--no-recovery", "--reduce", "300kW", "--start", "18:45",
                      "--for", "1h", "--yes")
        assert ran.returncode == 0, ran.stdout + ran.stderr
        ran = console("revise", "--to", "100kW", "--at", "18:47", "--yes")
        assert ran.returncode == 0, ran.stdout + ran.stderr
        assert "plan v4 accepted" in ran.stdout

        for building in campus_config.ids:
            assert procs.children[building].wait(120) == 0, procs.log(building)[-2000:]
        history = console("history", "--json", online=False)
        assert history.returncode == 0, history.stderr
    decisions = json.loads(history.stdout)
    assert [d["plan_version"] for d in decisions if d["acknowledged"]] == [1, 2, 3, 4]
    assert {d["action"] for d in decisions} == {"start", "extend", "revise"}

    record = assemble({b: tmp_path / f"{b}.jsonl" for b in campus_config.ids})
    accepted = {d.plan_version: d.schedule for d in DecisionLog(log_path).read()[0]}
    t = record.time
    for version, window in ((2, ("15:15", "18:20")), (4, ("18:35", "20:00"))):
        schedule = accepted[version]
        inside = (t >= at(window[0])) & (t < at(window[1]))
        baseline = day_of_baseline(t, record.power, record.counterfactual, schedule.start_s)
        reduction = (baseline - record.power).sum(axis=1)
        kpis = commitment_tracking(t[inside], reduction[inside], schedule)
        print(version, schedule.describe(), kpis)
        assert kpis.rms_error_pct < 2.0, (version, kpis)
        if version == 2:  # the second stage of Scenario C adds its 200 kW
            stage = (t >= at("17:15")) & (t < at("18:00"))
            assert np.abs(reduction[stage] - 500.0).max() < 10.0
        if version == 4:  # the revision of Scenario B takes effect
            stage = (t >= at("19:00")) & (t < at("19:45"))
            assert np.abs(reduction[stage] - 100.0).max() < 5.0
