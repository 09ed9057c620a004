"""Faults injected into a running campus of real processes (accelerated clock).

(a) SIGKILL a follower mid-event, then restart it; (b) SIGKILL the console, then the router,
mid-event; (c) 20 % packet loss on one building's link (nftables in a network
namespace), against the same schedule without loss in the in-process simulator.  Measured
numbers are printed (``pytest -s``) and reported in docs/failsafe.md.
"""

from __future__ import annotations

import itertools
import json
import shutil
import subprocess
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from campus_time import at, hhmm, iso, scenario_schedule
from support import PY, WARMUP_S, Processes, processes, start_router

from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import CampusConfig
from edge_agent.core.modes import DEFAULT_MODE
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.net.session import free_port
from leader_console.simulation.kpi import commitment_tracking, day_of_baseline
from leader_console.simulation.records import CampusRecord, assemble, read_record
from leader_console.simulation.simulate import Campus as SimulatedCampus
from leader_console.simulation.simulate import SimulationOptions, simulate

pytestmark = pytest.mark.integration

T16 = at("16:00")
SCENARIO_A = scenario_schedule("A")


class Campus:
    """Meter and six agents (default mode) started by the test, each stoppable by PID."""

    def __init__(self, procs: Processes, config: CampusConfig, tmp: Path, scale: float,
                 start_s: float, duration_s: float, connect_for: Callable[[str], str],
                 prefix_for: Callable[[str], list[str] | None] = lambda _: None,
                 leader_plan: list[str] | None = None, warmup_s: float = WARMUP_S) -> None:
        # WARMUP_S, not 5 s: two of these campuses started together in a full run (sixteen
        # processes importing on two cores) and the leader's first tick came 15 campus min
        # after the epoch at 120x
        self.procs, self.config, self.tmp = procs, config, tmp
        self.clock = CampusClock(epoch=time.time() + warmup_s, origin_s=start_s,
                                 time_scale=scale)
        common = ["--time-scale", repr(scale), "--epoch", repr(self.clock.epoch),
                  "--start", iso(start_s), "--duration", repr(duration_s),
                  "--insecure"]  # plain tcp inside the test's namespaces
        self.commands: dict[str, list[str]] = {}
        self.prefix_for = prefix_for
        procs.start("meter", [PY, "-m", "edge_agent.cli.meter", *common, "--zenoh-mode",
                              "client", "--connect", connect_for("meter")], prefix_for("meter"))
        for b in config.ids:
            command = [PY, "-m", "edge_agent.cli.agent", *common, "--building", b,
                       "--mode", DEFAULT_MODE, "--zenoh-mode", "client",
                       "--connect", connect_for(b), "--plant-state", str(tmp / f"{b}.plant.json")]
            if b == config.leader:
                command += leader_plan if leader_plan is not None else ["--scenario", "A"]
            self.commands[b] = command
            procs.start(b, [*command, "--record", str(tmp / f"{b}.jsonl")], prefix_for(b))

    def restart(self, building: str, name: str) -> None:
        self.procs.start(name, [*self.commands[building], "--record",
                                str(self.tmp / f"{name}.jsonl")], self.prefix_for(building))

    def wait(self, names: list[str], timeout_s: float = 120.0) -> None:
        self.procs.wait_ok(names, timeout_s)

    def record(self, ids: tuple[str, ...] | None = None) -> CampusRecord:
        return assemble({b: self.tmp / f"{b}.jsonl" for b in (ids or self.config.ids)})


def rows_of(path: Path) -> dict[int, dict[str, Any]]:
    return {r["tick"]: r for r in read_record(path)}


# --- (a) a follower killed and restarted -----------------------------------------------------

def test_follower_killed_and_restarted(tmp_path: Path, campus_config: CampusConfig) -> None:
    """B3 (hears B1; B4 hears it and B2) is SIGKILLed at 16:15 and restarted at 16:20."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    # 30 campus min after the restart (9 s of wall time at 200x): the restarted process
    # imports on a loaded host first (with 20 min, B4 never heard it again in a full run)
    kill_s, restart_s, end_s = T16 + 900.0, T16 + 1200.0, T16 + 3000.0
    h = campus_config.control.step
    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        campus = Campus(procs, campus_config, tmp_path, 200.0, T16 - 600.0, end_s - T16 + 600.0,
                        connect_for=lambda _: endpoint)
        campus.clock.sleep_until(kill_s)
        procs.children["B3"].kill()
        killed_wall = time.time()
        procs.children["B3"].wait()
        left = json.loads((tmp_path / "B3.plant.json").read_text())
        campus.clock.sleep_until(restart_s)
        campus.restart("B3", "B3-restarted")
        campus.wait(["B0", "B1", "B2", "B4", "B5", "B3-restarted", "meter"])
        restart_log = procs.log("B3-restarted")
    assert "plant state restored" in restart_log, restart_log
    b3_before, b3_after = rows_of(tmp_path / "B3.jsonl"), rows_of(tmp_path / "B3-restarted.jsonl")
    b4 = rows_of(tmp_path / "B4.jsonl")
    # detection by its out-neighbour B4: the first tick after the kill that drops B3
    lost = [r for r in b4.values() if r["update_wall_s"] > killed_wall and not r["alive"]["B3"]]
    assert lost, "B4 never dropped B3"
    detection_s = lost[0]["update_wall_s"] - killed_wall
    back = [r for r in b4.values() if r["time_s"] > restart_s and r["alive"]["B3"]]
    assert back, "B4 never took B3 back"
    outage = [r for r in b4.values() if lost[0]["tick"] <= r["tick"] < back[0]["tick"]]
    assert all(not r["alive"]["B3"] and not r["isolated"] for r in outage)
    # the rest keep consensus with the leader while B3 is away (B4 leans on B2 alone)
    record = campus.record(("B0", "B1", "B2", "B4", "B5"))
    during = (record.time > kill_s + 60.0) & (record.time < restart_s)
    gap_rest = float(np.abs(record.comfort_index[during]
                            - record.comfort_index[during][:, [0]]).max())
    assert gap_rest < 0.01, gap_rest
    # the restarted agent starts from its measured power (the building kept it), no step
    ramp_limit = campus_config.building("B3").ramp_limit
    first = b3_after[min(b3_after)]
    last = b3_before[max(b3_before)]
    assert first["power_kw"] == pytest.approx(left["power_kw"], abs=1e-9)
    step_kw = abs(first["power_kw"] - last["power_kw"])
    ticks = sorted(b3_after)
    steps = [abs(b3_after[b]["power_kw"] - b3_after[a]["power_kw"])
             for a, b in itertools.pairwise(ticks)]
    assert step_kw <= ramp_limit * h * (1 + 1e-9), (step_kw, ramp_limit * h)
    assert max(steps) <= ramp_limit * h * (1 + 1e-9)
    # it rejoins: its observer re-converges and it follows B1 again
    end = b3_after[max(b3_after)]
    observer_error = abs(end["own_state"][0] - end["comfort_index"])
    b1 = rows_of(tmp_path / "B1.jsonl")
    gap_b3 = abs(end["comfort_index"] - b1[end["tick"]]["comfort_index"])
    assert not end["isolated"] and end["guard"] == 0 and end["shared"][3] == 1.0
    assert observer_error < 2e-3, observer_error
    assert gap_b3 < 0.01, gap_b3
    print(f"(a) detection {detection_s:.3f} s wall, restart step {step_kw:.3f} kW "
          f"(limit {ramp_limit * h:.3f}), gap of the rest {gap_rest:.4f}, B3 at the end: "
          f"observer {observer_error:.2e}, gap to B1 {gap_b3:.4f}")


# --- (b) the console, then the router, killed mid-event ---------------------------------------

CONSOLE = """
import sys, time, zenoh
from edge_agent.net import keys
from edge_agent.net.session import ZenohOptions
from edge_agent.net.wire import LeaderPlan
from edge_agent.core.recovery import RecoveryChoice
from edge_agent.core.schedule import CommitmentSchedule
endpoint, campus, t0 = sys.argv[1], sys.argv[2], float(sys.argv[3])
# recovery off: this test is about losing the console or the router (recovery: test_recovery_cli)
schedule = CommitmentSchedule(changes=CommitmentSchedule.model_validate_json(sys.argv[4]).changes,
                              recovery=RecoveryChoice(enabled=False))
session = zenoh.open(ZenohOptions(mode="client", connect=[endpoint]).build())
seq = 0
while True:  # re-published, as a console does, until it is killed
    plan = LeaderPlan(sender="console", seq=seq, tick=-1, campus_time_s=t0,
                      wall_time_s=time.time(), plan_version=1, schedule=schedule)
    session.put(keys.leader_plan(campus), plan.encode())
    seq += 1
    time.sleep(0.2)
"""


def test_event_runs_to_its_end_without_console_then_router(tmp_path: Path,
                                                          campus_config: CampusConfig) -> None:
    """The leader gets Scenario A from a console process (no --scenario); the console is
    SIGKILLed at 16:10 and the campus still delivers; the router is SIGKILLed at 16:40 and
    every follower, alone, goes back to its baseline while the leader stays on its plan.  The
    leader finishes the plan (17:00, ramp to 17:05) and every building is back at its day-of
    baseline at 17:20.  (One run for both losses: a run for each cost 66 s of CI apiece.)"""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    start_s, end_s = T16 - 600.0, T16 + 5100.0
    console_kill_s, router_kill_s = T16 + 600.0, T16 + 2400.0
    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        # the console first: on a loaded 2-core host a process takes seconds to start
        procs.start("console", [PY, "-c", CONSOLE, endpoint, campus_config.name,
                                repr(start_s), SCENARIO_A.model_dump_json()])
        # 120x: at 250x (a tick of 20 ms) a busy second worker left B1 9 kW off its baseline
        campus = Campus(procs, campus_config, tmp_path, 120.0, start_s, end_s - start_s,
                        connect_for=lambda _: endpoint, leader_plan=[])
        for victim, kill_s in (("console", console_kill_s), ("router", router_kill_s)):
            campus.clock.sleep_until(kill_s)
            procs.children[victim].kill()
            procs.children[victim].wait()
        campus.wait([*campus_config.ids, "meter"])
    record = campus.record()
    leader = rows_of(tmp_path / "B0.jsonl")
    schedule = SCENARIO_A  # the console's plan, less its recovery
    applied = [r for r in leader.values() if r["plan_version"] == 1]
    assert applied and applied[0]["time_s"] < T16, "the plan did not arrive before the event"
    assert all(r["plan_version"] == 1 for r in leader.values() if r["time_s"] >= T16)
    for r in applied:  # the leader followed the plan to its end, console or router or not
        assert r["commitment_kw"] == pytest.approx(float(schedule.level(r["time_s"])))
    baseline = day_of_baseline(record.time, record.power, record.counterfactual, T16)
    after = record.time >= schedule.end_s + 900.0
    offset = np.abs(record.power[after] - baseline[after]).max(axis=0)
    # without the console (from 15 min after its loss), up to the router's loss
    during = (record.time > console_kill_s + 900.0) & (record.time < router_kill_s)
    reduction = (baseline - record.power)[during].sum(axis=1)
    rows = {b: list(rows_of(tmp_path / f"{b}.jsonl").values()) for b in campus_config.ids}

    def alone(from_s: float, to_s: float) -> dict[str, bool]:
        """Each building: isolated at some tick in [from_s, to_s)."""
        return {b: any(r["isolated"] for r in rows[b] if from_s <= r["time_s"] < to_s)
                for b in campus_config.ids}

    isolated, isolated_after = alone(T16, router_kill_s), alone(router_kill_s, float("inf"))
    print(f"(b) console killed at {hhmm(console_kill_s)}: campus reduction after "
          f"{reduction.mean():.1f} kW (commitment 300); router killed at "
          f"{hhmm(router_kill_s)}: isolated {isolated_after}; |P - baseline| from 17:20 per "
          f"building {np.round(offset, 2).tolist()} kW")
    assert offset.max() < 5.0, offset
    ramp = np.abs(np.diff(record.power, axis=0)) / np.diff(record.time)[:, None]
    limits = np.array([campus_config.building(b).ramp_limit for b in campus_config.ids])
    assert (ramp <= limits * (1 + 1e-9)).all()
    # the console's loss changed nothing: no building alone, the campus delivers (within 2 %)
    assert not any(isolated.values()), isolated
    assert abs(reduction.mean() - 300.0) < 6.0, reduction.mean()
    # the router's loss: every follower alone, back to its baseline, the leader on its plan
    assert all(isolated_after[b] for b in campus_config.ids if b != campus_config.leader)
    assert not isolated_after[campus_config.leader]


# --- (c) 20 % packet loss on one building's link -----------------------------------------------

def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(list(args), capture_output=True, text=True, check=False)


@pytest.fixture
def lossy_link() -> Iterator[dict[str, str]]:
    """Namespace ``router`` (router, meter, five agents on its loopback) and ``b`` (B3 alone)
    joined by a veth link 10.78.1.1 — 10.78.1.2; ``drop(percent)`` installs an nftables rule in
    ``b`` dropping that share of the packets both ways on the link."""
    if shutil.which("nft") is None:
        pytest.skip("nft is not installed (apt-get install nftables)")
    tag = uuid.uuid4().hex[:6]
    names = {"router": f"dr-lr-{tag}", "b": f"dr-lb-{tag}", "veth": f"vl{tag}"}
    created: list[str] = []
    try:
        for ns in (names["router"], names["b"]):
            result = _run("ip", "netns", "add", ns)
            if result.returncode != 0:
                pytest.skip(f"`ip netns add` refused: {result.stderr.strip()}")
            created.append(ns)
        left, right = f"vr{tag}", names["veth"]
        for step in (("link", "add", left, "type", "veth", "peer", "name", right),
                     ("link", "set", left, "netns", names["router"]),
                     ("link", "set", right, "netns", names["b"]),
                     ("-n", names["router"], "addr", "add", "10.78.1.1/24", "dev", left),
                     ("-n", names["b"], "addr", "add", "10.78.1.2/24", "dev", right),
                     ("-n", names["router"], "link", "set", left, "up"),
                     ("-n", names["b"], "link", "set", right, "up"),
                     ("-n", names["router"], "link", "set", "lo", "up"),
                     ("-n", names["b"], "link", "set", "lo", "up")):
            result = _run("ip", *step)
            if result.returncode != 0:
                pytest.skip(f"ip {' '.join(step)}: {result.stderr.strip()}")
        # TCP's retransmission timer scaled with the campus clock: Linux's 200 ms minimum RTO
        # is 4 % of a 5 s period in real time, but 5 periods at 120x; 2 ms at 120x is 240 ms
        for ns, dev in ((names["router"], left), (names["b"], right)):
            result = _run("ip", "-n", ns, "route", "replace", "10.78.1.0/24", "dev", dev,
                          "rto_min", "2ms")
            if result.returncode != 0:
                pytest.skip(f"cannot set rto_min: {result.stderr.strip()}")
        probe = _run("ip", "netns", "exec", names["b"], "nft", "add", "table", "inet", "probe")
        if probe.returncode != 0:
            pytest.skip(f"nftables refused in a namespace: {probe.stderr.strip()}")
        _run("ip", "netns", "exec", names["b"], "nft", "delete", "table", "inet", "probe")
        yield names
    finally:
        for ns in created:
            _run("ip", "netns", "del", ns)


def drop_rule(veth: str, percent: int) -> str:
    return f"""table inet dr_loss {{
  chain out {{
    type filter hook output priority 0; policy accept;
    oifname "{veth}" numgen random mod 100 < {percent} counter drop
  }}
  chain in {{
    type filter hook input priority 0; policy accept;
    iifname "{veth}" numgen random mod 100 < {percent} counter drop
  }}
}}
"""


LOSS_SCHEDULE = CommitmentSchedule.request(300.0, T16, 1200.0)  # to 16:20, ramp to 16:25


def run_with_loss(tmp: Path, config: CampusConfig, names: dict[str, str], percent: int
                  ) -> tuple[float, str]:
    port = free_port()
    schedule_file = tmp / "schedule.json"
    schedule_file.write_text(LOSS_SCHEDULE.model_dump_json())
    counters = ""
    if percent:
        result = subprocess.run(["ip", "netns", "exec", names["b"], "nft", "-f", "-"],
                                input=drop_rule(names["veth"], percent), text=True,
                                capture_output=True, check=False)
        assert result.returncode == 0, result.stderr

    def connect_for(name: str) -> str:
        return f"tcp/{'10.78.1.1' if name == 'B3' else '127.0.0.1'}:{port}"

    def prefix_for(name: str) -> list[str]:
        return ["ip", "netns", "exec", names["b" if name == "B3" else "router"]]

    try:
        with processes(tmp) as procs:
            start_router(procs, [f"tcp/0.0.0.0:{port}"], prefix=prefix_for("router"))
            # 60x (an 83 ms tick): TCP's retransmissions of the lossy link fit in a period;
            # at 120x under a loaded run B3's late inputs were 164 instead of ~30
            campus = Campus(procs, config, tmp, 60.0, T16 - 600.0, 2700.0,
                            connect_for=connect_for, prefix_for=prefix_for,
                            leader_plan=["--schedule", str(schedule_file)])
            campus.wait([*config.ids, "meter"])
        rms = campus.record().kpis(LOSS_SCHEDULE).rms_error_kw
    finally:
        if percent:
            counters = _run("ip", "netns", "exec", names["b"], "nft", "list", "table", "inet",
                            "dr_loss").stdout
            _run("ip", "netns", "exec", names["b"], "nft", "delete", "table", "inet",
                 "dr_loss")
    return rms, counters


def loss_free_rms_kw(config: CampusConfig) -> float:
    """The same schedule without loss: the in-process simulator, which a loss-free campus of
    processes equals (test_agent_campus.py), at a fraction of a second instead of a campus run."""
    sim = simulate(SimulatedCampus.from_config(config), LOSS_SCHEDULE, SimulationOptions(
        mode=DEFAULT_MODE, lead_s=600.0, tail_s=T16 - 600.0 + 2700.0 - LOSS_SCHEDULE.end_s,
        follow_recovery=False))
    reduction = (day_of_baseline(sim.time, sim.power, sim.counterfactual, LOSS_SCHEDULE.start_s)
                 - sim.power).sum(axis=1)
    return commitment_tracking(sim.time, reduction, LOSS_SCHEDULE).rms_error_kw


# exclusive: with a second campus test on the other core, B3's lost and late inputs pile up
# (200 late at B3/B4 instead of ~30) and the error measures the machine, not the loss
@pytest.mark.exclusive
def test_commitment_met_with_packet_loss(tmp_path: Path, campus_config: CampusConfig,
                                         lossy_link: dict[str, str]) -> None:
    (tmp_path / "lossy").mkdir()
    clean = loss_free_rms_kw(campus_config)
    lossy, counters = run_with_loss(tmp_path / "lossy", campus_config, lossy_link, 20)
    dropped = [int(w) for line in counters.splitlines() if "packets" in line
               for w in [line.split("packets")[1].split()[0]]]
    b3 = read_record(tmp_path / "lossy" / "B3.jsonl")
    b4 = read_record(tmp_path / "lossy" / "B4.jsonl")
    late = sum(1 for r in b3 if r["neighbour_lag"]["B1"] != 0) + sum(
        1 for r in b4 if r["neighbour_lag"]["B3"] != 0)
    print(f"(c) commitment RMS error {clean:.2f} kW loss-free (the in-process simulator), "
          f"{lossy:.2f} kW with 20 % loss "
          f"on B3's link (packets dropped out/in {dropped}, late inputs at B3/B4 {late})")
    assert sum(dropped) > 100, counters  # the loss was really there
    # sub-kW errors are the noise of a loaded VM (a loss-free campus of processes measured
    # 0.26–0.30 kW, lossy 0.09–0.39 kW in repeated runs): below 0.5 kW (0.17 % of the
    # commitment) the ratio of two noise values would decide, so the loss-free error counts
    # as at least that
    assert lossy <= 2.0 * max(clean, 0.5), (clean, lossy)
