"""Helpers of the edge-agent tests: real processes, real zenoh sessions, stopped by PID."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Collection, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from campus_time import iso, scenario_schedule

from edge_agent.cli.lifecycle import stop_by_pid
from edge_agent.config.campus import DEFAULT_CAMPUS, CampusConfig
from leader_console.simulation.kpi import commitment_tracking, day_of_baseline
from leader_console.simulation.records import CampusRecord, assemble
from leader_console.simulation.simulate import Campus, SimulationOptions, simulate

ROOT = Path(__file__).resolve().parents[1]
ROUTER = [sys.executable, "-m", "edge_agent.cli.router"]  # campus-router
PY = sys.executable
LEAD_S, TAIL_S = 900.0, 1800.0



class Processes:
    """Child processes of one test; every one is stopped by its own PID at the end."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.children: dict[str, subprocess.Popen[bytes]] = {}

    def start(self, name: str, command: list[str], prefix: list[str] | None = None,
              stdout_pipe: bool = False) -> subprocess.Popen[bytes]:
        log = (self.log_dir / f"{name}.log").open("wb")
        process = subprocess.Popen([*(prefix or []), *command], stderr=log,
                                   stdout=subprocess.PIPE if stdout_pipe else log,
                                   stdin=subprocess.DEVNULL, cwd=ROOT)
        self.children[name] = process
        return process

    def log(self, name: str) -> str:
        return (self.log_dir / f"{name}.log").read_text(errors="replace")

    def summary(self, name: str) -> dict[str, Any]:
        for line in self.log(name).splitlines():
            if " summary " in line:
                return dict(json.loads(line.split(" summary ", 1)[1]))
        raise AssertionError(f"{name} printed no summary:\n{self.log(name)[-3000:]}")

    def wait_ok(self, names: list[str], timeout_s: float) -> None:
        """Every child of ``names`` exits 0 within ``timeout_s`` in all (else its log's tail)."""
        started = time.monotonic()
        for name in names:
            try:
                code = self.children[name].wait(
                    max(1.0, timeout_s - (time.monotonic() - started)))
            except subprocess.TimeoutExpired:
                raise AssertionError(f"{name} did not finish:\n{self.log(name)[-3000:]}"
                                     ) from None
            assert code == 0, f"{name} exited with {code}:\n{self.log(name)[-3000:]}"

    def stop_all(self, grace_s: float = 3.0) -> None:
        stop_by_pid(list(self.children.items()), grace_s)


def held_record(path: Path, rows: list[dict[str, Any]], upto_tick: int,
                then: Sequence[dict[str, Any]] = (), step_s: float = 5.0) -> Path:
    """Write ``rows`` to ``path`` with their last row held over every tick before
    ``upto_tick`` it does not reach (a killed agent's building: its power held, as the meter
    holds it), then ``then`` (the restarted agent's rows); the path."""
    last = rows[-1]
    held = [dict(last, tick=k, time_s=last["time_s"] + (k - last["tick"]) * step_s)
            for k in range(last["tick"] + 1, upto_tick)]
    path.write_text("".join(json.dumps(r) + "\n" for r in [*rows, *held, *then]))
    return path


def console_runner(log_path: Path, zenoh: list[str]
                   ) -> Callable[..., subprocess.CompletedProcess[str]]:
    """``console(*args)``: one ``leader-console`` command on the test's campus and decision
    log, its output captured; ``--wait 20`` for the leader's state on a loaded shared host
    (5 s, the default, failed)."""
    def console(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([PY, "-m", "leader_console.cli", *args, "--log", str(log_path),
                               "--wait", "20", *zenoh], capture_output=True, text=True,
                              timeout=60.0, stdin=subprocess.DEVNULL)
    return console


def add_namespaces(names: Collection[str], created: list[str]) -> None:
    """``ip netns add`` each of ``names`` (appended to ``created`` for the caller's cleanup);
    skips the test if the kernel refuses."""
    import pytest

    for ns in names:
        result = subprocess.run(["ip", "netns", "add", ns], capture_output=True, text=True,
                                check=False)
        if result.returncode != 0:
            pytest.skip(f"the kernel refuses network namespaces here: `ip netns add` said "
                        f"{result.stderr.strip()!r}")
        created.append(ns)


def wait_for(predicate: Callable[[], Any], timeout_s: float, what: str) -> Any:
    """``predicate()``'s first true value within ``timeout_s`` wall seconds; else fail."""
    deadline = time.time() + timeout_s
    while time.time() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@contextmanager
def processes(log_dir: Path) -> Iterator[Processes]:
    procs = Processes(log_dir)
    try:
        yield procs
    finally:
        procs.stop_all()


def start_router(procs: Processes, listen: list[str], prefix: list[str] | None = None,
                 timeout_s: float = 20.0) -> None:
    # plain tcp in test namespaces (a trusted, isolated network): --insecure
    command = [*ROUTER, "--insecure"]
    for endpoint in listen:
        command += ["--listen", endpoint]
    process = procs.start("router", command, prefix, stdout_pipe=True)
    assert process.stdout is not None
    line: list[bytes] = []
    reader = threading.Thread(target=lambda: line.append(process.stdout.readline()  # type: ignore[union-attr]
                                                         ), daemon=True)
    reader.start()
    reader.join(timeout_s)
    if not line or not line[0].startswith(b"READY"):
        raise AssertionError(f"router did not start:\n{procs.log('router')}")


@dataclass
class CampusRun:
    record: CampusRecord
    summaries: dict[str, dict[str, Any]]
    wall_s: float


# Wall seconds from starting a campus's processes to its epoch: seven processes import zenoh,
# numpy and pydantic (about 1 s of CPU each) on two cores, beside another campus test; with 6 s
# an agent started after the epoch and missed the first ticks of a record that must be complete
WARMUP_S = 15.0


def run_campus(procs: Processes, campus: CampusConfig, record_dir: Path, mode: str,
               time_scale: float, connect_for: Callable[[str], str],
               prefix_for: Callable[[str], list[str] | None] = lambda _: None,
               scenario: str = "A", warmup_s: float = WARMUP_S, timeout_s: float = 150.0,
               campus_file: Path | None = None,
               agent_args: Callable[[str], list[str]] = lambda _: [],
               epoch: float | None = None, killed: Collection[str] = (),
               window: tuple[float, float] | None = None) -> CampusRun:
    """Meter (if the mode needs it) and one agent process per building (with
    ``agent_args(building)`` appended to its command line); waits for the end.  ``epoch``:
    the run's (default: ``warmup_s`` from now); ``killed``: buildings the test kills on
    purpose (not waited for; no exit code or summary expected); ``window``: the campus
    (start, end) [s] (default LEAD_S before the event to TAIL_S after it)."""
    from edge_agent.core.modes import get_mode

    schedule = scenario_schedule(scenario)
    start, end = window or (schedule.start_s - LEAD_S, schedule.end_s + TAIL_S)
    duration = end - start
    epoch = time.time() + warmup_s if epoch is None else epoch
    common = ["--time-scale", repr(time_scale), "--epoch", repr(epoch),
              "--start", iso(start), "--duration", repr(duration), "--insecure"]
    if campus_file is not None:
        common += ["--campus", str(campus_file)]
    if get_mode(mode).campus_loop:
        procs.start("meter", [PY, "-m", "edge_agent.cli.meter", *common, "--zenoh-mode",
                              "client", "--connect", connect_for("meter")], prefix_for("meter"))
    for building in campus.ids:
        command = [PY, "-m", "edge_agent.cli.agent", *common, "--building", building, "--mode",
                   mode,
                   "--zenoh-mode", "client", "--connect", connect_for(building),
                   "--record", str(record_dir / f"{building}.jsonl"), *agent_args(building)]
        if building == campus.leader:
            command += ["--scenario", scenario]
        procs.start(building, command, prefix_for(building))
    started = time.monotonic()
    for building in (b for b in campus.ids if b not in killed):
        process = procs.children[building]
        try:
            code = process.wait(max(1.0, timeout_s - (time.monotonic() - started)))
        except subprocess.TimeoutExpired:
            raise AssertionError(f"{building} did not finish:\n{procs.log(building)[-3000:]}"
                                 ) from None
        assert code == 0, f"{building} exited with {code}:\n{procs.log(building)[-3000:]}"
    wall = time.monotonic() - started
    for building in killed:  # a SIGKILL may cut the record's last line
        path = record_dir / f"{building}.jsonl"
        text = path.read_text()
        path.write_text(text[:text.rfind("\n") + 1])
    record = assemble({b: record_dir / f"{b}.jsonl" for b in campus.ids})
    return CampusRun(record=record, summaries={b: procs.summary(b) for b in campus.ids
                                               if b not in killed},
                     wall_s=wall)


def compare_with_simulator(run: CampusRun, campus: CampusConfig, mode: str,
                           scenario: str = "A") -> dict[str, float]:
    schedule = scenario_schedule(scenario)
    # the live run lasts TAIL_S after the event: the simulator's default tail, recovery or not
    sim = simulate(Campus.from_config(campus), schedule,
                   SimulationOptions(mode=mode, follow_recovery=False))
    reduction = (day_of_baseline(sim.time, sim.power, sim.counterfactual, schedule.start_s)
                 - sim.power).sum(axis=1)
    reference = commitment_tracking(sim.time, reduction, schedule)
    record = run.record
    assert len(record.time) == len(sim.time), (len(record.time), len(sim.time))
    np.testing.assert_array_equal(record.time, sim.time)
    distributed = record.kpis(schedule)
    settled = record.time >= schedule.start_s + 1800.0
    leader = record.ids.index(campus.leader)
    spread = np.abs(record.comfort_index - record.comfort_index[:, [leader]])
    sim_spread = np.abs(sim.comfort_index - sim.comfort_index[:, [leader]])
    return {
        "rms_distributed_kw": distributed.rms_error_kw,
        "rms_simulator_kw": reference.rms_error_kw,
        "rms_gap_pct_of_commitment": 100.0 * abs(distributed.rms_error_kw
                                                 - reference.rms_error_kw) / schedule.peak_kw,
        "max_power_gap_kw": float(np.max(np.abs(record.power - sim.power))),
        "max_consensus_gap": float(spread[settled].max()),
        "max_consensus_gap_simulator": float(sim_spread[settled].max()),
        "stale_inputs": float(record.stale.sum()),
        "ticks": float(len(record.time)),
    }


# --- a campus started in the background (faults injected while it runs) ---------------------

class RunningCampus:
    """Meter and one agent per building started now, clock ``epoch`` after ``warmup_s``; each
    process stoppable (and restartable) by name while the campus runs."""

    def __init__(self, procs: Processes, campus: CampusConfig, record_dir: Path,
                 time_scale: float, start_s: float, duration_s: float,
                 connect_args: Callable[[str], list[str]],
                 agent_args: Callable[[str], list[str]] = lambda _: [],
                 env_for: Callable[[str], dict[str, str] | None] = lambda _: None,
                 mode: str | None = None, warmup_s: float = 15.0, prefix: str = "",
                 absent: Collection[str] = ()) -> None:
        """``prefix``: of every process's name (several campuses in one test); ``absent``:
        buildings whose agent is not started."""
        from edge_agent.clock.campus_clock import CampusClock
        from edge_agent.core.modes import DEFAULT_MODE

        self.procs, self.campus, self.record_dir = procs, campus, record_dir
        self.clock = CampusClock(epoch=time.time() + warmup_s, origin_s=start_s,
                                 time_scale=time_scale)
        common = ["--time-scale", repr(time_scale), "--epoch", repr(self.clock.epoch),
                  "--start", iso(start_s), "--duration", repr(duration_s),
                  "--zenoh-mode", "client"]
        self.commands: dict[str, list[str]] = {
            "meter": [PY, "-m", "edge_agent.cli.meter", *common, *connect_args("meter")]}
        for b in campus.ids:
            self.commands[b] = [PY, "-m", "edge_agent.cli.agent", *common, "--building", b,
                                "--mode", mode or DEFAULT_MODE, *connect_args(b),
                                "--plant-state", str(record_dir / f"{b}.plant.json"),
                                *agent_args(b)]
        self.env_for, self.prefix = env_for, prefix
        for name in ["meter", *campus.ids]:
            if name not in absent:
                self.start(name, name)

    def start(self, name: str, as_name: str) -> None:
        import os

        record = [] if name == "meter" else ["--record", str(self.record_dir / f"{as_name}.jsonl")]
        extra = self.env_for(name)
        env = None if extra is None else {**os.environ, **extra}
        log = (self.procs.log_dir / f"{self.prefix}{as_name}.log").open("wb")
        self.procs.children[self.prefix + as_name] = subprocess.Popen(
            [*self.commands[name], *record], stdout=log, stderr=log, stdin=subprocess.DEVNULL,
            cwd=ROOT, env=env)

    def wait(self, names: list[str], timeout_s: float) -> None:
        self.procs.wait_ok([self.prefix + n for n in names], timeout_s)


def start_routers(procs: Processes, endpoints: list[str], timeout_s: float = 20.0
                  ) -> dict[str, str]:
    """Meshed routers on loopback (router i connects to the earlier ones): name → zid."""
    zids = {}
    for i, endpoint in enumerate(endpoints):
        name = f"router-{i + 1}"
        command = [*ROUTER, "--listen", endpoint,
                   *[arg for other in endpoints[:i] for arg in ("--connect", other)]]
        ready = _ready_line(procs.start(name, command, stdout_pipe=True), timeout_s)
        if not ready.startswith("READY "):
            raise AssertionError(f"{name} did not start:\n{procs.log(name)}")
        zids[name] = ready.split()[1]
    return zids


def _ready_line(process: subprocess.Popen[bytes], timeout_s: float) -> str:
    out = process.stdout
    assert out is not None
    line: list[bytes] = []
    reader = threading.Thread(target=lambda: line.append(out.readline()), daemon=True)
    reader.start()
    reader.join(timeout_s)
    return line[0].decode(errors="replace") if line else ""


def hot_evening(tmp_path: Path) -> Path:
    """The embedded campus with the ambient held at 30 °C all day (a hot evening of events)."""
    text = DEFAULT_CAMPUS.read_text()
    head, tail = text.split("profile = [", 1)
    path = tmp_path / "campus.toml"
    path.write_text(head + 'profile = [{ time = "00:00", temperature = "30.0 degC" }]'
                    + tail.split("]", 1)[1])
    return path


def start_evening_campus(procs: Processes, record_dir: Path, campus_file: Path, ids: list[str],
                         zenoh: list[str], start_s: float, end_s: float, time_scale: float,
                         warmup_s: float = 8.0) -> Any:
    """The campus meter and one agent per building on an accelerated clock starting in
    ``warmup_s`` (the OpenADR tests: a VEN runs beside them); returns the campus clock."""
    from edge_agent.clock.campus_clock import CampusClock
    from edge_agent.core.modes import DEFAULT_MODE

    clock = CampusClock(epoch=time.time() + warmup_s, origin_s=start_s, time_scale=time_scale)
    common = ["--time-scale", repr(time_scale), "--epoch", repr(clock.epoch),
              "--start", iso(start_s), "--duration", repr(end_s - start_s),
              "--campus", str(campus_file)]
    procs.start("meter", [PY, "-m", "edge_agent.cli.meter", *common, *zenoh])
    for building in ids:
        procs.start(building, [PY, "-m", "edge_agent.cli.agent", *common, "--building", building,
                               "--mode", DEFAULT_MODE, *zenoh,
                               "--record", str(record_dir / f"{building}.jsonl")])
    return clock
