"""Issue 22, portfolios: two campuses on one meshed pair of mTLS routers, kept apart by them.

``campus-certs --campus`` twice makes one CA, two meshed routers whose access control grants
each identity (common name ``<campus>.<id>``) only its own campus's keys ``dr/<campus>/…``,
and a client configuration per identity in ``<out>/<campus>/``.  The embedded campus (six
buildings, Scenario A, 300 kW) and a campus of three of its buildings (``north-campus``,
100 kW) run at once, at 40x from 15:55 to 16:30 (53 s).  While they
shed, a valid identity of the north campus (its B1) tries the other campus: a forged state on
the UCR campus's B1 key, a forged plan on its leader's key, and a subscription to all of it.
The routers drop all three (nothing of the UCR campus reaches it, while its own campus's keys
do), and both campuses deliver their commitment within 2 % RMS over the plateau.
"""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from campus_time import at, scenario_schedule
from support import PY, ROOT, RunningCampus, processes

from edge_agent.config.campus import DEFAULT_CAMPUS, CampusConfig, load_campus
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.net import keys
from edge_agent.net.session import free_port
from edge_agent.net.wire import BuildingState, LeaderPlan
from leader_console.simulation.records import assemble, read_record

pytestmark = pytest.mark.integration

T16 = at("16:00")
START, END = T16 - 300.0, T16 + 1800.0
SCALE = 40.0  # thirteen processes beside another campus test: a 125 ms tick
NORTH_KW = 100.0


def north_campus_file(directory: Path) -> Path:
    """B0, B1 and B2 of the embedded campus as a campus of their own."""
    text = DEFAULT_CAMPUS.read_text()
    head, rest = text.split("[[buildings]]", 1)
    blocks = ["[[buildings]]" + b for b in rest.split("[[buildings]]")]
    graph_at = blocks[-1].index("[graph]")
    tail = blocks[-1][graph_at:]
    blocks[-1] = blocks[-1][:graph_at]
    kept = [b for b in blocks if any(f'id = "{i}"' in b for i in ("B0", "B1", "B2"))]
    edges_start, edges_end = tail.index("edges = ["), tail.index("]\n", tail.index("edges = ["))
    tail = (tail[:edges_start] + 'edges = [\n    { from = "B0", to = "B1" },\n'
            '    { from = "B0", to = "B2" },\n' + tail[edges_end:])
    head = head.replace('name = "ucr-campus"', 'name = "north-campus"')
    path = directory / "north.toml"
    path.write_text(head + "".join(kept) + tail)
    return path


def delivered(record_dir: Path, ids: list[str], schedule: CommitmentSchedule
              ) -> dict[str, float]:
    """RMS and mean error of the campus reduction against the commitment, 16:07-16:28."""
    record = assemble({b: record_dir / f"{b}.jsonl" for b in ids})
    reduction = record.reduction(schedule.start_s)
    commitment = np.array([schedule.level_at(float(t)) for t in record.time])
    plateau = (record.time >= T16 + 420.0) & (record.time < T16 + 1680.0)
    error = reduction[plateau] - commitment[plateau]
    peak = float(commitment[plateau].max())
    return {"mean_kw": float(reduction[plateau].mean()),
            "rms_error_pct": 100.0 * float(np.sqrt(np.mean(error**2))) / peak}


def test_two_campuses_on_one_mesh_kept_apart(tmp_path: Path, campus_config: CampusConfig
                                             ) -> None:
    north_file = north_campus_file(tmp_path)
    north = load_campus(north_file)
    ports = [free_port(), free_port()]
    tls = tmp_path / "tls"
    subprocess.run([PY, "-m", "deploy.secure.make_certs", "--out", str(tls),
                    "--campus", str(DEFAULT_CAMPUS), "--campus", str(north_file),
                    *[a for p in ports for a in ("--router", f"127.0.0.1:{p}")]],
                   check=True, capture_output=True, cwd=ROOT, timeout=120)
    north_schedule = CommitmentSchedule.request(NORTH_KW, T16, 3600.0)
    (tmp_path / "north-plan.json").write_text(north_schedule.model_dump_json())
    campuses = {campus_config.name: (campus_config, DEFAULT_CAMPUS, ["--scenario", "A"]),
                north.name: (north, north_file, ["--schedule", str(tmp_path / "north-plan.json")])}
    seen: dict[str, int] = {"own": 0, "other": 0}
    with processes(tmp_path) as procs:
        for name in ("router-1", "router-2"):
            router = procs.start(name, [PY, "-m", "edge_agent.cli.router", "--config",
                                        str(tls / f"{name}.json5")], stdout_pipe=True)
            assert router.stdout is not None
            assert router.stdout.readline().startswith(b"READY"), procs.log(name)
        running = []
        for name, (config, campus_file, plan) in campuses.items():
            record_dir = tmp_path / name
            record_dir.mkdir()

            def zenoh_args(identity: str, name: str = name, campus_file: Path = campus_file
                           ) -> list[str]:
                return ["--campus", str(campus_file), "--config",
                        str(tls / name / f"{identity}.json5")]

            def leader_plan(b: str, config: CampusConfig = config,
                            plan: list[str] = plan) -> list[str]:
                return plan if b == config.leader else []

            running.append(RunningCampus(procs, config, record_dir, SCALE, START, END - START,
                                         zenoh_args, agent_args=leader_plan, warmup_s=15.0,
                                         prefix=f"{name}-"))
        clock = running[0].clock
        ucr = campus_config.name
        rogue = zenoh.open(zenoh.Config.from_file(str(tls / north.name / "B1.json5")))
        try:
            # what the routers hand it (its own puts are delivered locally, not through them)
            remote = zenoh.Locality.REMOTE
            rogue.declare_subscriber(f"dr/{ucr}/**", lambda _: seen.__setitem__(
                "other", seen["other"] + 1), allowed_origin=remote)
            rogue.declare_subscriber(f"dr/{north.name}/**", lambda _: seen.__setitem__(
                "own", seen["own"] + 1), allowed_origin=remote)
            first = clock.tick_at(T16 + 600.0, 5.0)
            for k in range(first, first + 24):  # 16:10-16:12, every tick
                t = clock.tick_time(k, 5.0)
                clock.sleep_until(t + 1.0)
                rogue.put(keys.building_state(ucr, "B1"), BuildingState(
                    sender="B1", seq=10**6 + k, tick=k, campus_time_s=t,
                    wall_time_s=time.time(), comfort_index=3.0, comfort_rate=1e-3,
                    input_effect=1e-4, temperature_c=35.0, power_kw=1.0, ramp_kw_per_s=0.0,
                    measured_comfort_index=3.0).encode())
                rogue.put(keys.leader_plan(ucr), LeaderPlan(
                    sender="console", seq=10**6 + k, tick=-1, campus_time_s=t,
                    wall_time_s=time.time(), plan_version=99,
                    schedule=scenario_schedule("C")).encode())
            for r in running:
                r.wait(["meter", *r.campus.ids], 120.0)
        finally:
            rogue.close()  # type: ignore[no-untyped-call]
        summaries = {b: procs.summary(f"{ucr}-{b}") for b in campus_config.ids}
    results = {ucr: delivered(tmp_path / ucr, list(campus_config.ids), scenario_schedule("A")),
               north.name: delivered(tmp_path / north.name, list(north.ids), north_schedule)}
    print("portfolio:", results, "rogue received", seen)
    assert seen["other"] == 0 and seen["own"] > 0, seen
    rows = {b: read_record(tmp_path / ucr / f"{b}.jsonl") for b in campus_config.ids}
    versions = {r["plan_version"] for r in rows["B0"] if r["time_s"] >= T16}
    assert len(versions) == 1 and 99 not in versions, versions  # Scenario A, never the forged
    assert all(r["neighbour_rows"]["B1"][0] < 1.0 for r in rows["B3"])  # never the forged 3.0
    for b in campus_config.ids:  # the routers dropped them: not even a rejection at the agents
        assert sum(summaries[b]["rejected"].values()) == 0, summaries[b]
    for name, result in results.items():
        assert result["rms_error_pct"] <= 2.0, (name, result)
