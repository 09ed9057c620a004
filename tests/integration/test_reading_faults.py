"""Issue 13's fault injection, on a running building: NaN, ±inf, a jump and a stuck value are
never fed to the observer; after the hold the building stops following (published on the wire),
the comfort guard keeps acting on the last good temperature, and the building rejoins.

An in-process EdgeAgent (the leader B0, so that no missing neighbour makes it isolated) with a
real Zenoh session on loopback, its SimulatedPlant wrapped by a Plant that corrupts chosen
ticks' readings.
"""

from __future__ import annotations

import json
import math
import threading
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh
from campus_time import at

from edge_agent.agent import AgentSettings, EdgeAgent
from edge_agent.clock.campus_clock import CampusClock
from edge_agent.config.campus import CampusConfig
from edge_agent.core.thermal import AmbientProfile, BuildingParameters, TemperatureSensor
from edge_agent.dashboard_feed import DashboardFeed
from edge_agent.net import keys
from edge_agent.net.session import ZenohOptions, close_session, free_port
from edge_agent.net.wire import BuildingState, Decoder
from edge_agent.plant.base import Measurement
from edge_agent.plant.simulated import SimulatedPlant
from edge_agent.reading_guard import GuardSettings
from edge_agent.tick_record import TickRecord

pytestmark = pytest.mark.integration

H, START, SCALE = 5.0, at("16:00"), 100.0
HOLD, REJOIN, STUCK = 3, 3, 4
FIRST = CampusClock.tick_at(START, H)  # the run's first tick; the ticks below count from it


class FaultyPlant:
    """A SimulatedPlant whose readings at chosen ticks are replaced; records what it served
    and whether each period was commanded or released."""

    def __init__(self, inner: SimulatedPlant, faults: dict[int, Any]) -> None:
        self.inner = inner
        self.faults = faults
        self.served: dict[int, Measurement] = {}
        self.calls: dict[int, str] = {}
        self.heat: dict[int, float] = {}  # tick → °C added to the room (a heat gain)
        self.closed = False

    @staticmethod
    def tick(t: float) -> int:
        return round((t - START) / H)

    def read(self, campus_time_s: float) -> Measurement:
        k = self.tick(campus_time_s)
        if k in self.heat:
            self.inner.plant.temperature = self.inner.plant.temperature + self.heat[k]
        reading = self.inner.read(campus_time_s)
        if k in self.faults:
            reading = self.faults[k](reading, self.served)
        self.served[k] = reading
        return reading

    def command_ramp(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float,
                     accepted_kw: float | None = None, held: bool = False) -> None:
        self.calls[self.tick(campus_time_s)] = "command"
        self.inner.command_ramp(ramp_kw_per_s, campus_time_s, step_s, accepted_kw, held)

    def release(self, ramp_kw_per_s: float, campus_time_s: float, step_s: float) -> None:
        self.calls[self.tick(campus_time_s)] = "release"
        self.inner.release(ramp_kw_per_s, campus_time_s, step_s)

    def true_temperature(self) -> float | None:
        return self.inner.true_temperature()

    def controlled_power(self) -> float | None:
        return None

    def close(self) -> None:
        self.closed = True


def nan_temperature(m: Measurement, _: Any) -> Measurement:
    return replace(m, temperature_c=math.nan)


def inf_power(m: Measurement, _: Any) -> Measurement:
    return replace(m, power_kw=math.inf)


def minus_inf_temperature(m: Measurement, _: Any) -> Measurement:
    return replace(m, temperature_c=-math.inf)


def jump(m: Measurement, _: Any) -> Measurement:
    return replace(m, temperature_c=m.temperature_c + 10.0)


def frozen_at(tick: int) -> Any:
    return lambda _m, served: served[tick]


# ticks: 10–13 bad (held 10–12, released from 13), good from 14 (rejoined at 16);
# 20–29 the tick-19 reading again (stuck from 23 = 19 + STUCK, released from 26), good from 30;
# 40–42 the room heats past the comfort guard, 43–50 NaN: the guard must keep cooling
FAULTS: dict[int, Any] = {10: nan_temperature, 11: inf_power, 12: minus_inf_temperature,
                          13: jump, **{k: frozen_at(19) for k in range(20, 30)},
                          **{k: nan_temperature for k in range(43, 51)}}
BAD = {10, 11, 12, 13, *range(23, 30), *range(43, 51)}


def test_bad_readings_never_reach_the_observer(campus_config: CampusConfig,
                                               tmp_path: Path) -> None:
    index = campus_config.ids.index("B0")
    params = BuildingParameters.from_config(campus_config.buildings).subset([index])
    ambient = AmbientProfile.of_campus(campus_config)
    inner = SimulatedPlant(params, ambient, TemperatureSensor(noise=0.01), START - H,
                           seed=3)
    plant = FaultyPlant(inner, FAULTS)
    plant.heat = {40: 1.3, 41: 1.3, 42: 1.3}  # 25 °C → ~28.9 °C > 25 + 2 + 1 (guard)
    clock = CampusClock(epoch=time.time() + 0.5, origin_s=START, time_scale=SCALE)
    record = tmp_path / "B0.jsonl"
    settings = AgentSettings(mode="meter", clock=clock, duration_s=61 * H, record=record,
                             reading_guard=GuardSettings(hold_periods=HOLD,
                                                         rejoin_periods=REJOIN,
                                                         stuck_periods=STUCK))
    port = free_port()
    session = zenoh.open(ZenohOptions(mode="peer", listen=[f"tcp/127.0.0.1:{port}"],
                                      connect=[]).build())
    states: dict[int, BuildingState] = {}
    decoder = Decoder()
    agent = None
    try:
        def on_state(sample: zenoh.Sample) -> None:
            message = decoder.decode(sample.payload.to_bytes(), BuildingState,
                                     str(sample.key_expr), expected_sender="B0")
            if message is not None:
                states[message.tick - FIRST] = message

        subscriber = session.declare_subscriber(keys.building_state(campus_config.name, "B0"),
                                                on_state)
        agent = EdgeAgent(campus_config, "B0", plant, session, settings)
        seen: list[tuple[float, float, float]] = []
        step = agent.core.step

        def spy(temperature: np.ndarray, power: np.ndarray, ambient_c: float,
                *args: Any, **kwargs: Any) -> Any:
            seen.append((float(temperature[0]), float(power[0]), float(ambient_c)))
            return step(temperature, power, ambient_c, *args, **kwargs)

        agent.core.step = spy  # type: ignore[method-assign]
        agent.declare()
        agent.run(threading.Event())
        time.sleep(0.2)
        subscriber.undeclare()
    finally:
        if agent is not None:
            agent.close()
        close_session(session)
    assert plant.closed  # EdgeAgent.close closes the plant

    rows = {r["tick"] - FIRST: r for r in map(json.loads, record.read_text().splitlines())}
    assert sorted(rows) == list(range(61))
    # the observer (core.step) never saw a bad value: every input finite, in range, and
    # never one of the injected readings
    assert len(seen) == 61
    for temperature, power, ambient_c in seen:
        assert all(math.isfinite(v) for v in (temperature, power, ambient_c))
        assert -50.0 <= temperature <= 80.0 and power >= 0.0
    for k in sorted(BAD):  # what control used instead: the last good reading, held
        good = plant.served[max(j for j in range(k) if j not in BAD)]
        assert (rows[k]["temperature_c"], rows[k]["power_kw"]) == (good.temperature_c,
                                                                   good.power_kw), k
    assert np.all(np.isfinite(agent.core.power_observer.comfort_estimate))
    assert agent.reading_guard.counts == {"non-finite": 3 + 8, "jump": 1, "stuck": 7}

    def following(k: int) -> bool:
        return states[k].following > 0.5

    # first fault: held three periods (still following), released at the fourth, rejoined
    # after three good readings; the actuator went back to the building's own control
    assert all(following(k) for k in range(0, 13))
    assert [states[k].fault for k in range(10, 14)] == ["non-finite"] * 3 + ["jump"]
    assert not any(following(k) for k in range(13, 16)) and following(16)
    assert [plant.calls[k] for k in range(12, 17)] == ["command", "release", "release",
                                                      "release", "command"]
    assert states[14].fault == "jump" and states[16].fault is None  # until rejoined
    # stuck: a frozen reading is good for STUCK − 1 periods, then bad
    assert all(following(k) for k in range(16, 26)) and not following(26)
    assert states[23].fault == "stuck" and following(30) is False and following(32)
    # the comfort guard acts on the last good temperature while the sensor is dead
    limit = float(params.ramp_limit[0])
    guard_on = [k for k in range(40, 61) if states[k].guard == 1]
    assert guard_on and guard_on[0] <= 42
    for k in range(43, 51):
        assert states[k].guard == 1 and rows[k]["ramp_kw_per_s"] == pytest.approx(limit)
        assert rows[k]["temperature_c"] == rows[42]["temperature_c"]  # held
        assert not following(k)
    assert plant.calls[47] == "release"  # released, the plant still cooled at +ū
    # the dashboard's events on change, from the tick records as the agent feeds them
    feed = DashboardFeed(None, agent.model, agent.log)  # type: ignore[arg-type]
    events = {k: feed.snapshot(TickRecord.from_json(rows[k])).events for k in range(61)}
    assert "readings: non-finite, holding" in events[10]
    assert "readings: jump, not following" in events[13]
    assert "readings good, following again" in events[16]
    assert "readings: stuck, holding" in events[23]
