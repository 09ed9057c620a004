"""The campus over real protocols: six agents, each driving its own virtual BMS over BACnet/IP
and Modbus TCP on loopback, with the Zenoh router and the campus meter as always.

1. ``deploy/launch.py --plant virtual-bms --time-scale 60``, Scenario A: the committed/delivered
   summary and its JSON line, every tick of the launcher's window, RMS error ≤ 3 % of the
   commitment (the simulated plant through the same launcher is test_launcher.py's; the two
   side by side are tests/benchmarks/bench_bms.py's).
2. One run driven by the test (``run_campus``, time scale 30, campus clock 15:57–16:50 of
   Scenario A), disturbances in disjoint windows, written by a test-side BACnet client as an
   operator's workstation would: an override at priority 8 on B3 16:10–16:16 that holds the
   setpoint where DR had it, and one 16:20–16:34 back to B3's own setpoint — each time B3 stops
   following and says why (``following = 0``, ``fault = "override"``), the others carry its
   share (edge_agent/core/non_following.py) and keep the campus within 5 % of the commitment
   after the override's first minute (7.5 % over it), and
   B3 rejoins after the release; then SIGKILL of B5's agent at 16:40 — its BMS's watchdog
   releases priority 10 within the heartbeat timeout, the building is back on its own setpoint
   and its power heads back to baseline.
   Its six BMSes have every kind of DR heartbeat, two each: a commandable analog value, a
   plain one without a priority array, a commandable binary value the agent toggles; at 16:07,
   before the first override, every building follows, writes its setpoint at 10, beats and
   sheds (B5, killed later, beats a binary value: its watchdog sees a toggle stop).
Real processes, stopped by PID.  About 4.5 minutes of wall time in all (the cost log of a
full run, 2026-12-24: the launcher run 147 s at 60x, the disturbance run 128 s at 30x).
"""

from __future__ import annotations

import asyncio
import json
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from campus_time import at, hhmm, scenario_schedule
from numpy.typing import NDArray
from operator_workstation import Override, override, sleep_until, start_bms_campus
from pymodbus.client import AsyncModbusTcpClient
from support import (
    PY,
    Processes,
    processes,
    run_campus,
)

from deploy.virtual_bms.campus import free_udp_port
from deploy.virtual_bms.clients import BacnetClient, read_float32
from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import CampusConfig
from leader_console.simulation.kpi import day_of_baseline
from leader_console.simulation.simulate import LEAD_S, TAIL_S

# exclusive: twelve processes at 60x, and the watchdog's wall-clock timeout is asserted
pytestmark = [pytest.mark.integration, pytest.mark.exclusive]

# At 60x a tick has 83 ms; an agent on the virtual BMS needs a few ms of CPU for it (one
# BACnet ReadPropertyMultiple, the heartbeat and setpoint writes, one Modbus read a tick;
# docs/integrator.md).  Before that was cut, 60x needed about one core for the twelve
# processes and agents fell behind on this shared 2-core host.
SCALE = 60.0
# the disturbance runs at 30x: at 60x beside the other worker's tests the agents ran up to
# 0.5 s behind their ticks and the override's onset peaked at 16.6-27.3 kW (2026-12-24)
DISTURB_SCALE = 30.0
STEP_S = 5.0  # the embedded campus's control step
WARMUP_S = 20.0  # wall s before the epoch: twelve processes import bacpypes3, zenoh, numpy
HEARTBEAT_S = 4.0  # the watchdog's timeout, wall seconds (2 campus minutes at 30x, 4 at 60x)
DISTURB_WINDOW = (at("15:57"), at("16:50"))  # the campus clock of run 2
KILLED, KILL_AT = "B5", at("16:40")
# every kind of heartbeat, twice, in run 2: the overridden B3 a commandable analog value, the
# killed B5 a binary value its watchdog sees stop toggling
HEARTBEATS = {"B0": "commandable", "B1": "plain", "B2": "binary", "B3": "commandable",
              "B4": "plain", "B5": "binary"}
BEATS_AT = at("16:07")  # the ramp to 300 kW (16:00–16:05) done, before the first override
SHED_WINDOW = (at("16:06"), at("16:09:30"))  # every building follows and sheds


def launch(procs: Processes, name: str, *args: str, timeout_s: float) -> tuple[dict[str, Any],
                                                                                str, float]:
    started = time.monotonic()
    process = procs.start(name, [PY, "-m", "deploy.launch", *args])
    code = process.wait(timeout_s)
    wall = time.monotonic() - started
    out = procs.log(name)
    assert code == 0, out[-4000:]
    line = next(line for line in reversed(out.splitlines()) if line.startswith("{"))
    return json.loads(line), out, wall


def test_scenario_a_over_virtual_bms(tmp_path: Path) -> None:
    with processes(tmp_path) as procs:
        bms, out, bms_wall = launch(procs, "launch-bms", "--plant", "virtual-bms",
                                    "--time-scale", repr(SCALE), "--warmup", repr(WARMUP_S),
                                    "--record-dir", str(tmp_path / "bms"), timeout_s=600)
    print(f"\nScenario A, campus RMS error vs the 300 kW commitment, virtual BMS over "
          f"BACnet/Modbus ({SCALE:g}x): {bms['rms_error_kw']:.2f} kW "
          f"({bms['rms_error_pct']:.2f} %), max {bms['max_error_kw']:.2f} kW, "
          f"{bms['stale_inputs']} stale, {bms_wall:.0f} s wall")
    assert "committed: plan v1 (start, by launcher" in out
    assert "campus reduction vs commitment: RMS" in out
    assert bms["plant"] == "virtual-bms"
    # every tick of the launcher's window: LEAD_S before the first change to TAIL_S after the end
    schedule = scenario_schedule("A")
    window_s = schedule.end_s + TAIL_S - (schedule.start_s - LEAD_S)
    assert abs(bms["ticks"] - window_s / STEP_S) <= 1, (bms["ticks"], window_s)
    assert bms["rms_error_pct"] <= 3.0
    for building in ("B0", "B3"):  # each BMS ran, and no watchdog had to intervene
        log = (tmp_path / "bms" / f"bms-{building}.log").read_text()
        assert "watchdog: heartbeat unchanged" not in log and "stopped at" in log


ONSET_S, ONSET_BOUND = 60.0, 0.075  # the override's first minute, and its bound there
OVERRIDES = (Override("B3", at("16:10"), at("16:16"), hold=True),
             Override("B3", at("16:20"), at("16:34"), hold=False))


async def _disturb(clock: CampusClock, procs: Processes, ports: dict[str, tuple[int, int]],
                   seen: dict[str, Any]) -> None:
    """Every building's heartbeat at BEATS_AT, the operator's overrides, then the SIGKILL of
    B5's agent."""
    async with BacnetClient(free_udp_port()) as c:
        await sleep_until(clock, BEATS_AT)
        seen["heartbeats"] = await _heartbeat_states(c, {b: p[0] for b, p in ports.items()})
        for o in OVERRIDES:
            await override(c, clock, ports[o.building][0], o, seen)
        await sleep_until(clock, KILL_AT)
        bacnet, modbus = ports[KILLED]
        meter = AsyncModbusTcpClient("127.0.0.1", port=modbus)
        await meter.connect()
        try:
            seen["kill_slots"] = await c.priority_array(bacnet)
            seen["kill_power"] = await read_float32(meter)
            procs.children[KILLED].kill()
            killed = time.monotonic()
            while (await c.priority_array(bacnet))[9] is not None:
                if time.monotonic() - killed > HEARTBEAT_S + 5.0:
                    break
                await asyncio.sleep(0.05)
            seen["released_after_s"] = time.monotonic() - killed
            seen["release_slots"] = await c.priority_array(bacnet)
            seen["release_effective"] = float(await c.read(bacnet, "analog-value,1"))
            seen["own_setpoint"] = float(await c.read(bacnet, "analog-value,1",
                                                      "relinquish-default"))
            seen["release_power"] = await read_float32(meter)
            await asyncio.sleep(180.0 / DISTURB_SCALE)  # 3 campus minutes
            seen["after_power"] = await read_float32(meter)
        finally:
            meter.close()


def test_operator_override_and_sigkill_over_virtual_bms(tmp_path: Path,
                                                        campus_config: CampusConfig) -> None:
    schedule = scenario_schedule("A")
    start = DISTURB_WINDOW[0]
    seen: dict[str, Any] = {}
    errors: list[BaseException] = []
    with processes(tmp_path) as procs:
        bms = start_bms_campus(procs, campus_config, tmp_path, DISTURB_SCALE, start,
                               HEARTBEAT_S, WARMUP_S, heartbeats=HEARTBEATS)
        endpoint, virtual, epoch, clock = bms.endpoint, bms.virtual, bms.epoch, bms.clock
        ports = {b: (e.bacnet_port, e.modbus_port) for b, e in virtual.endpoints.items()}

        def script() -> None:
            try:
                asyncio.run(_disturb(clock, procs, ports, seen))
            except BaseException as exc:  # reported after the run
                errors.append(exc)

        disturber = threading.Thread(target=script, daemon=True)
        disturber.start()
        run = run_campus(procs, campus_config, tmp_path, "meter-campus", DISTURB_SCALE,
                         lambda _: endpoint, epoch=epoch, killed={KILLED},
                         agent_args=virtual.agent_arguments, timeout_s=300.0,
                         window=DISTURB_WINDOW)
        disturber.join(30.0)
        logs = {b: procs.log(f"bms-{b}") for b in campus_config.ids}
    assert not errors, errors
    assert run.record.time.size, ("no tick recorded by every agent: they started after the "
                                  f"run (a host too loaded for the {WARMUP_S:g} s warmup)\n"
                                  + procs.log("B0")[-1500:])
    check_heartbeats(run.record, schedule, seen["heartbeats"], logs)
    check_overrides(run.record, schedule, seen)
    check_watchdog(campus_config, seen, logs[KILLED])


def check_overrides(record: Any, schedule: Any, seen: dict[str, Any]) -> None:
    reduction = record.reduction(schedule.start_s)
    for n, o in enumerate(OVERRIDES):
        assert seen[f"{o.on}:before"][9] is not None  # following: writing at 10
        during = seen[f"{o.on}:during"]
        assert during[7] is not None and during[9] is None  # the agent let go of 10
        rows = sorted(record.rows[o.building], key=lambda r: r["tick"])
        # when the tick read the BMS, in campus time: a tick starts lag_s wall seconds after
        # its instant (0.3-0.5 s on a busy host: 20-30 campus s at 60x), so a row labelled
        # 16:15:55 may have read the BMS after the release at 16:16
        times = np.array([r["time_s"] + r["lag_s"] * DISTURB_SCALE for r in rows])
        following = np.array([r["following"] for r in rows])
        inside = (times >= o.on + 30.0) & (times < o.off)
        assert np.all(following[inside] == 0.0), f"{o.building} kept following"
        assert {r["fault"] for r, i in zip(rows, inside, strict=True) if i} == {"override"}
        rejoined = times[(times >= o.off) & (following == 1.0)]
        assert rejoined.size and rejoined[0] - o.off <= 120.0, f"{o.building} did not rejoin"
        end = OVERRIDES[n + 1].on if n + 1 < len(OVERRIDES) else KILL_AT

        def errors(t0: float, t1: float) -> NDArray[np.float64]:
            span = (record.time >= t0) & (record.time < t1)
            return np.asarray(reduction[span] - schedule.level(record.time[span]))

        held = errors(o.on, o.off)
        rms, worst = float(np.sqrt(np.mean(held ** 2))), float(np.max(np.abs(held)))
        bump = float(np.max(np.abs(errors(o.off, end))))
        early = float(np.mean(np.abs(errors(o.on + 120.0, o.on + 240.0))))
        at_release = float(np.mean(np.abs(errors(o.off - 120.0, o.off))))
        print(f"\noverride at 8 on {o.building} ({'hold' if o.hold else 'own setpoint'}) "
              f"{hhmm(o.on)}–{hhmm(o.off)}: campus error RMS {rms:.2f} kW, "
              f"max {worst:.2f} kW ({100 * worst / schedule.peak_kw:.1f} %); mean |error| "
              f"{early:.2f} kW 2–4 min after the onset, {at_release:.2f} kW in the 2 min "
              f"before the release; rejoined {rejoined[0] - o.off:.0f} s after it, max "
              f"|error| {bump:.2f} kW from the release to {hhmm(end)}")
        # held where DR had it, B3 still delivers; back on its own schedule it does not, and
        # the others carry its share from the tick the meter says so.  Back on its own
        # schedule B3 rises ~30 kW within a minute, and the others answer through their own
        # BMS loops 25-30 s later: over that first minute the error peaked at 8.3-13.1 kW in
        # five earlier runs and 15.9-16.6 kW (5.3-5.5 %) in two runs of 2026-12-24 (one alone),
        # so the onset minute is held to 7.5 %, the rest of the override to 5 %
        settled = errors(o.on + ONSET_S, o.off)
        after_onset = float(np.max(np.abs(settled)))
        print(f"max |error| {after_onset:.2f} kW after the onset minute "
              f"({100 * after_onset / schedule.peak_kw:.1f} %)")
        assert after_onset <= 0.05 * schedule.peak_kw
        assert worst <= ONSET_BOUND * schedule.peak_kw


def check_watchdog(campus_config: CampusConfig, seen: dict[str, Any], bms_log: str) -> None:
    row = next(b for b in campus_config.buildings if b.id == KILLED)
    baseline = row.tcl_count * (30.0 - row.setpoint) / (row.cop * row.thermal_resistance)
    print(f"SIGKILL {KILLED} at {hhmm(KILL_AT)}: its BMS released priority 10 after "
          f"{seen['released_after_s']:.2f} s (timeout {HEARTBEAT_S:g} s); power "
          f"{seen['kill_power']:.1f} → {seen['release_power']:.1f} → "
          f"{seen['after_power']:.1f} kW 3 min later (baseline {baseline:.1f} kW)")
    assert seen["kill_slots"][9] is not None  # it was following: a DR write at 10
    assert seen["release_slots"] == [None] * 16
    assert HEARTBEAT_S - 0.5 <= seen["released_after_s"] <= HEARTBEAT_S + 1.0
    assert seen["release_effective"] == seen["own_setpoint"] == row.setpoint
    shed = baseline - seen["release_power"]
    assert shed > 5.0  # it was shedding when it died
    assert seen["after_power"] - seen["release_power"] >= 0.8 * shed  # heading back
    assert bms_log.count("watchdog: heartbeat unchanged") == 1


async def _heartbeat_states(c: BacnetClient, ports: dict[str, int]) -> dict[str, Any]:
    """Per building: the setpoint's slot 10 and its heartbeat six times, at uneven spacings
    (0.05–0.13 s and a read's own time: a tick is 0.17 s at 30x): a binary heartbeat toggles
    once a tick, and reads an even number of ticks apart see the same value."""
    seen: dict[str, Any] = {}
    for building, port in ports.items():
        beat = "binary-value,2" if HEARTBEATS[building] == "binary" else "analog-value,2"
        values = []
        for pause in (0.05, 0.11, 0.07, 0.13, 0.09, 0.0):
            values.append(str(await c.read(port, beat)))
            await asyncio.sleep(pause)
        commandable = HEARTBEATS[building] != "plain"
        seen[building] = {"setpoint": (await c.priority_array(port))[9], "beats": values,
                          "beat_slot": (await c.priority_array(port, beat))[9]
                          if commandable else "none"}
    return seen


def check_heartbeats(record: Any, schedule: Any, found: dict[str, Any],
                     logs: dict[str, str]) -> None:
    """Through every kind of heartbeat, each building writes its setpoint at 10, beats,
    follows and sheds, and the campus holds the commitment, before the first override."""
    reduction = record.reduction(schedule.start_s)
    held = (record.time >= SHED_WINDOW[0]) & (record.time < SHED_WINDOW[1])
    error = reduction[held] - schedule.level(record.time[held])
    rms = float(np.sqrt(np.mean(error ** 2)))
    baseline = day_of_baseline(record.time, record.power, record.counterfactual,
                               schedule.start_s)
    shed = {b: float(np.mean((baseline - record.power)[held, k]))
            for k, b in enumerate(record.ids)}
    following = {b: [r["following"] for r in record.rows[b]
                     if at("16:01") <= r["time_s"] < SHED_WINDOW[1]] for b in record.ids}
    print(f"\nshed through every heartbeat kind, {hhmm(SHED_WINDOW[0])}–"
          f"{hhmm(SHED_WINDOW[1])}: campus RMS error {rms:.2f} kW "
          f"({100 * rms / schedule.peak_kw:.2f} % of 300 kW), mean shed per building "
          + ", ".join(f"{b} ({HEARTBEATS[b]}) {v:.1f} kW" for b, v in shed.items()))
    assert set(found) == set(record.ids), found
    for building, kind in HEARTBEATS.items():
        state = found[building]
        assert state["setpoint"] is not None, (building, kind, state)  # shedding at 10
        assert len(set(state["beats"])) > 1, (building, kind, state)  # it beats
        if kind != "plain":
            assert state["beat_slot"] is not None, (building, kind, state)
        if building != KILLED:
            assert "watchdog: heartbeat unchanged" not in logs[building], logs[building]
        # it follows (a tick held by the reading guard on a loaded host aside)
        assert following[building] and np.mean(following[building]) >= 0.9, (building, kind)
        assert shed[building] > 5.0, (building, kind, shed)  # it sheds, through its BMS
    assert float(np.mean(reduction[held])) >= 0.8 * schedule.peak_kw, rms
