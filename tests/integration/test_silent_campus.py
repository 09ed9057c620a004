"""A building absent from the start and one that goes silent mid-ramp (issue 20 item 5).

Router, campus meter and five edge agents (the simulated plant) as separate processes on
loopback at 60x, 15:50 to 16:40 of the reference day; the leader follows Scenario A of its own
(300 kW from 16:00, ramp 5 min).  B5's agent never starts (its BMS refused it, say): the meter
lists it *unheard* and the leader counts it at its baseline, delivering nothing.  B3's agent is
SIGKILLed at 16:02, inside the ramp: its liveliness token goes at once, the meter lists it
*silent* (not following, its last reading held) and the leader lets the others carry the rest
of its share at once.  Without either (the meter summing B3's held reading as following and
counting on B5), the campus fell short by B5's share and the rest of B3's until the slow
campus loop caught up.

The campus's reduction is the four live buildings' from their records, B3's held from its
last reading (what the meter sums: the virtual meter cannot know what an uncontrolled
simulated building does), B5's none (at its baseline).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from campus_time import at, hhmm, scenario_schedule
from support import RunningCampus, held_record, processes, start_router

from edge_agent.config.campus import CampusConfig
from edge_agent.net.session import free_port
from leader_console.simulation.kpi import day_of_baseline
from leader_console.simulation.records import assemble, read_record

pytestmark = pytest.mark.integration

SCALE = 60.0  # 83 ms a tick
START, KILL, END = at("15:50"), at("16:02"), at("16:40")
SCENARIO_A = scenario_schedule("A")


def test_the_others_carry_an_absent_and_a_silent_building_from_the_first_ramp(
        tmp_path: Path, campus_config: CampusConfig) -> None:
    began = time.monotonic()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    ids = list(campus_config.ids)
    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        campus = RunningCampus(
            procs, campus_config, tmp_path, SCALE, START, END - START,
            lambda _: ["--connect", endpoint],
            agent_args=lambda b: ["--scenario", "A"] if b == campus_config.leader else [],
            warmup_s=10.0, absent=["B5"])
        campus.clock.sleep_until(KILL)
        procs.children["B3"].kill()
        procs.children["B3"].wait()
        killed_at = campus.clock.campus_time()
        campus.wait(["B0", "B1", "B2", "B4", "meter"], timeout_s=120.0)
        meter_log, leader_log = procs.log("meter"), procs.log("B0")
    assert "unheard (no reading, no token, at baseline): B5" in meter_log, meter_log[-2000:]
    assert "silent (token gone, last reading held, not following): B3; unheard (no reading, " \
        "no token, at baseline): B5" in meter_log, meter_log[-2000:]
    assert "not following, counted by their meter: B3, B5" in leader_log, leader_log[-3000:]

    paths = {b: tmp_path / f"{b}.jsonl" for b in ids if b not in ("B3", "B5")}
    h = campus_config.control.step
    killed = read_record(tmp_path / "B3.jsonl")  # held after the kill, as the meter holds it
    paths["B3"] = held_record(tmp_path / "B3-held.jsonl", killed,
                              killed[-1]["tick"] + round((END - killed[-1]["time_s"]) / h) + 1,
                              step_s=h)
    record = assemble(paths)
    reduction = record.reduction(SCENARIO_A.start_s)
    commitment = np.array([SCENARIO_A.level_at(float(t)) for t in record.time])
    event = record.time >= SCENARIO_A.start_s
    error = reduction[event] - commitment[event]
    rms_pct = 100.0 * float(np.sqrt(np.mean(error**2))) / SCENARIO_A.peak_kw
    plateau = record.time >= SCENARIO_A.start_s + 600.0
    plateau_pct = 100.0 * float(np.mean(reduction[plateau] - commitment[plateau])) / \
        SCENARIO_A.peak_kw
    b3 = record.ids.index("B3")
    by_building = day_of_baseline(record.time, record.power, record.counterfactual,
                                  SCENARIO_A.start_s) - record.power
    print(f"B5 absent, B3 killed at {hhmm(killed_at)}: from 16:00 ({int(event.sum())} ticks) RMS "
          f"{rms_pct:.2f} % of 300 kW, max {float(np.abs(error).max()):.1f} kW; from 16:10 mean "
          f"{plateau_pct:+.2f} %; B3 held at {float(by_building[-1, b3]):.1f} kW; wall "
          f"{time.monotonic() - began:.0f} s")
    assert int(event.sum()) >= 0.95 * (END - SCENARIO_A.start_s) / campus_config.control.step
    # without the silent and unheard lists: RMS 9.66 %, max 54.1 kW, from 16:10 -6.74 %
    assert rms_pct < 3.0
    assert abs(plateau_pct) < 2.0
