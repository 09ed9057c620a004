"""Issue 19, midnight: an accelerated campus runs across local midnight, 23:20 to 00:40.

Router, campus meter (writing its history) and six agents run as processes on a virtual UTC
clock from 2026-07-15 23:20 PDT; as soon as the leader is up the manager commits ``start
--reduce 200kW --start 00:05 --for 20min``, which is the next 00:05: of 2026-07-16.  The plan
is delivered within 1 % RMS, the records' ticks and times run on through midnight without
reset, and the meter history holds the intervals of both dates under their own local dates,
the dispatched ones on the 16th.  (A hot night: the campus file's ambient is 30 °C all day, or
there is nothing to shed at midnight.)
"""

from __future__ import annotations

import datetime as dt
import json
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from campus_time import CALENDAR, at, iso
from support import PY, hot_evening, processes, start_router

from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import load_campus
from edge_agent.meter.history import MeterHistory
from edge_agent.net.session import free_port
from leader_console.decisions.log import DecisionLog
from leader_console.simulation.kpi import commitment_tracking, day_of_baseline
from leader_console.simulation.records import assemble

pytestmark = pytest.mark.integration

SCALE = 100.0
DAY, NEXT_DAY = dt.date(2026, 7, 15), dt.date(2026, 7, 16)
START, END = at("23:20", DAY), at("00:40", NEXT_DAY)  # 30 min for processes to start


def test_a_plan_for_just_after_midnight(tmp_path: Path) -> None:
    campus_file = hot_evening(tmp_path)
    campus = load_campus(campus_file)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    log_path, history_path = tmp_path / "decisions.jsonl", tmp_path / "history.sqlite"
    clock = CampusClock(epoch=time.time() + 8.0, origin_s=START, time_scale=SCALE)
    common = ["--time-scale", repr(SCALE), "--epoch", repr(clock.epoch), "--start", iso(START),
              "--duration", repr(END - START), "--campus", str(campus_file)]
    zenoh = ["--zenoh-mode", "client", "--connect", endpoint]
    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        procs.start("meter", [PY, "-m", "edge_agent.cli.meter", *common, *zenoh,
                              "--history", str(history_path)])
        for building in campus.ids:
            procs.start(building, [PY, "-m", "edge_agent.cli.agent", *common, "--building",
                                   building, *zenoh,
                                   "--record", str(tmp_path / f"{building}.jsonl")])
        ran = subprocess.run([PY, "-m", "leader_console.cli", "start", "--no-recovery",
                              "--reduce", "200kW", "--start", "00:05", "--for", "20min",
                              "--wait", "30", "--yes", "--json", "--log", str(log_path),
                              "--campus",
                              str(campus_file), *zenoh],
                             capture_output=True, text=True, timeout=60,
                             stdin=subprocess.DEVNULL)
        assert ran.returncode == 0, ran.stdout + ran.stderr
        assert json.loads(ran.stdout)["outcome"] == "accepted"
        assert clock.campus_time() < at("00:00", NEXT_DAY)  # it was decided on the 15th
        procs.wait_ok(["meter", *campus.ids], (END - START) / SCALE + 60)

    (decision,) = [d for d in DecisionLog(log_path).read()[0] if d.acknowledged]
    schedule = decision.schedule
    assert schedule.start_s == at("00:05", NEXT_DAY)  # "00:05" at 23:42 is tomorrow's
    assert "2026-07-16 00:05" in schedule.describe(CALENDAR)

    record = assemble({b: tmp_path / f"{b}.jsonl" for b in campus.ids})
    t = record.time
    assert np.all(np.diff(t) == campus.control.step)  # on through midnight, no reset
    assert t[0] < at("00:00", NEXT_DAY) < t[-1]
    baseline = day_of_baseline(t, record.power, record.counterfactual, schedule.start_s)
    reduction = (baseline - record.power).sum(axis=1)
    inside = (t >= at("23:50", DAY)) & (t < at("00:40", NEXT_DAY))
    kpis = commitment_tracking(t[inside], reduction[inside], schedule)
    print(schedule.describe(CALENDAR), kpis)
    assert kpis.rms_error_pct < 1.0, kpis

    with MeterHistory(history_path, readonly=True) as history:
        intervals = history.read(START, END)
        dispatched = history.dispatched(START, END)
    days = {CALENDAR.day_of(i.start_s) for i in intervals}
    assert days == {DAY, NEXT_DAY}
    starts = [i.start_s for i in intervals]
    assert len(set(starts)) == len(starts)  # none collide
    # every minute from 23:50 to 00:40 (a loaded machine may start the meter late)
    assert set(np.arange(at("23:50", DAY), END, 60.0)) <= set(starts)
    assert {CALENDAR.day_of(s) for s, _, _ in dispatched} == {NEXT_DAY}
    assert all(v == decision.plan_version for _, _, v in dispatched)
    full = [kw for s, kw, _ in dispatched if at("00:10", NEXT_DAY) <= s < at("00:25", NEXT_DAY)]
    assert full and np.allclose(full, 200.0)
