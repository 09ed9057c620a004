"""Saturated sliding-mode consensus controller, eq. (13)–(15), and its gain design.

    v̂_i = −K_i δ̂_i − ρ_i sgn(K_i δ̂_i),      u_i = sat_ū(v̂_i)                 (eq. 14, 13)

K_i = [ω_f ω_s, ω_f + ω_s + a_i]/(b_i d_i), in normalized form, puts each building's poles at
−ω_f and −ω_s; ρ_i is a fraction of ū_i (eq. 16).  The sign term is evaluated ``explicit`` (as
published) or ``implicit`` (one step ahead, in closed form): docs/design.md, "The paper's
method" and "Beyond the paper", items 1 and 4.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edge_agent.core.arrays import FloatArray


@dataclass(frozen=True)
class ControllerGains:
    gain: FloatArray  # K_i, shape (n, 2) [kW/s per unit δ1, kW/s per unit δ2 (1/s)]
    switching: FloatArray  # ρ_i [kW/s]
    ramp_limit: FloatArray  # ū_i [kW/s]
    normalized_rate_gain: FloatArray  # k2 = ω_f + ω_s + a_i [1/s], for the implicit selection

    @classmethod
    def design(cls, a: FloatArray, b: FloatArray, degree: FloatArray, ramp_limit: FloatArray,
               rate_time_constant: float, comfort_time_constant: float,
               switching_fraction: float) -> ControllerGains:
        fast, slow = 1.0 / rate_time_constant, 1.0 / comfort_time_constant
        k1 = np.full_like(a, fast * slow)
        k2 = fast + slow + a
        scale = b * degree
        return cls(gain=np.stack([k1 / scale, k2 / scale], axis=1),
                   switching=switching_fraction * ramp_limit,
                   ramp_limit=np.asarray(ramp_limit, dtype=np.float64),
                   normalized_rate_gain=k2)


def sliding_variable(gains: ControllerGains, estimate: FloatArray) -> FloatArray:
    """σ_i = K_i δ̂_i [kW/s]."""
    return gains.gain[:, 0] * estimate[:, 0] + gains.gain[:, 1] * estimate[:, 1]


def saturate(value: FloatArray, limit: FloatArray) -> FloatArray:
    """eq. (13): sat_ū(v) = sgn(v)·min(|v|, ū)."""
    return np.minimum(np.maximum(value, -limit), limit)


def control_explicit(gains: ControllerGains, estimate: FloatArray, a: FloatArray, step: float
                     ) -> FloatArray:
    """eq. (14) as published: v̂ = −Kδ̂ − ρ sgn(Kδ̂); the caller saturates (eq. 15)."""
    sigma = sliding_variable(gains, estimate)
    return -sigma - gains.switching * np.sign(sigma)


def control_implicit(gains: ControllerGains, estimate: FloatArray, a: FloatArray, step: float
                     ) -> FloatArray:
    """eq. (14) with the implicit selection of sgn(Kδ̂), s = clip(σ_free/(h k2 ρ), −1, 1) for
    the predicted σ⁺ (docs/design.md, "Beyond the paper", item 1); not saturated."""
    return ImplicitControl(gains, a, step)(estimate)


class ImplicitControl:
    """:func:`control_implicit` with its constant terms computed once, for a step loop."""

    def __init__(self, gains: ControllerGains, a: FloatArray, step: float) -> None:
        k2 = gains.normalized_rate_gain
        self.gains = gains
        self._keep = 1.0 - step * k2
        self._drift = step * (gains.gain[:, 0] + gains.gain[:, 1] * a)
        width = step * k2 * gains.switching
        self._width = np.where(width > 0, width, 1.0)

    def __call__(self, estimate: FloatArray) -> FloatArray:
        sigma = sliding_variable(self.gains, estimate)
        free = self._keep * sigma + self._drift * estimate[:, 1]
        selection = np.minimum(np.maximum(free / self._width, -1.0), 1.0)
        return -sigma - self.gains.switching * selection
