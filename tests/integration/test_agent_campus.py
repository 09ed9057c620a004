"""The six buildings as separate edge-agent processes over real zenoh sessions, across network
namespaces joined by veth links: Scenario A accelerated, compared with ``simulate()`` of the
same scenario and mode.

One run, across namespaces, stands for loopback too: every other campus test runs on
loopback, and a run on loopback is this one with shorter links (a loopback twin of it cost
85 s of CI and checked nothing this one does not).
"""

from __future__ import annotations

import subprocess
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from support import add_namespaces, compare_with_simulator, processes, run_campus, start_router

from edge_agent.config.campus import CampusConfig
from edge_agent.core.modes import DEFAULT_MODE
from edge_agent.net.session import free_port

pytestmark = pytest.mark.integration

# Scenario A (6600 campus s, 1320 ticks of 5 s) in about 66 s: a 50 ms period.  At 200x
# (25 ms) six agents beside another campus test on the 2-core CI machine were late for a
# fifth of their inputs (19.6 % in a full two-worker run), and more across namespaces
TIME_SCALE = 100.0


def check_agreement(result: dict[str, float]) -> None:
    # campus reduction RMS vs commitment within 2 % of the commitment of the simulator's
    assert result["rms_gap_pct_of_commitment"] < 2.0, result
    # every follower in consensus with the leader after settling (ε within 0.005, and no
    # further from the leader than in the in-process simulation by more than 0.001)
    assert result["max_consensus_gap"] < 0.005, result
    assert result["max_consensus_gap"] < result["max_consensus_gap_simulator"] + 1e-3, result
    # late messages happen on a loaded 2-core VM at 25 ms periods, but must stay rare
    # (at 200x: 10.5 % and 19.6 % seen in full two-worker runs; at 100x the bound is 15 %)
    assert result["stale_inputs"] < 0.15 * result["ticks"] * 6, result


# --- network namespaces --------------------------------------------------------------------

def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=False)


@pytest.fixture
def namespaces() -> Iterator[dict[str, str]]:
    """Three namespaces: the router's and two of agents, each agent one joined to the router's
    by its own veth link (10.77.1.0/24 and 10.77.2.0/24)."""
    tag = uuid.uuid4().hex[:6]
    names = {"router": f"dr-r-{tag}", "a": f"dr-a-{tag}", "b": f"dr-b-{tag}"}
    created: list[str] = []
    try:
        add_namespaces(names.values(), created)
        for k, side in enumerate(("a", "b"), start=1):
            left, right = f"vr{side}{tag}", f"v{side}{tag}"
            steps = [
                ("link", "add", left, "type", "veth", "peer", "name", right),
                ("link", "set", left, "netns", names["router"]),
                ("link", "set", right, "netns", names[side]),
                ("-n", names["router"], "addr", "add", f"10.77.{k}.1/24", "dev", left),
                ("-n", names[side], "addr", "add", f"10.77.{k}.2/24", "dev", right),
                ("-n", names["router"], "link", "set", left, "up"),
                ("-n", names[side], "link", "set", right, "up"),
            ]
            for step in steps:
                result = _ip(*step)
                if result.returncode != 0:
                    pytest.skip(f"cannot build the veth links: ip {' '.join(step)}: "
                                f"{result.stderr.strip()}")
        for ns in names.values():
            _ip("-n", ns, "link", "set", "lo", "up")
        yield names
    finally:
        for ns in created:  # deleting a namespace removes its veth ends too
            _ip("netns", "del", ns)


def test_agent_campus_across_namespaces(tmp_path: Path, campus_config: CampusConfig,
                                        namespaces: dict[str, str]) -> None:
    port = free_port()
    # buildings alternate between the two agent namespaces, so every graph edge but one
    # crosses namespaces through the router (B0 a, B1 b, B2 a, B3 b, B4 a, B5 b; meter in b)
    side = {b: ("a", "b")[i % 2] for i, b in enumerate(campus_config.ids)}
    side["meter"] = "b"

    def connect_for(name: str) -> str:
        return f"tcp/10.77.{1 if side[name] == 'a' else 2}.1:{port}"

    def prefix_for(name: str) -> list[str]:
        return ["ip", "netns", "exec", namespaces[side[name]]]

    with processes(tmp_path) as procs:
        start_router(procs, [f"tcp/0.0.0.0:{port}"],
                     prefix=["ip", "netns", "exec", namespaces["router"]])
        run = run_campus(procs, campus_config, tmp_path, DEFAULT_MODE, TIME_SCALE,
                         connect_for=connect_for, prefix_for=prefix_for)
    result = compare_with_simulator(run, campus_config, DEFAULT_MODE)
    print("namespaces", run.wall_s, result)
    check_agreement(result)
    for building, summary in run.summaries.items():
        assert summary["ticks"] == result["ticks"], (building, summary)
        assert sum(summary["rejected"].values()) == 0, (building, summary)
