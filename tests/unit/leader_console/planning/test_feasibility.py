"""The feasibility ceiling of a schedule."""

from __future__ import annotations

import numpy as np
from campus_time import at, scenario_schedule
from numpy.testing import assert_allclose

from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.trajectory import leader_trajectory
from leader_console.planning.feasibility import feasibility
from leader_console.simulation.simulate import Campus

T16 = at("16:00")


def test_feasibility_ceiling(campus: Campus) -> None:
    model, ambient = campus.params, campus.ambient
    c = scenario_schedule("C")
    check = feasibility(c, model, 0, ambient)
    # docs/design.md, campus facts: roughly 500–570 kW
    assert check.feasible and 500 < check.ceiling_kw < 570
    too_much = CommitmentSchedule.request(700.0, T16, 3600.0)
    refused = feasibility(too_much, model, 0, ambient)
    assert not refused.feasible
    assert refused.binding_building == "B1" and refused.binding_limit == "zero power"
    # at the ceiling, the binding building's required power touches zero
    at_ceiling = too_much.scaled(refused.ceiling_kw / 700.0)
    times = np.arange(at_ceiling.start_s, at_ceiling.end_s + 3600.0, 30.0)
    comfort, rate = leader_trajectory(at_ceiling, model, 0, times)
    need = model.counterfactual_power(ambient(times)[:, None]) - model.reduction_for_state(
        comfort[:, None], rate[:, None])
    assert_allclose(need.min(), 0.0, atol=1e-6 * refused.ceiling_kw)


def test_the_ceiling_follows_a_hotter_forecast_as_a_hotter_campus(campus: Campus) -> None:
    """issue 19: with a forecast 4 °C hotter than the profile, the ceiling is the one of the
    campus whose profile is 4 °C hotter, not the profile's."""
    from campus_time import CALENDAR, REFERENCE_DAY

    from edge_agent.core.weather import with_forecast

    profile = campus.ambient
    times = [CALENDAR.local_instant(REFERENCE_DAY, float(s)) for s in profile.times]
    forecast = with_forecast(profile, times, profile.temperatures + 4.0, "hot.csv")
    schedule = CommitmentSchedule.request(300.0, T16, 3600.0)
    edges = (campus.graph.source, campus.graph.target)
    usual = feasibility(schedule, campus.params, 0, profile, edges=edges)
    hot = feasibility(schedule, campus.under(forecast).params, 0, campus.under(forecast).ambient,
                      edges=edges)
    hotter_campus = feasibility(schedule, campus.params, 0, profile.shifted(4.0), edges=edges)
    assert_allclose(hot.ceiling_kw, hotter_campus.ceiling_kw, rtol=1e-12)
    assert abs(hot.ceiling_kw - usual.ceiling_kw) > 5.0  # it moved with the air


def test_a_building_with_a_short_setpoint_reach_lowers_the_ceiling_to_the_bands() -> None:
    """The commissioned EnergyPlus campus (τ of minutes: an hour's commitment is steady): the
    ceiling is the control bands', Σ f·Δθ/g, and a commitment just above it is refused."""
    from dataclasses import replace

    from deploy.energyplus.campus_plant import ENERGYPLUS_CAMPUS
    from edge_agent.config.campus import load_campus

    commissioned = ENERGYPLUS_CAMPUS.with_name("campus-energyplus-commissioned.toml")
    campus = Campus.from_config(load_campus(commissioned))
    model = replace(campus.params, setpoint_reach=np.ones(len(campus.params)))
    schedule = CommitmentSchedule.request(100.0, T16, 3600.0)
    full = feasibility(schedule, model, 0, campus.ambient)
    f = np.array([1.0, 0.4, 1.0, 0.25, 1.0, 1.0])
    short = feasibility(schedule, replace(model, setpoint_reach=f), 0, campus.ambient)
    band = model.tolerance / model.kelvin_per_kw
    assert full.binding_limit == short.binding_limit == "comfort band"
    assert_allclose(full.ceiling_kw, band.sum(), rtol=1e-4)
    assert_allclose(short.ceiling_kw, (f * band).sum(), rtol=1e-4)
    refused = feasibility(schedule.scaled(1.02 * short.ceiling_kw / 100.0),
                          replace(model, setpoint_reach=f), 0, campus.ambient)
    assert not refused.feasible
