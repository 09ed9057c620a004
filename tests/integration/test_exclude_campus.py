"""B3 sits the event out (issue 22 item 4): ``leader-console exclude`` on a running campus.

Router, campus meter and six edge agents (the simulated plant) run as separate processes on
loopback at 100x, from 15:00 to 17:05 of the reference day; the leader follows Scenario A of
its own (``--scenario A``: 300 kW from 16:00 to 17:00).  Before the event the manager types

  exclude B3 --on 2026-07-15 --reason exams

(v1: the leader's plan, previewed without B3; 60 campus minutes, 36 s, for it: on this shared
host at load 19-30 one console command took up to 31 s of wall time, and two did not fit in
55 minutes, so a ``start`` after ``exclude``, which carries the log's exclusions through the
same commit, is not run over processes here: DecisionLog.exclusions is unit-tested).  Then
``status --json`` mid-event shows B3 excluded (its own state says so), and
over the plateau the other five deliver the 300 kW within 2 % RMS while B3's power is its
baseline and it never follows.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from campus_time import at, iso
from support import PY, console_runner, processes, start_router

from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import DEFAULT_CAMPUS, load_campus
from edge_agent.core.modes import DEFAULT_MODE
from edge_agent.net.session import free_port
from leader_console.simulation.kpi import day_of_baseline
from leader_console.simulation.records import assemble

pytestmark = pytest.mark.integration

SCALE = 100.0  # 50 ms a tick: on a shared, loaded 2-core host 200x left most inputs late
START, END = at("15:00"), at("17:05")
WARMUP_S = 10.0  # wall s before the epoch: eight processes import zenoh and numpy
PLATEAU = (at("16:10"), at("17:00"))


def test_b3_excluded_on_the_event_day_the_others_carry_it(tmp_path: Path) -> None:
    began = time.monotonic()
    config = load_campus()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log_path = tmp_path / "decisions.jsonl"
    clock = CampusClock(epoch=time.time() + WARMUP_S, origin_s=START, time_scale=SCALE)
    common = ["--time-scale", repr(SCALE), "--epoch", repr(clock.epoch),
              "--start", iso(START), "--duration", repr(END - START),
              "--campus", str(DEFAULT_CAMPUS)]
    zenoh = ["--zenoh-mode", "client", "--connect", endpoint]

    console = console_runner(log_path, zenoh)

    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        procs.start("meter", [PY, "-m", "edge_agent.cli.meter", *common, *zenoh])
        for building in config.ids:
            procs.start(building, [PY, "-m", "edge_agent.cli.agent", *common, "--building",
                                   building, "--mode", DEFAULT_MODE, *zenoh,
                                   "--record", str(tmp_path / f"{building}.jsonl"),
                                   *(["--scenario", "A"] if building == config.leader else [])])
        clock.sleep_until(at("15:01"))
        ran = console("exclude", "B3", "--on", "2026-07-15", "--reason", "exams", "--yes")
        assert ran.returncode == 0, ran.stdout + ran.stderr
        assert "plan v1 accepted by B0: 2026-07-15 16:00 PDT → 300 kW" in ran.stdout, ran.stdout
        assert "B3 2026-07-15 (exams)" in ran.stdout
        assert "excluded   B3 excluded" in ran.stdout  # the preview ran without it
        assert time.time() < clock.wall_time(at("16:00")), "committed after the event began"

        clock.sleep_until(at("16:30"))
        status = console("status", "--json")
        assert status.returncode == 0, status.stderr
        view: dict[str, Any] = json.loads(status.stdout)
        rows = {b["building"]: b for b in view["buildings"]}
        assert rows["B3"]["excluded"] and not rows["B3"]["following"]
        assert not any(rows[b]["excluded"] for b in rows if b != "B3")
        assert view["exclusions"] == ["B3 2026-07-15 (exams)"]
        assert view["plan_version"] == 1 and abs(view["commitment_kw"] - 300.0) < 1e-6
        procs.wait_ok([*config.ids, "meter"], 120.0)
    assert "excluded today: not following" in procs.log("B3")

    record = assemble({b: tmp_path / f"{b}.jsonl" for b in config.ids})
    t = record.time
    baseline = day_of_baseline(t, record.power, record.counterfactual, at("16:00"))
    reduction = baseline - record.power
    plateau = (t >= PLATEAU[0]) & (t < PLATEAU[1])
    others = [i for i, b in enumerate(config.ids) if b != "B3"]
    delivered = reduction[plateau][:, others].sum(axis=1)
    rms_pct = 100.0 * float(np.sqrt(np.mean((delivered - 300.0) ** 2))) / 300.0
    b3 = config.ids.index("B3")
    b3_rows = [json.loads(line) for line in (tmp_path / "B3.jsonl").read_text().splitlines()]
    in_event = [r for r in b3_rows if at("16:00") <= r["time_s"] < at("17:04")]
    off_baseline = max(abs(r["power_kw"] - r["counterfactual_kw"]) for r in in_event)
    print(f"five deliver {delivered.mean():.1f} kW, RMS {rms_pct:.2f} % of 300 kW; B3 within "
          f"{off_baseline:.3f} kW of its baseline; B3 reduction on the plateau "
          f"{reduction[plateau][:, b3].mean():+.2f} kW; wall {time.monotonic() - began:.0f} s")
    assert rms_pct < 2.0
    assert off_baseline < 0.5  # its setpoint held: the model's baseline, no shed
    assert all(r["following"] == 0.0 and r["commitment_kw"] is None for r in in_event)
    assert len(in_event) >= 0.95 * (at("17:04") - at("16:00")) / config.control.step
