"""Thermal model eq. (1)–(6) against analytic results."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from edge_agent.core.thermal import (
    AmbientProfile,
    BuildingParameters,
    TemperatureSensor,
    ThermalPlant,
)
from leader_console.simulation.simulate import Campus


def test_coefficient_magnitudes_in_si(campus: Campus) -> None:
    p = campus.params
    # docs/design.md, campus facts: a ~ 1e-5 1/s, b ~ 1e-7 1/(kW·s); R·C between 7 and 19 hours
    assert np.all((np.abs(p.a) > 1e-6) & (np.abs(p.a) < 1e-4))
    assert np.all((np.abs(p.b) > 1e-8) & (np.abs(p.b) < 1e-6))
    tau_h = p.resistance * p.capacitance / 3600
    assert tau_h.min() >= 7 and tau_h.max() <= 19
    assert_allclose(p.a[0], -1 / (1.5 * 10 * 3600))
    assert_allclose(p.b[0], -2.5 / (2 * 2 * 10 * 3600 * 100))


def test_campus_draws_about_one_megawatt_at_30_degc(campus: Campus) -> None:
    baseline = campus.params.counterfactual_power(30.0)
    assert 950 < baseline.sum() < 1100
    # n(θamb − θset)/(ηR), B0: 100·5/(2.5·1.5)
    assert_allclose(baseline[0], 100 * 5 / (2.5 * 1.5))


def test_baseline_is_a_steady_state(campus: Campus) -> None:
    plant = ThermalPlant.at_setpoint(campus.params, 30.0)
    for _ in range(720):
        plant.step(np.zeros(6), 30.0, 5.0)
    assert_allclose(plant.temperature, campus.params.setpoint, atol=1e-9)


def test_free_response_is_exponential(campus: Campus) -> None:
    p = campus.params
    plant = ThermalPlant(p, p.setpoint.copy(), np.zeros(6))
    # all TCLs off: θ(t) = θamb + (θ0 − θamb) e^{−t/RC}
    for _ in range(360):
        plant.step(np.zeros(6), 30.0, 10.0)
    expected = 30.0 + (p.setpoint - 30.0) * np.exp(-3600.0 / (p.resistance * p.capacitance))
    assert_allclose(plant.temperature, expected, rtol=1e-12)
    # docs/design.md, campus facts: with every TCL off ε rises only about 0.06–0.23 per hour
    rise = p.comfort_index(plant.temperature) - 0.5
    assert rise.min() > 0.05 and rise.max() < 0.25


def test_comfort_rate_is_the_derivative_of_the_comfort_index(campus: Campus) -> None:
    p = campus.params
    power = 0.8 * p.counterfactual_power(29.0)
    plant = ThermalPlant(p, p.setpoint + 0.3, power)
    eps0 = p.comfort_index(plant.temperature)
    xi = p.comfort_rate(eps0, power, 29.0)  # eq. (4)
    plant.step(np.zeros(6), 29.0, 1.0)
    eps1 = p.comfort_index(plant.temperature)
    assert_allclose((eps1 - eps0) / 1.0, xi, rtol=1e-4)


def test_comfort_index_maps_band_to_unit_interval(campus: Campus) -> None:
    p = campus.params
    assert_allclose(p.comfort_index(p.setpoint), 0.5)
    assert_allclose(p.comfort_index(p.setpoint - p.tolerance), 0.0)
    assert_allclose(p.comfort_index(p.setpoint + p.tolerance), 1.0)
    assert_allclose(p.temperature(p.comfort_index(p.setpoint + 0.7)), p.setpoint + 0.7)


def test_reduction_mapping_of_a_shared_state(campus: Campus) -> None:
    """(ξ + |a|(ε − ½))/|b| is the reduction that eq. (4) needs, whatever the ambient."""
    p = campus.params
    eps, xi = 0.52, 8e-6
    reduction = p.reduction_for_state(eps, xi)
    for ambient in (27.0, 31.0):
        power = p.counterfactual_power(ambient) - reduction
        assert_allclose(p.comfort_rate(np.full(6, eps), power, ambient), xi, rtol=1e-9)


def test_power_respects_ramp_and_range(campus: Campus) -> None:
    p = campus.params
    plant = ThermalPlant(p, p.setpoint.copy(), np.full(6, 10.0))
    realised = plant.step(np.full(6, 100.0), 30.0, 5.0)
    assert_allclose(realised, p.ramp_limit)
    plant.step(np.full(6, -100.0), 30.0, 60.0)
    assert np.all(plant.power == 0.0)


def test_sensor_noise_and_quantization() -> None:
    rng = np.random.default_rng(1)
    truth = np.full(20000, 24.03)
    noisy = TemperatureSensor(noise=0.01).read(truth, rng)
    assert_allclose(noisy.std(), 0.01, rtol=0.05)
    quantized = TemperatureSensor(quantization=0.1).read(truth, rng)
    assert_allclose(quantized, 24.0)


def ambient_rate(profile: AmbientProfile, t: float) -> float:
    """dθ_amb/dt [°C/s] of the piecewise-linear profile (0 outside it)."""
    times, temps = profile.times, profile.temperatures
    k = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
    inside = times[0] <= t < times[-1]
    return float((temps[k + 1] - temps[k]) / (times[k + 1] - times[k])) if inside else 0.0


def test_ambient_profile_interpolates_and_holds() -> None:
    profile = AmbientProfile(np.array([0.0, 3600.0]), np.array([20.0, 22.0]))
    # by local time of day, the same every day: 10 s before midnight holds the evening's 22
    assert_allclose(profile(np.array([-10.0, 1800.0, 7200.0])), [22.0, 21.0, 22.0])
    assert_allclose(profile(np.array([1800.0 + 86400.0 * 400])), [21.0])
    assert_allclose(ambient_rate(profile, 1800.0), 2.0 / 3600)
    assert_allclose(ambient_rate(profile, 7200.0), 0.0)


def test_model_error_changes_only_r_and_c(campus: Campus) -> None:
    p = campus.params
    wrong = p.with_model_error(np.full(6, 1.1), np.full(6, 0.9))
    assert_allclose(wrong.resistance, 1.1 * p.resistance)
    assert_allclose(wrong.capacitance, 0.9 * p.capacitance)
    assert_allclose(wrong.tcl_count, p.tcl_count)
    assert isinstance(wrong, BuildingParameters)


def test_setpoint_reach_narrows_the_control_band_not_the_comfort_band(campus: Campus) -> None:
    """A building whose zones follow f of a setpoint move: ε spans f·Δθ (its reach), the
    comfort band stays Δθ, and the steady reduction at ε = 1 is f·Δθ/g, what it can shed."""
    from dataclasses import replace

    p = campus.params
    f = np.array([1.0, 0.5, 1.0, 0.25, 1.0, 0.8])
    q = replace(p, setpoint_reach=f)
    assert_allclose(q.control_band, f * p.tolerance)
    assert_allclose(q.tolerance, p.tolerance)
    assert_allclose(q.comfort_index(p.setpoint + f * p.tolerance), 1.0)
    assert_allclose(q.comfort_index(p.setpoint), 0.5)
    assert_allclose(q.temperature(np.ones(6)), p.setpoint + f * p.tolerance)
    assert_allclose(q.reduction_for_state(1.0, 0.0), f * p.tolerance / p.kelvin_per_kw)
    assert_allclose(q.b, p.b / f)
    # the baseline does not depend on it: the ambient term cancels with the band's scale
    assert_allclose(q.counterfactual_power(31.0), p.counterfactual_power(31.0))
    assert_allclose(q.subset([1, 3]).control_band, (f * p.tolerance)[[1, 3]])
    # f = 1 is the paper's eq. (4) exactly
    same = replace(p, setpoint_reach=np.ones(6))
    assert np.array_equal(same.b, p.b) and np.array_equal(same.r(30.0), p.r(30.0))
    assert_allclose(p.control_band, p.tolerance)
