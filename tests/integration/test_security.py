"""The secure profile: TLS with mutual authentication and the router's access control.

``deploy/secure/make_certs.py`` makes a test CA and every identity's certificate; the Python
router runs the rendered ``router.json5``.  The leader B0 and its out-neighbour B1 run as agent
processes with their own certificates.  A rogue process holding a valid certificate of another
identity (B3) tries to publish a leader plan and B0's state: neither reaches anyone, while its
own key's data flows.  On ``dr/<campus>/leader/accepted`` only the leader answers (the rogue's
forged answer reaches no one) and only the console may ask (the leader's answer never
reaches the rogue).  Certificates of another CA, no client certificate and plain TCP are
refused at connect.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
import zenoh
from campus_time import at, iso, scenario_schedule
from support import PY, ROUTER, processes, wait_for

from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import CampusConfig
from edge_agent.net import keys
from edge_agent.net.session import free_port
from edge_agent.net.wire import AcceptedPlan, BuildingState, LeaderPlan
from leader_console.simulation.records import read_record

pytestmark = pytest.mark.integration

MAKE_CERTS = [PY, "-m", "deploy.secure.make_certs"]  # campus-certs
T16 = at("16:00")
SCALE, START, DURATION = 50.0, T16 - 60.0, 300.0


@pytest.fixture(scope="module")
def pki(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    dirs = {"good": tmp_path_factory.mktemp("pki"), "rogue": tmp_path_factory.mktemp("rogue")}
    for name, out in dirs.items():
        subprocess.run([*MAKE_CERTS, "--out", str(out), "--ca-name", f"{name} CA"],
                       check=True, capture_output=True)
    return dirs


def session_config(path: Path, endpoint: str, **changes: Any) -> zenoh.Config:
    config = zenoh.Config.from_file(str(path))
    settings = {"connect/endpoints": [endpoint], "connect/timeout_ms": 2000,
                "connect/exit_on_failure": True, **changes}
    for key, value in settings.items():
        config.insert_json5(key, json.dumps(value))
    return config


def start_secure_router(procs: Any, pki: dict[str, Path], endpoint: str) -> None:
    process = procs.start("router", [*ROUTER, "--config", str(pki["good"] / "router.json5"),
                                     "--listen", endpoint], stdout_pipe=True)
    assert process.stdout is not None
    assert process.stdout.readline().startswith(b"READY"), procs.log("router")


def accepted_replies(session: zenoh.Session, key: str, timeout_s: float) -> list[AcceptedPlan]:
    """Every answer to a query on ``key`` (none consolidated away)."""
    return [AcceptedPlan.model_validate_json(reply.ok.payload.to_bytes())
            for reply in session.get(key, target=zenoh.QueryTarget.ALL,
                                     consolidation=zenoh.ConsolidationMode.NONE,
                                     timeout=timeout_s)
            if reply.ok is not None]


def forge_accepted(key: str) -> Any:
    """The rogue's answer on the leader's key: a plan v99 'from B0'."""
    def on_query(query: zenoh.Query) -> None:
        query.reply(key, AcceptedPlan(sender="B0", seq=0, tick=0, campus_time_s=START,
                                      wall_time_s=time.time(), plan_version=99,
                                      schedule=scenario_schedule("C")).encode())
    return on_query


def test_rogue_identity_publishes_nothing_that_takes_effect(
        tmp_path: Path, campus_config: CampusConfig, pki: dict[str, Path]) -> None:
    good = pki["good"]
    endpoint = f"tls/127.0.0.1:{free_port()}"
    campus = campus_config.name
    # 8 s: two agents on TLS, up before the campus clock runs even on a loaded machine
    clock = CampusClock(epoch=time.time() + 8.0, origin_s=START, time_scale=SCALE)
    common = ["--mode", "meter", "--time-scale", repr(SCALE), "--epoch", repr(clock.epoch),
              "--start", iso(START), "--duration", repr(DURATION),
              "--zenoh-mode", "client", "--connect", endpoint]
    seen: list[tuple[str, bytes]] = []
    accepted: dict[str, list[AcceptedPlan]] = {}
    with processes(tmp_path) as procs:
        start_secure_router(procs, pki, endpoint)
        for b in ("B0", "B1"):
            procs.start(b, [PY, "-m", "edge_agent.cli.agent", "--building", b, *common,
                            "--config", str(good / f"{b}.json5"),
                            "--record", str(tmp_path / f"{b}.jsonl")])
        console = zenoh.open(session_config(good / "console.json5", endpoint))
        rogue = zenoh.open(session_config(good / "B3.json5", endpoint))
        try:
            console.declare_subscriber(f"dr/{campus}/**", lambda s: seen.append(
                (str(s.key_expr), s.payload.to_bytes())))
            accepted_key = keys.leader_accepted(campus)
            forged_queryable = rogue.declare_queryable(accepted_key, forge_accepted(accepted_key))
            clock.sleep_until(START + 20.0)
            # the plan is put once: the leader must be subscribed (its state says it is up)
            b0_state = keys.building_state(campus, "B0")
            wait_for(lambda: any(key == b0_state for key, _ in seen), 20.0, "B0's first state")
            plan = LeaderPlan(sender="console", seq=0, tick=-1, campus_time_s=START,
                              wall_time_s=time.time(), plan_version=1,
                              schedule=scenario_schedule("A"))
            console.put(keys.leader_plan(campus), plan.encode())
            first = CampusClock.tick_at(START, 5.0)
            for k in range(first + 12, first + 55):  # the rogue, every tick from 16:00 on
                t = clock.tick_time(k, 5.0)
                clock.sleep_until(t + 1.0)
                forged_plan = LeaderPlan(sender="console", seq=1000 + k, tick=-1,
                                         campus_time_s=t, wall_time_s=time.time(),
                                         plan_version=5 + k, schedule=scenario_schedule("C"))
                rogue.put(keys.leader_plan(campus), forged_plan.encode())
                forged_state = BuildingState(
                    sender="B0", seq=10**6 + k, tick=k, campus_time_s=t,
                    wall_time_s=time.time(), comfort_index=3.0, comfort_rate=1e-3,
                    input_effect=1e-4, temperature_c=35.0, power_kw=1.0, ramp_kw_per_s=0.0,
                    measured_comfort_index=3.0)
                rogue.put(keys.building_state(campus, "B0"), forged_state.encode())
                rogue.put(keys.building_state(campus, "B3"), b"rogue's own key")
                if k == first + 20:  # the leader follows v1 by now
                    accepted["console"] = accepted_replies(console, accepted_key, 2.0)
                    accepted["rogue"] = accepted_replies(rogue, accepted_key, 1.0)
            for b in ("B0", "B1"):
                assert procs.children[b].wait(30) == 0, procs.log(b)
            forged_queryable.undeclare()
        finally:
            for session in (rogue, console):
                session.close()  # type: ignore[no-untyped-call]
        summaries = {b: procs.summary(b) for b in ("B0", "B1")}
    rows = {b: read_record(tmp_path / f"{b}.jsonl") for b in ("B0", "B1")}
    assert all(r["plan_version"] == 1 for r in rows["B0"] if r["time_s"] >= T16), \
        {r["plan_version"] for r in rows["B0"]}
    # the console's plan and the leader's own participation message, once a tick (it hears its
    # own on the one path every agent does: edge_agent/link.py), nothing of the rogue's
    assert 1 < summaries["B0"]["accepted"] <= 1 + summaries["B0"]["ticks"], summaries["B0"]
    for r in rows["B1"]:
        assert r["neighbour_rows"]["B0"][0] < 1.0, r  # never the forged 3.0
    for b in ("B0", "B1"):
        # the router dropped them: not even a rejection at the agents
        assert sum(summaries[b]["rejected"].values()) == 0, summaries[b]
    keys_seen = {key for key, _ in seen}
    own = sum(1 for key, payload in seen if payload == b"rogue's own key")
    forged = [p for key, p in seen if key == keys.building_state(campus, "B0")
              and b'"comfort_index":3.0' in p]
    assert own == 43, own  # the rogue is connected, and may publish its own key
    assert not forged and keys.leader_plan(campus) in keys_seen  # the console's plan only
    assert sum(1 for key, _ in seen if key == keys.leader_plan(campus)) == 1
    # only the leader answers the console, with the plan it follows; the rogue may not ask
    assert [(a.sender, a.plan_version, a.schedule) for a in accepted["console"]] == \
        [("B0", 1, scenario_schedule("A"))], accepted["console"]
    # the router drops the rogue's query: the leader's answer never reaches it (it hears only
    # its own queryable, inside its own session)
    assert all(a.plan_version == 99 for a in accepted["rogue"]), accepted["rogue"]
    print(f"security: rogue sent 43 plans, 43 B0 states; delivered 0; own key 43; "
          f"leader plan_version {rows['B0'][-1]['plan_version']}; leader/accepted: the console "
          f"got {len(accepted['console'])} answer (B0's), the rogue "
          f"{sum(a.plan_version != 99 for a in accepted['rogue'])} from the leader")


@pytest.mark.parametrize("case", ["another CA", "no client certificate", "plain tcp",
                                  "no CA"])
def test_wrong_or_missing_credentials_are_refused(tmp_path: Path, pki: dict[str, Path],
                                                  case: str) -> None:
    port = free_port()
    endpoint = f"tls/127.0.0.1:{port}"
    good, rogue = pki["good"], pki["rogue"]
    tls = "transport/link/tls/"
    variants: dict[str, tuple[Path, dict[str, Any]]] = {
        "another CA": (rogue / "B3.json5", {}),
        "no client certificate": (good / "B3.json5", {tls + "connect_certificate": None,
                                                      tls + "connect_private_key": None}),
        "plain tcp": (good / "B3.json5", {"connect/endpoints": [f"tcp/127.0.0.1:{port}"],
                                          "transport/link/protocols": ["tcp"]}),
        # a client that trusts another CA does not accept the router either
        "no CA": (good / "B3.json5", {tls + "root_ca_certificate": str(rogue / "ca.pem")}),
    }
    path, changes = variants[case]
    with processes(tmp_path) as procs:
        start_secure_router(procs, pki, endpoint)
        ok = zenoh.open(session_config(good / "B3.json5", endpoint))  # the router is up
        ok.close()  # type: ignore[no-untyped-call]
        with pytest.raises(zenoh.ZError, match="Unable to connect"):
            zenoh.open(session_config(path, endpoint, **changes))
