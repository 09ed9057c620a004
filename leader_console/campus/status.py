"""The campus as ``leader-console status`` shows it: every building's state, the campus total
against the model's counterfactual and the commitment, from one
:class:`~leader_console.campus.link.CampusLink`; and what a monitoring system is told by
``status --check``: one line per problem."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from edge_agent.clock.offset import WARN_S
from edge_agent.config.campus import CampusConfig
from edge_agent.core.thermal import AmbientProfile
from edge_agent.core.weather import WeatherSource
from edge_agent.net.wire import Decoder
from leader_console.campus.link import CampusView
from leader_console.planning.counterfactual import CampusCounterfactual


@dataclass(frozen=True)
class BuildingRow:
    building: str
    alive: bool
    age_s: float | None
    power_kw: float | None
    baseline_kw: float
    temperature_c: float | None
    comfort_index: float | None
    rejected: int
    guard: int
    isolated: bool
    stale_neighbours: list[str]
    rejected_by_reason: dict[str, int]  # what this building refused, per reason
    clock_offset_s: float | None  # its wall clock against ours (edge_agent.clock.offset)
    clock_flagged: bool  # |offset| beyond clock_offset.WARN_S
    other_campus_digest: str | None  # its campus file's digest when it is not ours
    fault: str | None = None  # its reading guard's verdict ("override", "timeout", ...)
    following: bool = True
    excluded: bool = False  # it says it sits out today's events (edge_agent/core/participation)


def _senders(decoder: Decoder | None) -> tuple[dict[str, float], dict[str, str], float]:
    """What the console's own decoder knows of each sender: clock offset, foreign digest."""
    if decoder is None:
        return {}, {}, WARN_S
    return decoder.clock.offsets(), dict(decoder.campus.mismatched), decoder.clock.warn_s


def campus_status(campus: CampusConfig, view: CampusView, model: CampusCounterfactual,
                  decoder: Decoder | None = None, weather: WeatherSource | None = None
                  ) -> dict[str, Any]:
    """Status as plain data: per building, the campus total against baseline and commitment;
    with the console's ``decoder``, each sender's clock offset and campus-file mismatch; the
    weather the console's previews would use (``weather``: its ``--weather`` over the
    profile; a building's outdoor-air point wins)."""
    now = time.time()
    offsets, foreign, warn_s = _senders(decoder)
    with view.lock:
        states = dict(view.states)
        arrived = dict(view.arrived)
        alive = set(view.alive)
        meter = view.meter
    t = max((s.campus_time_s for s in states.values()), default=None)
    baseline = model.per_building_kw(t) if t is not None else np.full(len(campus.ids), np.nan)
    rows = []
    for i, building in enumerate(campus.ids):
        s = states.get(building)
        rows.append(BuildingRow(
            building=building, alive=building in alive,
            age_s=None if building not in arrived else now - arrived[building],
            power_kw=None if s is None else s.power_kw, baseline_kw=float(baseline[i]),
            temperature_c=None if s is None else s.temperature_c,
            comfort_index=None if s is None else s.measured_comfort_index,
            rejected=0 if s is None else sum(s.rejected.values()),
            guard=0 if s is None else s.guard, isolated=False if s is None else s.isolated,
            stale_neighbours=[] if s is None else list(s.stale_neighbours),
            fault=None if s is None else s.fault,
            following=True if s is None else s.following > 0.5,
            excluded=False if s is None else s.excluded,
            rejected_by_reason={} if s is None else {r: n for r, n in s.rejected.items() if n},
            clock_offset_s=offsets.get(building),
            clock_flagged=abs(offsets.get(building, 0.0)) > warn_s,
            other_campus_digest=foreign.get(building)))
    leader = states.get(campus.leader)
    total = sum(r.power_kw for r in rows if r.power_kw is not None)
    ambient = view.weather(weather or WeatherSource(AmbientProfile.of_campus(campus)))
    return {
        "campus": campus.name,
        "campus_time": None if t is None else campus.calendar.format(t, seconds=True),
        "campus_time_s": t,
        "buildings": [r.__dict__ for r in rows],
        "campus_power_kw": meter.power_kw if meter is not None else total,
        "campus_power_source": "meter" if meter is not None else "sum of building states",
        "campus_baseline_kw": float(np.nansum(baseline)),
        "commitment_kw": None if leader is None else leader.commitment_kw,
        "plan_version": None if leader is None else leader.plan_version,
        "campus_digest": None if decoder is None else decoder.campus.digest,
        "clock_warn_s": warn_s,
        "meter_clock_offset_s": offsets.get("meter"),
        "meter": None if meter is None else {"tick": meter.tick, "complete": meter.complete,
                                             "buildings": meter.buildings},
        "weather": ambient.source,
        "outdoor_air_c": None if t is None else round(float(ambient(t)), 2),
    }


def problems(status: dict[str, Any], stale_after_s: float) -> list[str]:
    """What ``status --check`` reports, one line each: a building dead (no liveliness, or no
    state for ``stale_after_s``), isolated or faulted; another campus file; the meter missing
    or incomplete; a clock off."""
    found = []
    for row in status["buildings"]:
        b = row["building"]
        if not row["alive"] or row["age_s"] is None or row["age_s"] > stale_after_s:
            age = "no state" if row["age_s"] is None else f"last state {row['age_s']:.0f} s ago"
            found.append(f"{b}: dead ({age}{'' if row['alive'] else ', no liveliness'})")
            continue
        if row["isolated"]:
            found.append(f"{b}: isolated from the leader (back to its baseline)")
        if row["fault"]:
            found.append(f"{b}: faulted ({row['fault']}"
                         + (", not following" if not row["following"] else ", holding") + ")")
        if row["other_campus_digest"]:
            found.append(f"{b}: runs another campus file (digest {row['other_campus_digest']})")
        if row["clock_flagged"]:
            found.append(f"{b}: clock off by {row['clock_offset_s']:+.2f} s "
                         f"(beyond ±{status['clock_warn_s']:g} s)")
    meter = status["meter"]
    if meter is None:
        found.append("meter: no campus meter reading")
    elif not meter["complete"]:
        found.append(f"meter: incomplete at tick {meter['tick']} ({meter['buildings']} of "
                     f"{len(status['buildings'])} buildings)")
    offset = status["meter_clock_offset_s"]
    if offset is not None and abs(offset) > status["clock_warn_s"]:
        found.append(f"meter: clock off by {offset:+.2f} s (beyond ±{status['clock_warn_s']:g} s)")
    return found


def _fmt(value: float | None, spec: str) -> str:
    return "—" if value is None else format(value, spec)


def _host_notes(row: dict[str, Any], ours: str | None) -> list[str]:
    """The host's problems: another campus file, a clock off, messages it refuses."""
    notes = []
    if row["other_campus_digest"]:
        notes.append(f"CAMPUS FILE DIFFERS (digest {row['other_campus_digest']}, ours {ours}): "
                     "its messages are rejected")
    if row["clock_flagged"]:
        notes.append(f"CLOCK OFF {row['clock_offset_s']:+.2f} s (is NTP running?)")
    if row["rejected_by_reason"]:
        notes.append("rejects " + ", ".join(f"{reason} {count}" for reason, count
                                            in sorted(row["rejected_by_reason"].items())))
    return notes


def render_status(status: dict[str, Any], active_plan: str | None) -> str:
    """The status table; ``active_plan``: the active plan's schedule, described;
    ``status["exclusions"]`` (if there): the decision log's exclusions not yet over."""
    lines = [f"campus {status['campus']}  {status['campus_time'] or '—'}  "
             f"plan v{status['plan_version']}" + (f"  {active_plan}" if active_plan
                                                  else "  (no active plan)")]
    if status.get("exclusions"):
        lines.append("excluded " + "; ".join(status["exclusions"]))
    lines.append(f"{'building':<9}{'alive':>6}{'age s':>7}{'P kW':>9}{'base kW':>9}"
                 f"{'red kW':>8}{'θ °C':>8}{'ε':>8}{'rej':>6}  notes")
    for row in status["buildings"]:
        power, base = row["power_kw"], row["baseline_kw"]
        notes = []
        if row.get("excluded"):
            notes.append("EXCLUDED today: baseline, nothing written to its BMS")
        if row["guard"]:
            notes.append("COMFORT GUARD")
        if row["isolated"]:
            notes.append("isolated: back to baseline")
        if row["stale_neighbours"]:
            notes.append("stale: " + ",".join(row["stale_neighbours"]))
        if row.get("fault"):
            notes.append(f"{row['fault'].upper()}: " + ("not following, BMS in control"
                                                        if not row["following"] else "holding"))
        notes += _host_notes(row, status["campus_digest"])
        lines.append(f"{row['building']:<9}{'yes' if row['alive'] else 'NO':>6}"
                     f"{_fmt(row['age_s'], '.1f'):>7}{_fmt(power, '.1f'):>9}{base:>9.1f}"
                     f"{_fmt(None if power is None else base - power, '.1f'):>8}"
                     f"{_fmt(row['temperature_c'], '.2f'):>8}"
                     f"{_fmt(row['comfort_index'], '.4f'):>8}{row['rejected']:>6}  "
                     + "; ".join(notes))
    total, base = status["campus_power_kw"], status["campus_baseline_kw"]
    lines.append(f"campus {total:.1f} kW ({status['campus_power_source']}) against model "
                 f"baseline {base:.1f} kW: reduction {base - total:.1f} kW, commitment "
                 f"{_fmt(status['commitment_kw'], '.1f')} kW")
    lines.append(f"weather {_fmt(status['outdoor_air_c'], '.1f')} °C outdoors: "
                 f"{status['weather']}")
    return "\n".join(lines)
