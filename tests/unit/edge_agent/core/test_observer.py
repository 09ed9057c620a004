"""Super-twisting observer eq. (11)–(12): finite-time convergence noise-free, both schemes."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from edge_agent.core.observer import ObserverGains, sta_explicit, sta_implicit


def run(step_fn, h: float, duration: float, bound: float = 1.0
        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Observe y = δ1 = sin t (so δ2 = cos t, δ̈1 = −sin t, |φ| ≤ 1 = L) from a wrong start."""
    gains = ObserverGains.levant(np.array([bound]))
    a = np.zeros(1)
    estimate = np.array([[0.5, -2.0]])
    times = np.arange(0.0, duration, h) + h
    history = np.empty((len(times), 2))
    for k, t in enumerate(times):
        estimate = step_fn(estimate, np.array([np.sin(t)]), a, gains, h)
        history[k] = estimate[0]
    # forward Euler uses y(t_k) to step to t_k + h; the implicit step estimates δ(t_k)
    at = times + h if step_fn is sta_explicit else times
    return times, history, np.stack([np.sin(at), np.cos(at)], axis=1)


def test_levant_gains() -> None:
    gains = ObserverGains.levant(np.array([4.0]), 1.5, 1.1)
    assert_allclose(gains.kappa1, 3.0)
    assert_allclose(gains.kappa2, 4.4)


def test_explicit_converges_in_finite_time_to_a_chattering_band() -> None:
    times, est, truth = run(sta_explicit, 1e-3, 20.0)
    late = times > 8.0
    error = np.abs(est - truth)[late]
    assert error[:, 0].max() < 1e-4
    assert error[:, 1].max() < 2e-2
    early = times < 0.5
    assert np.abs(est - truth)[early][:, 1].max() > 0.5  # it did start far away


def test_implicit_slides_exactly_and_converges() -> None:
    times, est, truth = run(sta_implicit, 1e-2, 20.0)
    late = times > 8.0
    # on the sliding set the new output error is exactly zero (set-valued sign)
    assert np.count_nonzero(est[late, 0] != truth[late, 0]) == 0
    assert np.abs(est - truth)[late][:, 1].max() < 2e-2


def test_implicit_does_not_chatter_where_explicit_does() -> None:
    h = 2e-2
    times, explicit, truth = run(sta_explicit, h, 20.0)
    _, implicit, _ = run(sta_implicit, h, 20.0)
    late = times > 8.0

    def flips(rate: np.ndarray) -> int:
        # sign changes of the increments of δ̂2 beyond the true signal's own curvature
        residual = np.diff(rate - truth[:, 1])[late[1:]]
        signs = np.sign(residual[np.abs(residual) > 1e-12])
        return int(np.count_nonzero(signs[1:] != signs[:-1]))

    assert flips(explicit[:, 1]) > 10 * max(flips(implicit[:, 1]), 1)
    assert np.abs(implicit - truth)[late].max() < np.abs(explicit - truth)[late].max()


def test_constant_offset_is_a_fixed_point_of_both() -> None:
    # y = 0.3, δ2 = 0: an estimate that is already right stays right
    gains = ObserverGains.levant(np.array([1.0]))
    estimate = np.array([[0.3, 0.0]])
    for fn in (sta_explicit, sta_implicit):
        new = fn(estimate, np.array([0.3]), np.zeros(1), gains, 0.01)
        assert_allclose(new, estimate, atol=1e-15)


def test_implicit_with_a_nonzero_converges_to_the_exact_derivative() -> None:
    """A_i = [[0, 1], [0, a]] with a = −0.5: y = sin t is δ1, δ2 = cos t and the perturbation
    φ = δ̇2 − a δ2 = −sin t + 0.5 cos t, |φ| ≤ √1.25 < L = 1.5."""
    a, h = np.array([-0.5]), 1e-2
    gains = ObserverGains.levant(np.array([1.5]))
    estimate = np.array([[0.5, -2.0]])
    times = np.arange(0.0, 20.0, h) + h
    rate = np.empty(len(times))
    for k, t in enumerate(times):
        estimate = sta_implicit(estimate, np.array([np.sin(t)]), a, gains, h)
        rate[k] = estimate[0, 1]
    late = times > 8.0
    assert np.abs(rate[late] - np.cos(times[late])).max() < 2e-2
    assert np.abs(rate[:10] - np.cos(times[:10])).max() > 1.0  # it did start far away


def test_explicit_step_with_a_and_known_input_by_hand() -> None:
    # e = 0.5 − 0.2 = 0.3:  δ̂1 += h(δ̂2 + κ1√e) = 0.2 + 0.1(0.1 + 1.5√0.3)
    #                       δ̂2 += h(a δ̂2 + κ2 + b·u) = 0.1 + 0.1(−0.05 + 1.1 + 0.3)
    gains = ObserverGains.levant(np.array([1.0]))
    new = sta_explicit(np.array([[0.2, 0.1]]), np.array([0.5]), np.array([-0.5]), gains, 0.1,
                       known_input=0.3)
    assert_allclose(new, [[0.2 + 0.1 * (0.1 + 1.5 * np.sqrt(0.3)), 0.235]], rtol=1e-14)


def test_implicit_step_with_a_solves_backward_euler() -> None:
    """The new estimate satisfies the implicit scheme itself: σ = y − δ̂1⁺,
    δ̂1⁺ = δ̂1 + h(δ̂2⁺ + κ1|σ|^½ sgn σ), δ̂2⁺ = δ̂2 + h(a δ̂2⁺ + κ2 s + b·u), s ∈ sgn σ."""
    gains = ObserverGains.levant(np.array([1.0]))
    h, a, known = 0.1, -0.5, 0.3
    old = np.array([[0.2, 0.1]])
    for y in (0.5, 0.2 + 0.1 * 0.1 * 1.05):  # outside, then inside the sliding threshold
        new = sta_implicit(old, np.array([y]), np.array([a]), gains, h, known)
        sigma = y - new[0, 0]
        s = (new[0, 1] * (1 - h * a) - old[0, 1] - h * known) / (h * gains.kappa2[0])
        assert -1 - 1e-12 <= s <= 1 + 1e-12
        if sigma != 0:
            assert_allclose(s, np.sign(sigma), atol=1e-12)
        assert_allclose(new[0, 0], old[0, 0] + h * (new[0, 1] + gains.kappa1[0]
                                                   * np.sqrt(abs(sigma)) * np.sign(sigma)),
                        rtol=1e-12)
    assert sigma == 0.0  # the second output is reached exactly: sliding
