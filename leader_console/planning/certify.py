"""Check the paper's assumptions for a campus and a gain design, and evaluate Theorem 1.

Everything is computed literally from Section IV, in SI units (δ mixes ε [-] and ξ [1/s], so
norms are those of the paper's raw vectors):

- Assumption 1: L + D0 nonsingular (spanning tree rooted at B0); σ = ‖((L+D0)⊗I₂)⁻¹‖.
- Assumption 3: 𝒜 = 𝒜_d − ℬ(L+D0)𝒦 (eq. 20) Hurwitz; P from 𝒜ᵀP + P𝒜 = −Q with Q = I.
- Decay margin (eq. 30): λ_min(Q) > 2‖P‖√N c_H, c_H = α_A d* σ.
- eq. (16): ρ_max < v̄ = min ū_i; r_Ω of eq. (17).
- Observer gains: Moreno–Osorio (2012) sufficient condition on k1 = κ1/√L, k2 = κ2/L
  (k2 > 1, k1² > 4k2(k2+1)/(k2−1)), or exactly Levant's pair κ1 = 1.5√L, κ2 = 1.1L, proven
  finite-time stable by Seeber & Horn (2017), which is what the default design uses; any
  other pair is not certified (``observer_gains_covered``).
- Assumption 5's perturbation bound: the design's L_i against Δ_i = |b_i|Ū + d_H of Lemma 1
  (at zero consensus and observer error, its smallest value).
- Theorem 1 in the limit μ → ∞ (Remark 1): V_ρ^∞ = 4λ_max(P)γ1²/ᾱ1², the bounds of eq.
  (34)–(36) and the actuator-envelope condition V_ρ^∞ < λ_min(P) r_Ω².
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from edge_agent.core.arrays import FloatArray
from edge_agent.core.consensus import KNOWN_INPUT_PERTURBATION_SHARE, worst_case_perturbation
from edge_agent.core.controller import ControllerGains
from edge_agent.core.modes import EstimationMode
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.thermal import BuildingParameters
from edge_agent.core.trajectory import leader_trajectory
from leader_console.simulation.simulate import Campus


@dataclass(frozen=True)
class Check:
    name: str
    holds: bool
    detail: str


@dataclass
class Certificate:
    checks: list[Check] = field(default_factory=list)
    figures: dict[str, float] = field(default_factory=dict)
    closed_loop_eigenvalues: list[complex] = field(default_factory=list)

    @property
    def holds(self) -> bool:
        return all(c.holds for c in self.checks)

    def failing(self) -> list[Check]:
        return [c for c in self.checks if not c.holds]


def lyapunov(matrix: FloatArray, q: FloatArray) -> FloatArray:
    """P solving AᵀP + PA = −Q, by the Kronecker form (small systems)."""
    n = matrix.shape[0]
    identity = np.eye(n)
    operator = np.kron(identity, matrix.T) + np.kron(matrix.T, identity)
    solution = np.linalg.solve(operator, -q.reshape(-1, order="F"))
    p = solution.reshape((n, n), order="F")
    return np.asarray(0.5 * (p + p.T), dtype=np.float64)


def closed_loop_matrix(a: FloatArray, b: FloatArray, gain: FloatArray,
                       laplacian_pinned: FloatArray) -> FloatArray:
    """𝒜 = 𝒜_d − ℬ(L+D0)𝒦 of eq. (20), 2N × 2N."""
    n = len(a)
    a_d = np.zeros((2 * n, 2 * n))
    b_d = np.zeros((2 * n, n))
    k_d = np.zeros((n, 2 * n))
    for i in range(n):
        a_d[2 * i:2 * i + 2, 2 * i:2 * i + 2] = [[0.0, 1.0], [0.0, a[i]]]
        b_d[2 * i + 1, i] = b[i]
        k_d[i, 2 * i:2 * i + 2] = gain[i]
    return np.asarray(a_d - b_d @ laplacian_pinned @ k_d, dtype=np.float64)


@dataclass(frozen=True)
class _Loop:
    """The followers' designed loop (Assumption 3) and its Lyapunov certificate."""

    model: BuildingParameters  # the followers'
    degree: FloatArray
    gains: ControllerGains
    p_norm: float
    p_min: float
    slowest: float


def _closed_loop(cert: Certificate, campus: Campus, mode: EstimationMode,
                 pinned: FloatArray) -> _Loop | None:
    """Assumption 3 and P ≻ 0 for the gains the mode designs; None if 𝒜 is not Hurwitz."""
    params, graph, control = campus.params, campus.graph, campus.control
    followers = graph.followers
    degree = graph.in_degree()[followers]
    model = params.subset(followers)
    gains = ControllerGains.design(
        model.a, model.b, degree, model.ramp_limit, control.rate_time_constant,
        control.comfort_time_constant if mode.slow_comfort_pole else control.rate_time_constant,
        control.switching_gain_fraction)
    closed = closed_loop_matrix(model.a, model.b, gains.gain, pinned)
    eigenvalues = np.linalg.eigvals(closed)
    cert.closed_loop_eigenvalues = sorted(eigenvalues.tolist(), key=lambda z: z.real)
    hurwitz = bool(np.all(eigenvalues.real < 0))
    slowest = float(np.max(eigenvalues.real))
    cert.checks.append(Check("Assumption 3: closed loop 𝒜 (eq. 20) Hurwitz", hurwitz,
                             f"slowest eigenvalue real part {slowest:.3e} 1/s"))
    if not hurwitz:
        return None
    p = lyapunov(closed, np.eye(2 * len(followers)))
    p_eig = np.linalg.eigvalsh(p)
    p_norm, p_min = float(p_eig.max()), float(p_eig.min())
    cert.checks.append(Check("Lyapunov certificate P ≻ 0 with Q = I", p_min > 0,
                             f"λ(P) in [{p_min:.3e}, {p_norm:.3e}]"))
    return _Loop(model, degree, gains, p_norm, p_min, slowest)


LEVANT_PAIR = (1.5, 1.1)


def observer_gains_covered(k1: float, k2: float) -> tuple[bool, bool]:
    """(Moreno–Osorio 2012 met, Levant's pair) for normalized gains k1 = κ1/√L, k2 = κ2/L.

    Moreno–Osorio's sufficient condition is k2 > 1, k1² > 4k2(k2+1)/(k2−1).  Seeber & Horn
    (2017) prove finite-time stability of Levant's setting (k1, k2) = (1.5, 1.1) itself, not
    of a neighbourhood: a pair such as (1.5, 40) is covered by neither, since stability of the
    super-twisting algorithm needs k1 to grow with k2.
    """
    moreno = k2 > 1 and k1 * k1 > 4 * k2 * (k2 + 1) / (k2 - 1)
    levant = bool(np.isclose(k1, LEVANT_PAIR[0], rtol=1e-9, atol=0.0)
                  and np.isclose(k2, LEVANT_PAIR[1], rtol=1e-9, atol=0.0))
    return moreno, levant


def _observer_checks(cert: Certificate, campus: Campus, mode: EstimationMode, loop: _Loop,
                     d_star: float, u_all: float, d_h: float) -> None:
    """The STA observer's gains and Assumption 5 (its design bound against Lemma 1's)."""
    params, graph, control = campus.params, campus.graph, campus.control
    followers = graph.followers
    edges = graph.in_edges(followers)
    bound = worst_case_perturbation(loop.model, edges, params.ramp_limit[graph.source_index(
        followers)])
    share = control.perturbation_share * (KNOWN_INPUT_PERTURBATION_SHARE if mode.known_input
                                          else 1.0)
    design_bound = share * bound
    k1, k2 = control.observer_k1, control.observer_k2
    moreno, levant = observer_gains_covered(k1, k2)
    cert.checks.append(Check(
        "observer gains: Moreno–Osorio 2012 or Levant's pair (Seeber–Horn 2017)",
        moreno or levant,
        f"k1 = {k1}, k2 = {k2}: Moreno–Osorio {'met' if moreno else 'not met'}, "
        f"{'is' if levant else 'is not'} Levant's pair (1.5, 1.1)"))
    lemma_bound = np.abs(loop.model.b) * 2 * d_star * u_all + d_h
    enough = bool(np.all(design_bound >= lemma_bound))
    cert.checks.append(Check(
        "Assumption 5: design L_i ≥ Δ_i of Lemma 1 (|b_i|Ū + d_H)", enough,
        f"L_i in [{design_bound.min():.2e}, {design_bound.max():.2e}] 1/s², "
        f"Δ_i ≥ [{lemma_bound.min():.2e}, {lemma_bound.max():.2e}] 1/s², "
        f"of which d_H = {d_h:.2e} (α_A‖x̄0‖ is the literal, loose bound on (A_i−A_j)x_j)"))


def certify(campus: Campus, mode: EstimationMode, schedule: CommitmentSchedule) -> Certificate:
    cert = Certificate()
    params, graph, control = campus.params, campus.graph, campus.control
    n = len(graph.followers)
    laplacian, pinning = graph.paper_matrices()
    pinned = laplacian + pinning

    # Assumption 1
    spanning = graph.has_spanning_tree()
    cert.checks.append(Check("Assumption 1: spanning tree rooted at the leader", spanning,
                             "L + D0 nonsingular" if spanning else "L + D0 is singular: some "
                             "follower cannot be reached from the leader"))
    if not spanning or n == 0:
        return cert
    sigma = float(np.linalg.norm(np.linalg.inv(pinned), 2))
    loop = _closed_loop(cert, campus, mode, pinned)
    if loop is None:
        return cert
    p_norm, p_min = loop.p_norm, loop.p_min

    # Assumption 2 constants
    a_all, b_all = params.a, params.b
    alpha_a = float(np.max(np.abs(a_all[:, None] - a_all[None, :])))
    alpha_b = float(np.max(np.abs(b_all[:, None] - b_all[None, :])))
    d_star = float(np.max(loop.degree))
    u_all = float(np.max(params.ramp_limit))
    times = np.arange(schedule.start_s, schedule.end_s + 3600.0, control.step)
    comfort, rate = leader_trajectory(schedule, params, graph.leader, times)
    x0_bound = float(np.max(np.hypot(comfort, rate)))
    c_h = alpha_a * d_star * sigma
    d_h = alpha_a * d_star * x0_bound + alpha_b * d_star * u_all
    decay = 1.0 - 2.0 * p_norm * np.sqrt(n) * c_h  # λ_min(Q) = 1
    cert.checks.append(Check("decay margin (eq. 30): λmin(Q) > 2‖P‖√N c_H", decay > 0,
                             f"ᾱ1 = {decay:.3e} (c_H = {c_h:.3e}, ‖P‖ = {p_norm:.3e})"))

    rho_max = float(np.max(loop.gains.switching))
    v_bar = float(np.min(loop.model.ramp_limit))
    cert.checks.append(Check("eq. (16): ρ_max < v̄ = min ū_i", rho_max < v_bar,
                             f"ρ_max = {rho_max:.4f} kW/s, v̄ = {v_bar:.4f} kW/s"))
    r_omega = (v_bar - rho_max) / float(np.max(np.linalg.norm(loop.gains.gain, axis=1)))
    if mode.estimator == "sta":
        _observer_checks(cert, campus, mode, loop, d_star, u_all, d_h)

    # Theorem 1, μ → ∞
    b_norm = float(np.max(np.abs(loop.model.b)))
    pin_vector = np.diag(pinning)
    c_r = b_norm * float(np.linalg.norm(pinned, 2)) * rho_max * np.sqrt(n) + \
        b_norm * float(np.linalg.norm(pin_vector)) * float(params.ramp_limit[graph.leader])
    gamma1 = 2.0 * p_norm * (np.sqrt(n) * d_h + c_r)
    if decay > 0:
        v_rho = 4.0 * p_norm * gamma1 ** 2 / decay ** 2
        delta_bound = float(np.sqrt(v_rho / p_min))
        envelope = v_rho < p_min * r_omega ** 2
        cert.checks.append(Check("actuator envelope (Remark 1): V_ρ∞ < λmin(P) r_Ω²", envelope,
                                 f"V_ρ∞ = {v_rho:.3e}, λmin(P) r_Ω² = {p_min * r_omega**2:.3e}"))
        cert.figures.update({
            "V_rho_inf": v_rho,
            "consensus_error_bound": delta_bound,
            "tracking_error_bound": sigma * delta_bound,
        })
    cert.figures.update({"sigma": sigma, "c_H": c_h, "d_H": d_h, "c_R": c_r, "gamma_1": gamma1,
                         "r_Omega": r_omega, "rho_max": rho_max, "v_bar": v_bar,
                         "P_norm": p_norm, "P_min": p_min, "alpha_1": decay,
                         "x0_bound": x0_bound, "slowest_eigenvalue": loop.slowest})
    return cert
