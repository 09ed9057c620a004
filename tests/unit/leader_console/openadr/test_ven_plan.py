"""Events → one plan: the sum of opted-in requests, merged with what already ran."""

from __future__ import annotations

from edge_agent.core.schedule import Change, CommitmentSchedule
from leader_console.openadr.plan import CampusTimeMap, Term, combined, merged

H = 3600.0
T16 = 16 * H


def test_campus_time_map_scales_wall_seconds() -> None:
    clock = CampusTimeMap(campus_s=T16, wall_s=1000.0, time_scale=100.0)
    assert clock.campus(1036.0) == T16 + H
    assert clock.wall(T16 + H) == 1036.0


def test_second_event_adds_a_stage_scenario_c() -> None:
    e1 = Term("E1", ((T16, T16 + 2 * H, 300.0),))
    e2 = Term("E2", ((T16 + H, T16 + 2 * H, 200.0),))
    plan = combined([e1, e2], ramp_s=300.0)
    assert plan is not None
    assert [(c.time_s, c.level_kw) for c in plan.changes] == [
        (T16, 300.0), (T16 + H, 500.0), (T16 + 2 * H, 0.0)]


def test_modification_keeps_the_past_and_revises_the_future_scenario_b() -> None:
    running = CommitmentSchedule.request(300.0, T16, H)
    modified = combined([Term("E1", ((T16, T16 + 120, 300.0), (T16 + 120, T16 + H, 100.0)))],
                        300.0)
    plan = merged(running, modified, now=T16 + 60, ramp_s=300.0)
    assert plan is not None
    assert [(c.time_s, c.level_kw) for c in plan.changes] == [
        (T16, 300.0), (T16 + 120, 100.0), (T16 + H, 0.0)]
    late = merged(running, modified, now=T16 + 600, ramp_s=300.0)  # confirmed after 16:02
    assert late is not None
    assert [(c.time_s, c.level_kw) for c in late.changes] == [
        (T16, 300.0), (T16 + 600, 100.0), (T16 + H, 0.0)]


def test_cancellation_stops_now_and_a_future_plan_becomes_zero() -> None:
    running = CommitmentSchedule.request(300.0, T16, H)
    stopped = merged(running, None, now=T16 + 600, ramp_s=300.0)
    assert stopped is not None and stopped.changes[-1] == Change(time_s=T16 + 600, level_kw=0.0)
    future = merged(running, None, now=T16 - 600, ramp_s=300.0)
    assert future is not None and future.peak_kw == 0.0
    assert merged(None, None, now=T16, ramp_s=300.0) is None


def test_commit_caps_an_event_and_late_opt_in_starts_now() -> None:
    term = Term("E1", ((T16, T16 + H, 350.0),))
    capped = Term(term.event_id, tuple((a, b, min(kw, 250.0)) for a, b, kw in term.pieces))
    plan = merged(None, combined([capped], 300.0), now=T16 + 60, ramp_s=300.0)
    assert plan is not None and plan.start_s == T16 + 60 and plan.peak_kw == 250.0


def test_edges_a_rounding_apart_are_one_change() -> None:
    e1 = Term("E1", ((T16, T16 + 2 * H + 1.3, 300.0),))
    e2 = Term("E2", ((T16 + H, T16 + 2 * H, 200.0),))
    plan = combined([e1, e2], ramp_s=300.0)
    assert plan is not None
    assert [c.level_kw for c in plan.changes] == [300.0, 500.0, 0.0]


def test_the_action_of_an_answer_is_the_console_command_it_amounts_to() -> None:
    from leader_console.decisions.log import Decision
    from leader_console.openadr.answer import choose_action

    running = CommitmentSchedule.request(300.0, T16, H)
    active = Decision(campus="c", operator="m", action="start", plan_version=1, wall_time_s=0.0,
                      campus_time_s=T16 - 600, schedule=running, request="", preview={})
    now = T16 + 60
    more = CommitmentSchedule(changes=(*running.changes[:1], Change(time_s=T16 + 1800,
                                                                    level_kw=500.0),
                                       Change(time_s=T16 + H + 0.4, level_kw=0.0)))
    less = merged(running, combined([Term("E", ((T16, T16 + 120, 300.0),
                                                (T16 + 120, T16 + H + 0.4, 100.0)))], 300.0),
                  now, 300.0)
    assert less is not None
    assert choose_action(running, None, now) == "start"
    assert choose_action(more, active, now) == "extend"  # Scenario C
    assert choose_action(less, active, now) == "revise"  # Scenario B, an edge 0.4 s off
    stop = merged(running, None, now, 300.0)
    assert stop is not None and choose_action(stop, active, now) == "stop"
    future = CommitmentSchedule.request(250.0, T16, H)  # a revision before the start
    early = active.model_copy(update={"campus_time_s": T16 - 900})
    assert choose_action(future, early, T16 - 600) == "revise"
