"""One control step of a set of buildings: estimate δ_i (eq. 10–12), then control (eq. 13–15).

The same object runs the whole campus inside the simulator and one building inside an edge
agent; it only ever sees its own buildings' measurements, what its in-neighbours published (one
row of ``SHARED_COLUMNS`` per in-edge) and, for the leader, the manager's plan.  The own-power
observer, the comfort guard and the open-loop baseline are collaborators with their own state;
:meth:`ConsensusCore.checkpoint` and :meth:`ConsensusCore.restore` are what a restarted agent
saves and resumes from (docs/design.md, "One implementation, two hosts").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from edge_agent.config.campus import ControlConfig
from edge_agent.core.arrays import FloatArray
from edge_agent.core.comfort_guard import ComfortGuard
from edge_agent.core.controller import (
    ControllerGains,
    ImplicitControl,
    control_explicit,
    saturate,
)
from edge_agent.core.finite import LastFinite, all_finite
from edge_agent.core.fixed_offset import FixedOffsetThermostat
from edge_agent.core.graph import InEdges
from edge_agent.core.modes import EstimationMode
from edge_agent.core.observer import ObserverGains, sta_explicit, sta_implicit
from edge_agent.core.open_loop import OpenLoopBaseline
from edge_agent.core.power_observer import PowerObserver
from edge_agent.core.saturation import Hysteresis
from edge_agent.core.thermal import BuildingParameters

# what a building publishes for its neighbours, one row per building (docs/design.md, "One
# implementation, two hosts", says what each column is)
SHARED_COLUMNS = ("comfort_index", "comfort_rate", "input_effect", "following")
COMFORT, RATE, INPUT_EFFECT, FOLLOWING = 0, 1, 2, 3


def initial_row(comfort_index: float) -> list[float]:
    """What a building's neighbours assume before its first message: settled, following."""
    return [comfort_index, 0.0, 0.0, 1.0]


# Residual perturbation of the known-input observer as a share of the worst case: what is left
# is (a_i − a_j)ξ_j, the ambient's drift and model error, orders below |b_i|·U_i.
KNOWN_INPUT_PERTURBATION_SHARE = 0.02


@dataclass(frozen=True)
class PlanReference:
    """The manager's plan at one instant, as the leader's virtual neighbour sees it."""

    comfort_index: float = 0.5  # ε_ref
    comfort_rate: float = 0.0  # ξ_ref [1/s]
    input_effect: float = 0.0  # dξ_ref/dt − a_0 ξ_ref: the plan's b·u as if it were B0 [1/s²]
    commitment_kw: float = 0.0  # R*(t), used only by the baselines (open loop, fixed offset)


@dataclass
class StepResult:
    ramp: FloatArray  # commanded u_i [kW/s]
    shared: FloatArray  # (n, 4) rows to publish, SHARED_COLUMNS
    consensus_estimate: FloatArray  # (n, 2) δ̂_i the controller used (δ̂_i1 ≈ y^δ_i, eq. 10)
    own_state: FloatArray  # (n, 2) the building's own (ε, ξ) as it shares them (ξ = 0: unknown)
    guard: NDArray[np.int8]  # +1 too warm, −1 too cold: the comfort guard overrode DR
    isolated: NDArray[np.bool_]  # no live source: returning to baseline at the ramp limit


@dataclass(frozen=True)
class ObserverCheckpoint:
    """What a restarted agent needs to resume its own-meter observer (meter modes): the bias
    ŵ per building (a slowly varying model offset) and the control periods run so far."""

    bias: tuple[float, ...]
    samples: int


def worst_case_perturbation(model: BuildingParameters, edges: InEdges,
                            source_ramp_limit: FloatArray) -> FloatArray:
    """|b_i|·max|U_i| with |U_i| ≤ d_i ū_i + Σ_j a_ij ū_j (Lemma 1, per building).

    d_i includes the leader's pin to the plan, whose equivalent input is bounded by ū_0.
    ``source_ramp_limit`` is ū_j of each in-edge's sender.
    """
    incoming = np.bincount(edges.target, weights=edges.weight * source_ramp_limit,
                           minlength=len(edges.degree))
    return np.abs(model.b) * (edges.degree * model.ramp_limit + incoming
                              + edges.pin * model.ramp_limit)


class ConsensusCore:
    """Observer (eq. 11–12 or a mode's alternative) and controller (eq. 13–15), vectorized."""

    def __init__(self, model: BuildingParameters, edges: InEdges, mode: EstimationMode,
                 control: ControlConfig, source_ramp_limit: FloatArray, campus_size: int,
                 sensor_quantization: float = 0.0) -> None:
        """``source_ramp_limit``: ū_j of each in-edge's sender; ``campus_size``: N of the
        open-loop baseline's equal fraction R*/N; ``sensor_quantization``: the temperature
        sensors' resolution [°C], known from their data sheet."""
        self.model = model
        self.edges = edges
        self.mode = mode
        self.step_s = control.step
        self.control = control
        n = len(model)
        self.n = n
        self._a = model.a
        self._b = model.b
        self.controller = ControllerGains.design(
            model.a, model.b, edges.degree, model.ramp_limit, control.rate_time_constant,
            control.comfort_time_constant if mode.slow_comfort_pole
            else control.rate_time_constant, control.switching_gain_fraction)
        share = control.perturbation_share * (KNOWN_INPUT_PERTURBATION_SHARE
                                              if mode.known_input else 1.0)
        bound = worst_case_perturbation(model, edges, source_ramp_limit)
        self.observer = ObserverGains.levant(share * bound, control.observer_k1,
                                             control.observer_k2)
        self._sta = sta_implicit if mode.discretization == "implicit" else sta_explicit
        gains, a, h = self.controller, model.a, control.step
        self._control: Callable[[FloatArray], FloatArray] = ImplicitControl(gains, a, h) \
            if mode.discretization == "implicit" \
            else lambda estimate: control_explicit(gains, estimate, a, h)
        self.power_observer = PowerObserver(model, control.step,
                                            control.meter_observer_time_constant,
                                            sensor_quantization)
        self.guard = ComfortGuard(model)
        self.open_loop = OpenLoopBaseline(model, campus_size, control.step)
        self.fixed_offset = FixedOffsetThermostat(model, control.step)
        self._lowpass = control.step / (control.lowpass_time_constant + control.step)
        # state
        self.estimate = np.zeros((n, 2))
        self.previous_output = np.zeros(n)
        self.previous_power = np.zeros(n)
        self.started = False
        # last line of defence: a non-finite reading is replaced by the last finite one, counted
        self.held_temperature = LastFinite(model.setpoint)
        self.held_power = LastFinite(np.zeros(n))
        self.held_ambient = LastFinite(model.setpoint.copy())  # with P = 0: settled
        # baseline above rated power: cannot follow (edge_agent/core/saturation.py)
        self.saturation = Hysteresis(model)
        # left out of today's events by the manager (edge_agent/core/participation.py): a
        # declared non-follower, back to its baseline like a saturated building (beyond the
        # paper; all False unless something is excluded)
        self.excluded = np.zeros(n, dtype=bool)
        self._live_cache: dict[bytes, tuple[InEdges, NDArray[np.bool_]]] = {}

    def checkpoint(self) -> ObserverCheckpoint:
        """The state a restarted agent resumes from (meaningful in meter modes)."""
        return ObserverCheckpoint(bias=tuple(float(b) for b in self.power_observer.bias),
                                  samples=self.power_observer.samples)

    def restore(self, checkpoint: ObserverCheckpoint, comfort_index: FloatArray,
                power: FloatArray) -> None:
        """Resume from ``checkpoint`` with the current measured ε and power (instead of
        assuming a settled building, as a first start does: wrong mid-event by the
        building's comfort rate)."""
        self.power_observer.restore(comfort_index, np.array(checkpoint.bias), checkpoint.samples)
        self.previous_power = np.asarray(power, dtype=np.float64).copy()
        self.started = True

    def step(self, temperature: FloatArray, power: FloatArray, ambient: FloatArray | float,
             neighbours: FloatArray, plan: PlanReference,
             alive: NDArray[np.bool_] | None = None) -> StepResult:
        """One control period.

        ``temperature`` and ``power`` are this set's own measurements, ``neighbours`` is one
        row of SHARED_COLUMNS per in-edge (``InEdges`` order), ``plan`` the manager's plan,
        ``alive`` (per in-edge, default all) whether that neighbour's data is fresh.

        Fail-safe semantics (docs/failsafe.md, beyond the paper): a stale neighbour is dropped
        from δ_i with the remaining weights renormalized; with no source left the building
        returns to its baseline at its ramp limit; past the comfort guard the occupants win.
        """
        h = self.step_s
        edges = self.edges
        if all_finite(temperature, power, ambient):
            self.held_temperature.remember(temperature)
            self.held_power.remember(power)
            self.held_ambient.remember(ambient)
        else:
            temperature = self.held_temperature.hold(temperature)
            power = self.held_power.hold(power)
            ambient = self.held_ambient.hold(ambient)
        isolated = np.zeros(self.n, dtype=bool)
        # a neighbour's non-finite row is dropped like a stale one (the decoder refuses them)
        usable = neighbours[:, FOLLOWING] > 0.5
        if not all_finite(neighbours):
            finite_rows = np.asarray(np.isfinite(neighbours).all(axis=1), dtype=bool)
            neighbours = np.where(finite_rows[:, None], neighbours, 0.0)
            usable &= finite_rows
        if alive is not None:
            usable &= alive
        if not np.all(usable):
            edges, isolated = self._live_edges(usable)
        comfort = self.model.comfort_index(temperature)
        own_rate = np.zeros(self.n)
        estimate = np.empty((self.n, 2))

        if self.mode.estimator == "open-loop":
            ramp = self.open_loop.ramp(power, ambient, plan.commitment_kw)
            estimate[:] = 0.0
        elif self.mode.estimator == "fixed-offset":
            ramp = self.fixed_offset.ramp(temperature, power, ambient, plan.commitment_kw > 0.0)
            estimate[:] = 0.0
        elif self.mode.estimator == "meter":
            comfort, own_rate = self.power_observer.update(comfort, power, ambient)
            estimate[:, 0] = edges.combine(comfort, neighbours[:, COMFORT], plan.comfort_index)
            estimate[:, 1] = edges.combine(own_rate, neighbours[:, RATE], plan.comfort_rate)
            self.estimate = estimate
            ramp = self._feedback(edges, neighbours, plan)
        else:
            estimate = self._output_estimate(edges, comfort, power, neighbours, plan)
            ramp = self._feedback(edges, neighbours, plan)

        not_following = self.saturation.update(ambient) | isolated | self.excluded
        if np.any(not_following):
            back = saturate((self._baseline_estimate(power, ambient) - power) / h,
                            self.model.ramp_limit)
            ramp = np.where(not_following, back, ramp)
        guard = self.guard.update(temperature)
        if guard.any():
            ramp = np.where(guard != 0, guard * self.model.ramp_limit, ramp)

        self.previous_power = power
        self.started = True
        shared = np.empty((self.n, len(SHARED_COLUMNS)))
        shared[:, COMFORT] = comfort
        shared[:, RATE] = own_rate
        shared[:, INPUT_EFFECT] = self._b * ramp
        shared[:, FOLLOWING] = (~not_following & (guard == 0)).astype(np.float64)
        return StepResult(ramp=ramp, shared=shared, consensus_estimate=estimate,
                          own_state=shared[:, :2], guard=guard, isolated=isolated)

    @property
    def saturated(self) -> NDArray[np.bool_]:
        """Buildings whose baseline exceeds their rated power (edge_agent/core/saturation.py)."""
        return self.saturation.state

    def _output_estimate(self, edges: InEdges, comfort: FloatArray, power: FloatArray,
                         neighbours: FloatArray, plan: PlanReference) -> FloatArray:
        """δ̂ from the consensus output y^δ of eq. (10): the STA observer (eq. 11–12), or the
        finite difference of y^δ (``fd`` modes, optionally low-passed)."""
        h = self.step_s
        mode = self.mode
        output = edges.combine(comfort, neighbours[:, COMFORT], plan.comfort_index)
        if not self.started:
            self.estimate[:, 0] = output
            self.previous_output = output
        if mode.estimator == "sta":
            known: FloatArray | float = 0.0
            if mode.known_input:
                # Σ a_ij (b_i u_i − b_j u_j): with heterogeneous b_i the paper's
                # (B_i − B_j)u_j of H_i is as large as B_i U_i, so neighbours publish b_j u_j
                applied = (power - self.previous_power) / h if self.started else 0.0 * power
                known = edges.combine(self._b * applied, neighbours[:, INPUT_EFFECT],
                                      plan.input_effect)
            estimate = self._sta(self.estimate, output, self._a, self.observer, h, known)
        else:
            estimate = np.empty((self.n, 2))
            derivative = (output - self.previous_output) / h
            estimate[:, 0] = output
            estimate[:, 1] = self.estimate[:, 1] + self._lowpass * (
                derivative - self.estimate[:, 1]) if mode.lowpass else derivative
        self.estimate = estimate
        self.previous_output = output
        return estimate

    def _live_edges(self, alive: NDArray[np.bool_]) -> tuple[InEdges, NDArray[np.bool_]]:
        key = np.asarray(alive, dtype=bool).tobytes()
        if key not in self._live_cache:
            self._live_cache[key] = self.edges.with_alive(np.asarray(alive, dtype=bool))
        return self._live_cache[key]

    def _baseline_estimate(self, power: FloatArray, ambient: FloatArray | float) -> FloatArray:
        """Power that holds the setpoint: ξ̂ = 0 at ε = ½ (with the meter observer's bias ŵ
        where there is one), else the model's n(θamb − θset)/(ηR)."""
        if self.mode.estimator == "meter":
            return self.power_observer.counterfactual_power(ambient)
        return np.asarray(self.model.counterfactual_power(ambient), dtype=np.float64)

    def _feedback(self, edges: InEdges, neighbours: FloatArray, plan: PlanReference
                  ) -> FloatArray:
        """eq. (13)–(15) on the current δ̂, plus (modes with ``feedforward``, beyond the paper)
        the neighbours' mean input effect: u_ff = (Σ a_ij b_j u_j + p_i b_0 u_ref)/(d_i b_i),
        which removes the per-hop lag of following a ramping leader."""
        v = self._control(self.estimate)
        if self.mode.feedforward:
            v = v + edges.neighbour_sum(neighbours[:, INPUT_EFFECT], plan.input_effect) / (
                edges.degree * self._b)
        return saturate(v, self.controller.ramp_limit)
