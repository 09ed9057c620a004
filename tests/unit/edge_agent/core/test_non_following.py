"""A building that stops following mid-event: the leader's trajectory lets the others carry its
share at once, without a jump, and takes it back at the building's ramp limit when it rejoins
(edge_agent/core/non_following.py); the wire change that carries who follows (v2, v1 still read)."""

from __future__ import annotations

import json
from collections.abc import Sequence

import numpy as np
import pytest
from campus_time import at
from numpy.testing import assert_allclose

from edge_agent.core.non_following import SETTLE_TICKS
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.trajectory import TrajectoryGenerator
from edge_agent.meter.campus_meter import (
    REJOIN_TICKS,
    UNHEARD_AFTER_TICKS,
    FollowingWatch,
    Reading,
    silent_and_unheard,
)
from edge_agent.net import keys
from edge_agent.net.liveliness import LivelinessTable
from edge_agent.net.wire import BuildingState, CampusMeter, Decoder, PowerReading
from leader_console.simulation.simulate import Campus

H = 5.0
T16 = at("16:00")
SCHEDULE = CommitmentSchedule.request(300.0, T16, 3600.0, ramp_s=300.0)
AMBIENT = 32.0
B3 = 3


def generator_at(campus: Campus, t_end: float) -> tuple[TrajectoryGenerator, float]:
    generator = TrajectoryGenerator(SCHEDULE, campus.params, 0, H)
    t = T16 - 60.0
    while t < t_end:
        generator.reference(t, ambient=AMBIENT)
        t += H
    return generator, t


def test_a_building_holding_its_share_changes_nothing(campus: Campus) -> None:
    """Left out while it still delivers its model share: ε_ref and ξ_ref do not move."""
    model = campus.params
    counted, t = generator_at(campus, T16 + 1200.0)
    alone, _ = generator_at(campus, T16 + 1200.0)
    share = float(model.reduction_for_state(counted.comfort_index, counted._rate)[B3])
    power = float(model.counterfactual_power(AMBIENT)[B3]) - share
    for _ in range(3):
        with_out = counted.reference(t, ambient=AMBIENT, not_following={B3: power})
        plain = alone.reference(t, ambient=AMBIENT)
        t += H
        assert list(counted.outside.reductions) == [B3]
        assert_allclose(with_out.comfort_index, plain.comfort_index, atol=1e-8)
        assert_allclose(with_out.comfort_rate, plain.comfort_rate, rtol=1e-2)


def test_a_building_back_at_baseline_is_carried_by_the_others(campus: Campus) -> None:
    model = campus.params
    generator, t = generator_at(campus, T16 + 1200.0)
    baseline = float(model.counterfactual_power(AMBIENT)[B3])
    before = generator.aggregate.slope_capacity
    for delivered in (0.0, -15.0):  # at its baseline, then rebounding above it
        ref = generator.reference(t, ambient=AMBIENT, not_following={B3: baseline - delivered})
        t += H
        followers = np.arange(len(model)) != B3
        carried = model.reduction_for_state(ref.comfort_index, ref.comfort_rate)[followers]
        assert_allclose(carried.sum() + delivered, 300.0, rtol=1e-9)
        assert generator.aggregate.slope_capacity < before


def test_a_rejoining_building_takes_its_share_back_at_its_ramp_limit(campus: Campus) -> None:
    model = campus.params
    generator, t = generator_at(campus, T16 + 1200.0)
    baseline = float(model.counterfactual_power(AMBIENT)[B3])
    generator.reference(t, ambient=AMBIENT, not_following={B3: baseline})
    t += H
    steps = 0
    seen = []
    while generator.outside.reductions:  # following again: not in the meter's list
        seen.append(generator.outside.reductions[B3])
        generator.reference(t, ambient=AMBIENT, not_following={})
        t += H
        steps += 1
        assert steps < 100
    step_kw = float(model.ramp_limit[B3]) * H
    diffs = np.diff(seen)
    up = int(np.argmax(diffs < 0.999 * step_kw))  # ū·h a tick, from 0 up to its share
    assert up >= 5
    assert_allclose(diffs[:up], step_kw, rtol=1e-9)
    assert np.all(np.abs(diffs[up:]) < step_kw)  # then with its share
    share = float(model.reduction_for_state(generator.comfort_index, generator._rate)[B3])
    # up at ū, then SETTLE_TICKS at its share before it is summed again
    assert steps == pytest.approx(share / step_kw + SETTLE_TICKS - 1, abs=1.5)
    assert generator.aggregate.slope_capacity == pytest.approx(model.flexibility.sum())


def test_nothing_is_redistributed_outside_an_event(campus: Campus) -> None:
    generator = TrajectoryGenerator(SCHEDULE, campus.params, 0, H)
    ref = generator.reference(T16 - 600.0, ambient=AMBIENT, not_following={B3: 0.0})
    assert not generator.outside.reductions and ref.comfort_rate == 0.0


def test_the_wire_says_who_follows_and_still_reads_v1() -> None:
    reading = PowerReading(sender="B3", seq=0, tick=4, campus_time_s=60.0, wall_time_s=1.0,
                           power_kw=80.0, following=False)
    assert json.loads(reading.encode())["schema_version"] == 3
    decoded = Decoder().decode(reading.encode(), PowerReading, "k", expected_sender="B3")
    assert decoded is not None and decoded.following is False
    old = {k: v for k, v in json.loads(reading.encode()).items() if k != "following"}
    v1 = Decoder().decode(json.dumps({**old, "schema_version": 1}).encode(), PowerReading, "k")
    assert v1 is not None and v1.following is True  # an older sender follows
    meter = {"schema_version": 1, "sender": "meter", "seq": 0, "tick": 0, "campus_time_s": 0.0,
             "wall_time_s": 1.0, "kind": "meter", "power_kw": 900.0, "buildings": 6,
             "complete": True}
    old_meter = Decoder().decode(json.dumps(meter).encode(), CampusMeter, "m")
    assert old_meter is not None and old_meter.not_following == {}
    decoder = Decoder()
    for bad in ({**meter, "schema_version": 4},):
        assert decoder.decode(json.dumps(bad).encode(), CampusMeter, "m") is None
    state = json.loads(BuildingState(
        sender="B1", seq=0, tick=0, campus_time_s=0.0, wall_time_s=1.0, comfort_index=0.5,
        comfort_rate=0.0, input_effect=0.0, temperature_c=24.0, power_kw=100.0,
        ramp_kw_per_s=0.0, measured_comfort_index=0.5).encode())
    # v3 (``excluded``, edge_agent/core/participation.py) is the newest BuildingState
    assert decoder.decode(json.dumps({**state, "schema_version": 4}).encode(), BuildingState,
                          "s") is None
    assert decoder.counts()["version"] == 2
    with pytest.raises(ValueError, match="less than or equal to 3"):
        BuildingState.model_validate({**state, "schema_version": 4})
    # a v2 reading (before the quality and the leader's plan) is a measured one, without a plan
    v2 = {k: v for k, v in json.loads(reading.encode()).items()
          if k not in ("quality", "plan_version", "commitment_kw")}
    decoded = Decoder().decode(json.dumps({**v2, "schema_version": 2}).encode(), PowerReading,
                               "k")
    assert decoded is not None and decoded.quality == "measured"
    assert decoded.commitment_kw is None


def rejoin_along(generator: TrajectoryGenerator, t: float, baseline: float,
                 path: Sequence[float]) -> float:
    """B3 following again, its meter saying it delivers each of ``path`` [kW] in turn: it
    stays counted by its meter, the followers carry the rest of the 300 kW; the next time."""
    model = generator.outside.model
    followers = np.arange(len(model)) != B3
    for delivered in path:
        ref = generator.reference(t, ambient=AMBIENT, not_following={},
                                  rejoining={B3: baseline - delivered})
        t += H
        assert generator.outside.reductions == {B3: pytest.approx(delivered)}
        carried = model.reduction_for_state(ref.comfort_index, ref.comfort_rate)[followers]
        assert_allclose(carried.sum() + delivered, 300.0, rtol=1e-9)
    return t


def test_a_rejoining_building_is_counted_by_its_meter_until_its_share_is_back(
        campus: Campus) -> None:
    model = campus.params
    generator, t = generator_at(campus, T16 + 1200.0)
    baseline = float(model.counterfactual_power(AMBIENT)[B3])
    generator.reference(t, ambient=AMBIENT, not_following={B3: baseline})
    t += H
    t = rejoin_along(generator, t, baseline, (-17.0, -5.0, 10.0))  # rebounding first
    share = float(model.reduction_for_state(generator.comfort_index, generator._rate)[B3])
    for _ in range(SETTLE_TICKS):  # its share is back: summed again after SETTLE_TICKS
        assert generator.outside.reductions
        generator.reference(t, ambient=AMBIENT, not_following={},
                            rejoining={B3: baseline - share})
        t += H
    assert not generator.outside.reductions


def test_a_rejoining_building_overshooting_its_share_stays_counted_by_its_meter(
        campus: Campus) -> None:
    """Catching up on the others' comfort it passes its share on the way: counted by its
    meter while it overshoots (the others give back what it delivers too much), summed only
    once it has been back at its share for SETTLE_TICKS."""
    model = campus.params
    generator, t = generator_at(campus, T16 + 1200.0)
    baseline = float(model.counterfactual_power(AMBIENT)[B3])
    generator.reference(t, ambient=AMBIENT, not_following={B3: baseline})
    t += H
    share = float(model.reduction_for_state(generator.comfort_index, generator._rate)[B3])
    step = float(model.ramp_limit[B3]) * H
    path = [*np.arange(0.0, share, step), *np.arange(share, 2.0 * share, step),
            *np.arange(2.0 * share, share, -step)]
    rejoin_along(generator, t, baseline, path)


def test_the_meter_lists_who_does_not_follow_and_who_rejoined_lately() -> None:
    def reading(kw: float, following: bool) -> Reading:
        return Reading(kw, following, "measured", None)
    watch = FollowingWatch()
    follows = {"B2": reading(150.0, True), "B3": reading(80.0, True)}
    assert watch.lists(0, follows) == ({}, {})
    assert watch.lists(1, {**follows, "B3": reading(85.0, False)}) == ({"B3": 85.0}, {})
    assert watch.lists(2, {**follows, "B3": reading(90.0, True)}) == ({}, {"B3": 90.0})
    assert watch.lists(2 + REJOIN_TICKS - 1, follows) == ({}, {"B3": 80.0})
    assert watch.lists(2 + REJOIN_TICKS, follows) == ({}, {})
    assert watch.lists(99, {"B2": None, "B3": reading(80.0, True)}) == ({}, {})


def test_a_building_never_heard_is_carried_by_the_others_from_the_first_ramp(
        campus: Campus) -> None:
    """Unheard (its controller never started: at its baseline): out of the sums with D = 0
    from the first tick of the event, the others carry the whole commitment."""
    model = campus.params
    generator, t = generator_at(campus, T16 + 60.0)
    for _ in range(4):
        ref = generator.reference(t, ambient=AMBIENT, not_following={}, unheard=[B3])
        assert generator.outside.reductions == {B3: 0.0}
        followers = np.arange(len(model)) != B3
        carried = model.reduction_for_state(ref.comfort_index, ref.comfort_rate)[followers]
        assert_allclose(carried.sum(), SCHEDULE.level_at(t), rtol=1e-9)
        t += H


def test_the_meter_lists_the_silent_as_not_following_and_the_unheard_apart() -> None:
    def reading(kw: float, following: bool) -> Reading:
        return Reading(kw, following, "measured", None)
    watch = FollowingWatch()
    follows = {"B2": reading(150.0, True), "B3": reading(80.0, True), "B5": None}
    # B3 silent: its last reading (following) held, listed as not following with its power
    assert watch.lists(0, follows, frozenset({"B3", "B5"})) == ({"B3": 80.0}, {})
    # B3's agent back (its token again), B5's first reading: both rejoin, by their meter
    back = {**follows, "B5": reading(60.0, True)}
    assert watch.lists(1, back) == ({}, {"B3": 80.0, "B5": 60.0})
    assert watch.lists(1 + REJOIN_TICKS, back) == ({}, {})


def test_silent_is_a_token_gone_and_unheard_is_neither_reading_nor_token() -> None:
    ids = ["B0", "B1", "B2", "B3"]
    table = LivelinessTable()

    def token(building: str, session: str) -> str:
        return keys.building_alive("c", building, session)
    for b in ("B0", "B1", "B2"):
        table.apply(token(b, "s" + b), put=True)
    table.apply(token("B2", "sB2"), put=False)  # B2's agent stopped
    table.apply(token("B0", "sB0"), put=False)  # the leader restarting: never listed
    heard = {"B0", "B1", "B2"}
    assert silent_and_unheard(ids, "B0", heard, table, 0) == ({"B2"}, frozenset())
    assert silent_and_unheard(ids, "B0", heard, table, UNHEARD_AFTER_TICKS) == \
        ({"B2"}, {"B3"})
    table.apply(token("B3", "sB3"), put=True)  # B3 started, no reading yet: counted on
    assert silent_and_unheard(ids, "B0", heard, table, 9) == ({"B2"}, frozenset())
    table.apply(token("B2", "new"), put=True)  # B2 restarted
    assert silent_and_unheard(ids, "B0", heard, table, 9) == (frozenset(), frozenset())


def test_the_meter_sends_v3_only_while_some_building_is_unheard() -> None:
    common = {"sender": "meter", "seq": 0, "tick": 0, "campus_time_s": 0.0,
              "wall_time_s": 1.0, "power_kw": 900.0, "buildings": 5, "complete": False}
    plain = CampusMeter(**common)
    assert "unheard" not in json.loads(plain.encode())  # a v2 reader's message, as before
    assert json.loads(plain.encode())["schema_version"] == 2
    listed = CampusMeter(**common, schema_version=3, unheard=("B3",))
    decoded = Decoder().decode(listed.encode(), CampusMeter, "m", expected_sender="meter")
    assert decoded is not None and decoded.unheard == ("B3",)
    with pytest.raises(ValueError, match="unheard: carried from schema_version 3"):
        CampusMeter(**common, unheard=("B3",))
