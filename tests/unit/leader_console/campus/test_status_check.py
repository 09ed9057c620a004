"""``status --check``: one line per problem; and the weather source status names."""

from __future__ import annotations

import time
from typing import Any

from edge_agent.config.campus import CampusConfig
from edge_agent.core.thermal import AmbientProfile
from edge_agent.net.wire import BuildingState, CampusMeter, Decoder
from leader_console.campus.link import CampusView
from leader_console.campus.status import campus_status, problems
from leader_console.planning.counterfactual import CampusCounterfactual

T = 1.7844e9  # a campus instant (2026-07-15 local afternoon)


def state(sender: str, **changes: Any) -> BuildingState:
    base: dict[str, Any] = dict(
        sender=sender, seq=3, tick=7, campus_time_s=T, wall_time_s=time.time(),
        comfort_index=0.51, comfort_rate=1e-5, input_effect=-2e-7, following=1.0,
        temperature_c=24.3, power_kw=221.0, ramp_kw_per_s=-0.4, measured_comfort_index=0.5)
    return BuildingState(**{**base, **changes})


def healthy_view(campus: CampusConfig) -> CampusView:
    view = CampusView()
    for b in campus.ids:
        view.states[b] = state(b)
        view.arrived[b] = time.time()
        view.alive.add(b)
    view.meter = CampusMeter(sender="meter", seq=1, tick=7, campus_time_s=T,
                             wall_time_s=time.time(), power_kw=900.0,
                             buildings=len(campus.ids), complete=True)
    return view


def check(campus: CampusConfig, view: CampusView, decoder: Decoder | None = None
          ) -> list[str]:
    status = campus_status(campus, view, CampusCounterfactual.from_config(campus), decoder)
    return problems(status, stale_after_s=30.0)


def test_a_healthy_campus_has_no_problem(campus_config: CampusConfig) -> None:
    assert check(campus_config, healthy_view(campus_config)) == []


def test_every_problem_is_one_line(campus_config: CampusConfig) -> None:
    view = healthy_view(campus_config)
    view.alive.discard("B1")  # crashed: its liveliness token went
    view.arrived["B2"] = time.time() - 120.0  # frozen host: the token lingers, no state
    view.states["B3"] = state("B3", isolated=True, following=0.0)
    view.states["B4"] = state("B4", fault="override", following=0.0)
    view.meter = view.meter.model_copy(update={"complete": False, "buildings": 5})
    decoder = Decoder()
    decoder.clock.observe("B5", time.time() + 3.0)  # B5's clock is 3 s ahead
    found = check(campus_config, view, decoder)
    assert found == [
        "B1: dead (last state 0 s ago, no liveliness)",
        "B2: dead (last state 120 s ago)",
        "B3: isolated from the leader (back to its baseline)",
        "B4: faulted (override, not following)",
        "B5: clock off by +3.00 s (beyond ±0.2 s)",
        "meter: incomplete at tick 7 (5 of 6 buildings)"]


def test_no_meter_and_no_state_are_problems(campus_config: CampusConfig) -> None:
    view = healthy_view(campus_config)
    view.meter = None
    del view.states["B5"], view.arrived["B5"]
    assert check(campus_config, view) == ["B5: dead (no state)",
                                          "meter: no campus meter reading"]


def test_status_names_the_weather_source(campus_config: CampusConfig) -> None:
    view = healthy_view(campus_config)
    model = CampusCounterfactual.from_config(campus_config)
    assert campus_status(campus_config, view, model)["weather"] == "daily profile"
    profile = AmbientProfile.of_campus(campus_config)
    view.states["B3"] = state("B3", outdoor_air_c=float(profile(T)) + 4.0)
    status = campus_status(campus_config, view, model)
    assert status["weather"].startswith("outdoor-air point of B3")
    assert abs(status["outdoor_air_c"] - (float(profile(T)) + 4.0)) < 0.01
