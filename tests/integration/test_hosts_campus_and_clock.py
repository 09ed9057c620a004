"""One campus file everywhere, and clock sanity, in one running campus.

B3's host has a stale campus file (one value differs: its own thermal resistance): every
receiver rejects its messages with the reason ``campus`` and logs it once per sender, B3 itself
rejects everyone else's; ``leader-console status`` names it; B4, its out-neighbour, leans on B2
alone and the rest of the campus follows as before.  B5's host clock runs 0.6 s ahead (the
test-only ``CAMPUS_DR_TEST_CLOCK_OFFSET_S``, docs/deploy.md): ``status`` flags its clock, no
other.  Numbers are printed (``pytest -s``).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from campus_time import at
from support import PY, ROOT, RunningCampus, processes, start_router

from edge_agent.config.campus import DEFAULT_CAMPUS, CampusConfig, load_campus
from edge_agent.config.digest import campus_digest
from edge_agent.net.session import free_port
from leader_console.simulation.records import read_record

pytestmark = pytest.mark.integration

T16 = at("16:00")
OFFSET_S = 0.6


def stale_copy(tmp: Path) -> Path:
    text = DEFAULT_CAMPUS.read_text()
    b3 = text.index('id = "B3"')
    changed = text[:b3] + text[b3:].replace('thermal_resistance = "1.00 degC/kW"',
                                            'thermal_resistance = "1.05 degC/kW"', 1)
    assert changed != text
    path = tmp / "campus-stale.toml"
    path.write_text(changed)
    return path


def test_stale_campus_file_and_shifted_clock(tmp_path: Path, campus_config: CampusConfig
                                             ) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    stale = stale_copy(tmp_path)
    assert campus_digest(load_campus(stale)) != campus_digest(campus_config)
    start_s, end_s = T16 - 300.0, T16 + 900.0
    with processes(tmp_path) as procs:
        start_router(procs, [endpoint])
        campus = RunningCampus(
            procs, campus_config, tmp_path, 30.0, start_s, end_s - start_s,
            lambda _: ["--connect", endpoint],
            agent_args=lambda b: {"B0": ["--scenario", "A"],
                                  "B3": ["--campus", str(stale)]}.get(b, []),
            env_for=lambda b: {"CAMPUS_DR_TEST_CLOCK_OFFSET_S": str(OFFSET_S)}
            if b == "B5" else None)
        campus.clock.sleep_until(T16 + 300.0)
        result = subprocess.run(
            [PY, "-m", "leader_console.cli", "status", "--json", "--wait", "10",
             "--connect", endpoint], capture_output=True, text=True, timeout=60, cwd=ROOT,
            check=False)
        campus.wait([*campus_config.ids, "meter"], timeout_s=120.0)
        summaries = {b: procs.summary(b) for b in campus_config.ids}
        logs = {b: procs.log(b) for b in [*campus_config.ids, "meter"]}
    assert result.returncode == 0, result.stderr
    status = json.loads(result.stdout)
    rows = {r["building"]: r for r in status["buildings"]}
    print("status:", {b: (r["other_campus_digest"], r["clock_offset_s"], r["clock_flagged"],
                          r["rejected_by_reason"]) for b, r in rows.items()})
    print("rejected:", {b: s["rejected"]["campus"] for b, s in summaries.items()})
    # the stale host: named by status, its messages refused by its out-neighbour and the meter
    assert rows["B3"]["other_campus_digest"] == campus_digest(load_campus(stale))
    assert all(rows[b]["other_campus_digest"] is None for b in rows if b != "B3")
    assert summaries["B4"]["rejected"]["campus"] > 0
    assert rows["B4"]["rejected_by_reason"].get("campus", 0) > 0
    assert summaries["B3"]["rejected"]["campus"] > 0  # it refuses B1's states too
    assert all(summaries[b]["rejected"]["campus"] == 0 for b in ("B0", "B1", "B2", "B5"))
    # logged once per sender, however many messages
    assert logs["B4"].count("B3 runs another campus file") == 1
    assert logs["meter"].count("B3 runs another campus file") == 1
    assert logs["B3"].count("B1 runs another campus file") == 1
    # the shifted clock: flagged, about +0.6 s; nobody else's
    assert rows["B5"]["clock_flagged"] and 0.4 < rows["B5"]["clock_offset_s"] <= OFFSET_S
    assert not any(rows[b]["clock_flagged"] for b in rows if b not in ("B5", "B3"))
    # the rest unaffected: B4 drops B3 but is not isolated; B0, B1, B2, B4 in consensus
    b4 = read_record(tmp_path / "B4.jsonl")
    # (the last ticks excluded: the neighbours' runs end a tick apart)
    settled = [r for r in b4 if T16 + 60.0 <= r["time_s"] < end_s - 60.0]
    assert all(not r["alive"]["B3"] and not r["isolated"] for r in settled)
    comfort = {b: {r["tick"]: r["comfort_index"] for r in read_record(tmp_path / f"{b}.jsonl")}
               for b in ("B0", "B1", "B2", "B4")}
    ticks = [r["tick"] for r in settled if all(r["tick"] in c for c in comfort.values())]
    gap = max(float(np.abs(comfort[b][k] - comfort["B0"][k])) for b in ("B1", "B2", "B4")
              for k in ticks if k * 5.0 + start_s >= T16 + 600.0)
    print(f"consensus gap of B1, B2, B4 to the leader from 16:10: {gap:.5f}")
    assert gap < 0.01, gap
