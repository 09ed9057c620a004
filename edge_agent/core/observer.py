"""Super-twisting sliding-mode observer of the consensus error, eq. (11)–(12).

    d δ̂/dt = A_i δ̂ + ℓ_i(e_y) [+ B_i U_i],  e_y = y^δ − C δ̂,  ℓ_i(e) = (κ1|e|^½ sgn e, κ2 sgn e)

with A_i = [[0, 1], [0, a_i]]; the bracketed known input is not in the paper.  Two
discretizations with step h: ``explicit`` (forward Euler, as published) and ``implicit``
(backward Euler with the set-valued sign, in closed form): docs/design.md, "Beyond the paper",
items 1 and 2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edge_agent.core.arrays import FloatArray


@dataclass(frozen=True)
class ObserverGains:
    """κ1 = k1·√L, κ2 = k2·L (Levant 1998) for a perturbation bound L [1/s²] per building."""

    kappa1: FloatArray
    kappa2: FloatArray
    perturbation_bound: FloatArray

    @classmethod
    def levant(cls, perturbation_bound: FloatArray, k1: float = 1.5, k2: float = 1.1
               ) -> ObserverGains:
        bound = np.asarray(perturbation_bound, dtype=np.float64)
        return cls(kappa1=k1 * np.sqrt(bound), kappa2=k2 * bound, perturbation_bound=bound)


def sta_explicit(estimate: FloatArray, output: FloatArray, a: FloatArray, gains: ObserverGains,
                 step: float, known_input: FloatArray | float = 0.0) -> FloatArray:
    """One forward-Euler step of eq. (11); ``estimate`` is (n, 2) [δ̂1, δ̂2], returns the new one.

    ``known_input`` is b_i·U_i [1/s²] (zero for the paper's observer).
    """
    error = output - estimate[:, 0]
    sign = np.sign(error)
    new = np.empty_like(estimate)
    new[:, 0] = estimate[:, 0] + step * (estimate[:, 1] + gains.kappa1 * np.sqrt(np.abs(error))
                                         * sign)
    new[:, 1] = estimate[:, 1] + step * (a * estimate[:, 1] + gains.kappa2 * sign + known_input)
    return new


def sta_implicit(estimate: FloatArray, output: FloatArray, a: FloatArray, gains: ObserverGains,
                 step: float, known_input: FloatArray | float = 0.0) -> FloatArray:
    """One implicit (set-valued) step of eq. (11) in closed form: σ = 0 if |w| ≤ h²cκ2, else a
    quadratic in √|σ| (docs/design.md, "Beyond the paper", item 1)."""
    h = step
    c = 1.0 / (1.0 - h * a)
    rate_free = estimate[:, 1] + h * np.asarray(known_input)
    predicted = output - estimate[:, 0] - h * c * rate_free  # w
    threshold = h * h * c * gains.kappa2
    inside = np.abs(predicted) <= threshold
    safe_threshold = np.where(threshold > 0, threshold, 1.0)
    root = 0.5 * (-h * gains.kappa1 + np.sqrt((h * gains.kappa1) ** 2
                                              + 4.0 * np.maximum(np.abs(predicted) - threshold,
                                                                 0.0)))
    new_error = np.where(inside, 0.0, np.sign(predicted) * root * root)  # σ
    selection = np.where(inside, predicted / safe_threshold, np.sign(predicted))  # s
    new = np.empty_like(estimate)
    new[:, 1] = c * (rate_free + h * gains.kappa2 * selection)
    new[:, 0] = output - new_error
    return new
