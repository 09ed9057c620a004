"""Issue 19, a week of history: a campus settled on its own meter history, on calendar days.

The simulated campus runs in one process (the in-process simulator on each event day, the
thermal model's load with noise on the others) over 40 calendar days ending Friday
2026-07-10 and writes its meter history as the campus meter does: every minute, and on the
event days what the leader followed.  In the last week there are three events, each made
another way:

- Mon 07-06, 300 kW 16:00–17:00, committed by the manager on console 1 (``start``);
- Wed 07-08, 200 kW 15:00–16:00, the utility's OpenADR event ``ven-0708``, answered through
  the VEN (its store: opted in, 200 kW);
- Fri 07-10, 250 kW 16:00–17:00, made on console 1 and *adopted* by console 2, whose decision
  log holds only that adoption; settled from console 2;

and on Tue 07-07 a utility event the campus opted out of (never dispatched).  The look-back
holds two public holidays (Juneteenth 06-19 and Independence Day, observed 07-03) and degraded
intervals, as the meter writes them when a building's reading was held or modelled:
Thu 07-02 16:00–16:30 held (B2), Wed 07-01 11:30–11:50 modelled (B5), and the event day 07-10
itself 16:40–16:45 held (B3).

``leader-console settle`` (a process per event, as the manager runs it) must credit each event
with the right similar days: weekdays before it, not holidays, not the days of any event
(dispatched, whoever made the plan, or only sent by the utility), not days whose event or
adjustment window holds a held or modelled minute — and never count a held minute of the event
itself as metered load.
"""

from __future__ import annotations

import datetime as dt
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from campus_time import CALENDAR, at
from support import ROOT

from edge_agent.config.campus import load_campus
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.meter.history import IntervalAccumulator, MeterHistory, MeterReading
from leader_console.decisions.log import Decision, DecisionLog
from leader_console.openadr.signals import OadrEvent, RequestInterval
from leader_console.openadr.store import VenStore
from leader_console.settlement.history_sim import HistoryOptions, simulate_history, write_history
from leader_console.simulation.simulate import Campus

pytestmark = pytest.mark.integration

D = dt.date
MONDAY, TUESDAY, WEDNESDAY, FRIDAY = D(2026, 7, 6), D(2026, 7, 7), D(2026, 7, 8), D(2026, 7, 10)
HOLIDAYS = {D(2026, 6, 19), D(2026, 7, 3)}  # Juneteenth; Independence Day (observed)
HELD, MODELLED = (D(2026, 7, 2), "16:00", "16:30", "B2"), (D(2026, 7, 1), "11:30", "11:50", "B5")
HELD_ON_EVENT = (FRIDAY, "16:40", "16:45", "B3")
STEP_S = 5.0


def request(kw: float, day: dt.date, start: str) -> CommitmentSchedule:
    return CommitmentSchedule.request(kw, at(start, day), 3600.0, 300.0)


def degrade(history: MeterHistory, day: dt.date, start: str, end: str, building: str,
            quality: str) -> None:
    """Rewrite the minutes [start, end) of ``day`` as the meter writes them when
    ``building``'s reading was ``quality`` (held or modelled) at every tick."""
    first, last = at(start, day), at(end, day)
    old = {i.start_s: i for i in history.read(first, last)}
    minutes = IntervalAccumulator(STEP_S)
    written = []
    for k in range(round((last - first) / STEP_S) + 1):
        t = first + k * STEP_S
        source = old.get(t - t % 60.0)
        done = minutes.add(MeterReading(
            time_s=t, power_kw=source.mean_kw if source else 0.0, complete=True,
            held=(building,) if quality == "held" else (),
            modelled=(building,) if quality == "modelled" else (),
            commitment_kw=source.commitment_kw if source else None,
            plan_version=source.plan_version if source else None))
        if done is not None and done.start_s < last:
            written.append(done)
    history.extend(written)


def ven_event(store: VenStore, event_id: str, kw: float, day: dt.date, start: str,
              answer: str) -> None:
    begin = at(start, day)
    event = OadrEvent(event_id=event_id, modification_number=0, status="far",
                      signal_name="LOAD_DISPATCH", signal_type="delta",
                      intervals=(RequestInterval(start_s=begin, duration_s=3600.0, payload=kw,
                                                 reduce_kw=kw),),
                      start_s=begin, duration_s=3600.0, response_required=True)
    store.record_event(event_id, 0, event=event, request_id=f"req-{event_id}",
                       status="pending", received_s=begin - 86400.0)
    store.add_response(event_id, 0, "optIn" if answer == "opted-in" else "optOut",
                       who="manager", automatic=False, reason="test",
                       commit_kw=kw if answer == "opted-in" else None, status=answer)


def expected_similar(event_day: dt.date, window: tuple[str, str], others: set[dt.date],
                     degraded: list[tuple[dt.date, str, str, str]], first: dt.date
                     ) -> list[dt.date]:
    """From first principles: the 10 most recent weekdays before the event within the
    history, not holidays, not event days, no degraded minute in the event window or the
    3 hours ending 1 hour before it."""
    start = at(window[0], event_day) - CALENDAR.midnight(event_day)
    end = at(window[1], event_day) - CALENDAR.midnight(event_day)
    touched = set()
    for day, a, b, _ in degraded:
        lo, hi = at(a, day) - CALENDAR.midnight(day), at(b, day) - CALENDAR.midnight(day)
        if lo < end and hi > start - 4 * 3600 and not (hi <= start - 4 * 3600
                                                      or start - 3600 <= lo < start):
            touched.add(day)
    days = []
    d = event_day - dt.timedelta(days=1)
    while len(days) < 10 and d >= first:
        if d.weekday() < 5 and d not in HOLIDAYS | others | touched:
            days.append(d)
        d -= dt.timedelta(days=1)
    return days


def settle(tmp_path: Path, *event: str) -> dict[str, Any]:
    done = subprocess.run(
        [sys.executable, "-m", "leader_console.cli", "settle", *event, "--json", "--history",
         str(tmp_path / "history.sqlite"), "--ven-store", str(tmp_path / "ven.sqlite"),
         "--log", str(tmp_path / "console2.jsonl")],
        capture_output=True, text=True, timeout=120, cwd=ROOT, check=False)
    assert done.returncode == 0, done.stderr
    return dict(json.loads(done.stdout))


def test_a_week_of_events_settled_on_the_campus_own_history(tmp_path: Path) -> None:
    config = load_campus()
    campus = Campus.from_config(config)
    events = [request(300.0, MONDAY, "16:00"), request(200.0, WEDNESDAY, "15:00"),
              request(250.0, FRIDAY, "16:00")]
    started = time.perf_counter()
    # a steady summer (±0.3 °C day to day), so that a baseline misses by a few per cent
    sim = simulate_history(campus, events, HistoryOptions(days=40, event_day=FRIDAY,
                                                          weekends=True, seed=19,
                                                          peak_std_c=0.3))
    with MeterHistory(tmp_path / "history.sqlite") as history:
        write_history(history, sim, STEP_S, campus)
        for day, a, b, who in (HELD, HELD_ON_EVENT):
            degrade(history, day, a, b, who, "held")
        degrade(history, *MODELLED, "modelled")
    print(f"40 days simulated and written in {time.perf_counter() - started:.1f} s")
    store = VenStore(tmp_path / "ven.sqlite")
    try:
        ven_event(store, "ven-0708", 200.0, WEDNESDAY, "15:00", "opted-in")
        ven_event(store, "ven-0707", 150.0, TUESDAY, "16:00", "opted-out")
    finally:
        store.close()
    DecisionLog(tmp_path / "console2.jsonl").append(Decision(
        campus=config.name, operator="console-2", action="adopt", plan_version=3,
        wall_time_s=at("09:00", FRIDAY), campus_time_s=at("09:00", FRIDAY),
        schedule=events[2], request="(adopted)", preview={}, acknowledged=True,
        adopted_from=config.leader))

    first = sim.days[0]
    monday = settle(tmp_path, "2026-07-06", "16:00-17:00")
    ven = settle(tmp_path, "ven-0708")
    friday = settle(tmp_path, "2026-07-10", "16:00-17:00")
    # committed kWh: what the leader followed (a 5-min ramp up), or the VEN's flat opt-in
    cases = [(monday, MONDAY, ("16:00", "17:00"), set(), 300.0, 300.0 * 57.5 / 60),
             (ven, WEDNESDAY, ("15:00", "16:00"), {MONDAY, TUESDAY}, 200.0, 200.0),
             (friday, FRIDAY, ("16:00", "17:00"), {MONDAY, TUESDAY, WEDNESDAY}, 250.0,
              250.0 * 57.5 / 60)]
    for result, day, window, others, kw, committed_kwh in cases:
        similar = expected_similar(day, window, others, [HELD, MODELLED], first)
        assert [D.fromisoformat(d) for d in result["selected_days"]] == similar, result
        excluded = {D.fromisoformat(d): why for d, why in result["excluded_days"].items()}
        assert "Independence Day" in excluded[D(2026, 7, 3)]
        assert excluded[D(2026, 6, 19)].startswith("holiday")
        for other in others:
            assert excluded[other] == "event day", (day, other)
        totals = result["totals"]
        print(day, result["commitment_source"], totals)
        assert abs(totals["committed_kwh"] - committed_kwh) < 0.01 * kw
        if totals["credited_kwh"] is not None:  # credited what was committed, ±10 %
            assert abs(totals["credited_kwh"] - totals["committed_kwh"]) < 0.1 * kw, totals
    # held and modelled minutes are missing data, each where it falls
    assert monday["excluded_days"]["2026-07-02"].startswith("missing data")  # event window
    assert "2026-07-01" in monday["selected_days"]  # modelled 11:30–11:50: outside its windows
    assert ven["excluded_days"]["2026-07-01"].startswith("missing data")  # its adjustment
    assert "2026-07-02" in ven["selected_days"]  # held 16:00–16:30: after its event
    # the event's own held minutes are never metered load: that interval is not credited
    assert friday["missing_minutes"] == 5 and friday["totals"]["mean_credited_kw"] is None
    held_row = next(r for r in friday["intervals"] if r["start"].startswith("16:30"))
    assert held_row["metered_kw"] is None and held_row["credited_kw"] is None
    other_rows = [r for r in friday["intervals"] if not r["start"].startswith("16:30")]
    assert all(abs(r["credited_kw"] - 250.0) < 25.0 for r in other_rows[1:])
    # what each event committed: what the leader followed (the history), however it was made
    assert "plan v1" in monday["commitment_source"] and "plan v3" in friday["commitment_source"]
    assert ven["commitment_source"].startswith("VEN event ven-0708: 200 kW")
