"""The whole campus in one process, faster than real time.

Each step: the sensors read the true plant, the leader's trajectory generator gives the plan, the
:class:`~edge_agent.core.consensus.ConsensusCore` (the same code an edge agent runs for one
building) computes every building's ramp from its own measurements and what its in-neighbours
published one step earlier (as over a network), and the plant integrates.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Literal, overload

import numpy as np
from numpy.typing import NDArray

from edge_agent.clock.calendar import CampusCalendar
from edge_agent.config.campus import CampusConfig, ControlConfig, HolidayConfig
from edge_agent.core import saturation
from edge_agent.core.arrays import FloatArray
from edge_agent.core.consensus import ConsensusCore, PlanReference, StepResult, initial_row
from edge_agent.core.graph import CommunicationGraph
from edge_agent.core.modes import DEFAULT_MODE, EstimationMode, get_mode
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.thermal import (
    AmbientProfile,
    BuildingParameters,
    TemperatureSensor,
    ThermalPlant,
)
from edge_agent.core.trajectory import TrajectoryGenerator
from leader_console.simulation.kpi import EventTotals
from leader_console.simulation.rebound import RecoveryPlan, fit_and_plan, tail_of
from leader_console.simulation.streaming import KpiStream
from leader_console.simulation.true_consensus import consensus_over_time

# simulated time before the first change and after the last change has ramped (the launcher's
# campus runs the same window)
LEAD_S, TAIL_S = 900.0, 1800.0


@dataclass(frozen=True)
class Campus:
    """Everything the simulator needs about a campus, whether from a file or synthetic."""

    name: str
    params: BuildingParameters
    graph: CommunicationGraph
    ambient: AmbientProfile
    control: ControlConfig
    sensor_noise: float = 0.0
    sensor_quantization: float = 0.0
    holidays: HolidayConfig | None = None  # whose public holidays (settlement baselines)
    # left out of the event by the manager (edge_agent/core/participation.py): they draw
    # their baseline, shed nothing, and the others carry their share
    excluded: tuple[str, ...] = ()

    @classmethod
    def from_config(cls, config: CampusConfig) -> Campus:
        return cls(name=config.name, params=BuildingParameters.from_config(config.buildings),
                   graph=CommunicationGraph.from_config(config),
                   ambient=AmbientProfile.of_campus(config), control=config.control,
                   sensor_noise=config.sensors.temperature_noise,
                   sensor_quantization=config.sensors.temperature_quantization,
                   holidays=config.holidays)

    @property
    def leader(self) -> int:
        return self.graph.leader

    @property
    def calendar(self) -> CampusCalendar:
        """The campus's local days and times (its ambient profile's)."""
        return self.ambient.calendar

    def under(self, ambient: AmbientProfile) -> Campus:
        """The campus under other weather (a forecast, a live reading: edge_agent/core/
        weather.py), which the preview, the ceiling and the predicted credit then evaluate."""
        return replace(self, ambient=ambient)

    def without(self, buildings: tuple[str, ...]) -> Campus:
        """The campus with ``buildings`` excluded from the event (unknown ids refused)."""
        unknown = [b for b in buildings if b not in self.params.ids]
        if unknown:
            raise ValueError(f"unknown building(s) {', '.join(unknown)}: the campus has "
                             f"{', '.join(self.params.ids)}")
        return replace(self, excluded=tuple(b for b in self.params.ids if b in buildings))

    @property
    def excluded_mask(self) -> NDArray[np.bool_]:
        return np.array([b in self.excluded for b in self.params.ids], dtype=bool)


@dataclass(frozen=True)
class Outage:
    """A building's published data goes stale from ``start_s`` to ``end_s`` (its plant and
    controller keep running); its out-neighbours drop it from their consensus error."""

    building: str
    start_s: float
    end_s: float = float("inf")


@dataclass(frozen=True)
class SimulationOptions:
    mode: str = DEFAULT_MODE
    sensor_noise: float | None = None  # °C std; None: the campus file's
    quantization: float | None = None  # °C; None: the campus file's
    model_error: float = 0.0  # controllers' R and C off by up to this fraction
    seed: int = 0
    step: float | None = None  # s; None: the campus file's control.step
    lead_s: float = LEAD_S
    tail_s: float = TAIL_S
    outages: tuple[Outage, ...] = ()
    follow_recovery: bool = True  # extend the tail by the recovery's predicted duration


@dataclass
class SimulationResult:
    campus: Campus
    schedule: CommitmentSchedule
    mode: EstimationMode
    options: SimulationOptions
    model: BuildingParameters  # what the controllers believe
    time: FloatArray  # (T,)
    temperature: FloatArray  # (T, n) true
    measured_temperature: FloatArray  # (T, n)
    power: FloatArray  # (T, n) at the start of each step
    ramp: FloatArray  # (T, n) commanded u
    comfort_index: FloatArray  # (T, n) true ε
    comfort_rate: FloatArray  # (T, n) true ξ
    consensus_estimate: FloatArray  # (T, n, 2) δ̂
    reference: FloatArray  # (T, 2) ε_ref, ξ_ref
    commitment: FloatArray  # (T,) R*
    effective_commitment: FloatArray  # (T,) R* + campus-loop correction
    counterfactual: FloatArray  # (T, n) power that holds the setpoint, at most rated (true)
    guard: NDArray[np.int8]  # (T, n) comfort guard overriding DR (+1 too warm, −1 too cold)
    isolated: NDArray[np.bool_]  # (T, n) no live source: returning to baseline
    counted: NDArray[np.bool_]  # (T, n) the leader's sums S_a, S_b count the building
    saturated: NDArray[np.bool_]  # (T, n) the building's own saturation state (its core's)
    wall_time_s: float = 0.0
    recovery_plan: RecoveryPlan | None = None  # the one the run followed (None: plan again)

    @property
    def ids(self) -> tuple[str, ...]:
        return self.campus.params.ids

    @cached_property
    def consensus_error(self) -> FloatArray:
        """(T, n, 2) true δ of eq. (9), from the true states (computed on first use)."""
        graph = self.campus.graph
        return np.stack([consensus_over_time(graph, self.comfort_index, self.reference[:, 0]),
                         consensus_over_time(graph, self.comfort_rate, self.reference[:, 1])],
                        axis=2)

    @property
    def observer_error(self) -> FloatArray:
        return self.consensus_error - self.consensus_estimate


@dataclass
class StreamedResult:
    """A run whose KPIs were streamed (``simulate(..., history="kpis")``): only (T,) campus
    series and the totals of leader_console/simulation/kpi.py, no (T, n) history."""

    campus: Campus
    schedule: CommitmentSchedule
    mode: EstimationMode
    options: SimulationOptions
    model: BuildingParameters
    time: FloatArray  # (T,)
    reference: FloatArray  # (T, 2)
    commitment: FloatArray  # (T,)
    effective_commitment: FloatArray  # (T,)
    totals: EventTotals
    recovery_plan: RecoveryPlan
    wall_time_s: float = 0.0

    @property
    def ids(self) -> tuple[str, ...]:
        return self.campus.params.ids


def _model_error_factors(n: int, fraction: float, rng: np.random.Generator
                         ) -> tuple[FloatArray, FloatArray]:
    if fraction <= 0:
        return np.ones(n), np.ones(n)
    return (1.0 + rng.uniform(-fraction, fraction, n), 1.0 + rng.uniform(-fraction, fraction, n))


def control_step(campus: Campus, mode: EstimationMode, options: SimulationOptions) -> float:
    """The step asked for, else the campus file's, capped by the mode's recommendation."""
    if options.step is not None:
        return options.step
    return min(campus.control.step, mode.recommended_step_s or campus.control.step)


@dataclass
class _Trace:
    """What the simulator records at every step, (T, n) unless noted."""

    temperature: FloatArray  # true
    measured: FloatArray
    power: FloatArray
    ramp: FloatArray
    guard: NDArray[np.int8]
    isolated: NDArray[np.bool_]
    delta_hat: FloatArray  # (T, n, 2)
    reference: FloatArray  # (T, 2)
    commitment: FloatArray  # (T,)
    effective: FloatArray  # (T,)
    counted: NDArray[np.bool_]  # the leader's sums count each building
    saturated: NDArray[np.bool_]  # each building's own saturation state

    @classmethod
    def empty(cls, steps: int, n: int) -> _Trace:
        return cls(temperature=np.empty((steps, n)), measured=np.empty((steps, n)),
                   power=np.empty((steps, n)), ramp=np.empty((steps, n)),
                   guard=np.zeros((steps, n), dtype=np.int8),
                   isolated=np.zeros((steps, n), dtype=bool), delta_hat=np.empty((steps, n, 2)),
                   reference=np.empty((steps, 2)), commitment=np.empty(steps),
                   effective=np.empty(steps), counted=np.zeros((steps, n), dtype=bool),
                   saturated=np.zeros((steps, n), dtype=bool))

    def store(self, k: int, temperature: FloatArray, measured: FloatArray, power: FloatArray,
              result: StepResult, ref: PlanReference, effective: float) -> None:
        self.delta_hat[k] = result.consensus_estimate
        self.guard[k] = result.guard
        self.isolated[k] = result.isolated
        self.temperature[k] = temperature
        self.measured[k] = measured
        self.power[k] = power
        self.ramp[k] = result.ramp
        self.reference[k] = (ref.comfort_index, ref.comfort_rate)
        self.commitment[k] = ref.commitment_kw
        self.effective[k] = effective


class _Outages:
    """Per in-edge, whether its sender's data is fresh at time t (None: no outages at all)."""

    def __init__(self, graph: CommunicationGraph, sources: NDArray[np.intp],
                 outages: tuple[Outage, ...]) -> None:
        self.edges = len(sources)
        self.windows = [(np.flatnonzero(sources == graph.ids.index(o.building)), o.start_s,
                         o.end_s) for o in outages]

    def alive(self, t: float) -> NDArray[np.bool_] | None:
        if not self.windows:
            return None
        alive = np.ones(self.edges, dtype=bool)
        for edges_out, start, end in self.windows:
            if start <= t < end:
                alive[edges_out] = False
        return alive


@overload
def simulate(campus: Campus, schedule: CommitmentSchedule,
             options: SimulationOptions = ..., progress: Callable[[float], None] | None = ...,
             history: Literal["full"] = ...) -> SimulationResult: ...


@overload
def simulate(campus: Campus, schedule: CommitmentSchedule,
             options: SimulationOptions = ..., progress: Callable[[float], None] | None = ...,
             *, history: Literal["kpis"]) -> StreamedResult: ...


def simulate(campus: Campus, schedule: CommitmentSchedule,
             options: SimulationOptions = SimulationOptions(),
             progress: Callable[[float], None] | None = None,
             history: Literal["full", "kpis"] = "full") -> SimulationResult | StreamedResult:
    """Run ``schedule`` on ``campus``; ``progress`` is called with the fraction done.

    ``history="full"`` keeps every (T, n) series (plots, recordings, traces);
    ``history="kpis"`` streams the KPIs instead (leader_console/simulation/streaming.py):
    memory then grows with buildings + steps, not with their product.
    """
    started = time.perf_counter()
    run = _prepare(campus, schedule, options)
    n, steps = len(campus.params), len(run.times)
    sink: _Trace | KpiStream = _Trace.empty(steps, n) if history == "full" else KpiStream(
        campus.params, campus.graph, run.schedule, run.times, run.ambient, run.following)
    _step_all(campus, run, sink, progress)
    if isinstance(sink, KpiStream):
        return StreamedResult(
            campus=campus, schedule=run.schedule, mode=run.mode, options=options,
            model=run.model, time=run.times, reference=sink.reference,
            commitment=sink.commitment, effective_commitment=sink.effective,
            totals=sink.finish(), recovery_plan=run.plan,
            wall_time_s=time.perf_counter() - started)
    trace, truth, ambient = sink, campus.params, run.ambient
    # the true states, for KPIs and observer errors, computed once over the whole run
    comfort = truth.comfort_index(trace.temperature)
    rate = truth.a * comfort + truth.b * trace.power + truth.r(ambient[:, None])
    return SimulationResult(
        campus=campus, schedule=run.schedule, mode=run.mode, options=options, model=run.model,
        time=run.times, temperature=trace.temperature, measured_temperature=trace.measured,
        power=trace.power, ramp=trace.ramp, comfort_index=comfort, comfort_rate=rate,
        consensus_estimate=trace.delta_hat, reference=trace.reference,
        commitment=trace.commitment, effective_commitment=trace.effective,
        counterfactual=truth.drawn_without_dr(ambient[:, None]), guard=trace.guard,
        isolated=trace.isolated, counted=trace.counted, saturated=trace.saturated,
        wall_time_s=time.perf_counter() - started, recovery_plan=run.plan)


@dataclass(frozen=True)
class _Run:
    """A run's set-up: what the controllers believe, the plan and its recovery, the samples."""

    mode: EstimationMode
    control: ControlConfig
    model: BuildingParameters
    schedule: CommitmentSchedule  # with the default cap fitted
    plan: RecoveryPlan
    following: NDArray[np.bool_]
    times: FloatArray  # (T,)
    ambient: FloatArray  # (T,) at each sample
    ambient_mid: FloatArray  # (T,) at mid-step
    rng: np.random.Generator
    options: SimulationOptions


def _prepare(campus: Campus, schedule: CommitmentSchedule, options: SimulationOptions) -> _Run:
    mode = get_mode(options.mode)
    control = campus.control.model_copy(update={"step": control_step(campus, mode, options)})
    h = control.step
    rng = np.random.default_rng(options.seed)
    truth = campus.params
    model = truth.with_model_error(*_model_error_factors(len(truth), options.model_error, rng))
    following = following_for(campus, schedule)
    # the recovery is planned once: its cap fitted, its length, its predicted KPIs
    schedule, plan = fit_and_plan(schedule, model, campus.leader, campus.ambient, following)
    t0 = schedule.start_s - options.lead_s
    tail = options.tail_s + (tail_of(plan) if options.follow_recovery else 0.0)
    steps = int(np.ceil((schedule.end_s + tail - t0) / h))
    times = (t0 + h * np.arange(steps)).astype(np.float64)
    return _Run(mode=mode, control=control, model=model, schedule=schedule, plan=plan,
                following=following, times=times, ambient=campus.ambient(times),
                ambient_mid=campus.ambient(times + 0.5 * h), rng=rng, options=options)


def _step_all(campus: Campus, run: _Run, sink: _Trace | KpiStream,
              progress: Callable[[float], None] | None) -> None:
    """The closed loop over every sample: sensors, plan, consensus core, plant."""
    truth, graph, control, h = campus.params, campus.graph, run.control, run.control.step
    rng, times, ambient, ambient_mid = run.rng, run.times, run.ambient, run.ambient_mid
    n, steps = len(truth), len(times)
    sources = graph.source_index()
    options = run.options
    sensor = TemperatureSensor(
        campus.sensor_noise if options.sensor_noise is None else options.sensor_noise,
        campus.sensor_quantization if options.quantization is None else options.quantization)
    core = ConsensusCore(run.model, graph.in_edges(), run.mode, control,
                         source_ramp_limit=run.model.ramp_limit[sources], campus_size=n,
                         sensor_quantization=sensor.quantization)
    core.excluded = campus.excluded_mask
    generator = TrajectoryGenerator(
        run.schedule, run.model, campus.leader, h, campus_loop=run.mode.campus_loop,
        loop_time_constant=control.campus_loop_time_constant,
        loop_authority=control.campus_loop_authority,
        following=run.following if run.mode.from_paper else None,
        participation=None if run.mode.from_paper else leader_participation(
            run.model, graph, campus.excluded_mask if campus.excluded else None))
    plant = ThermalPlant.at_setpoint(truth, float(ambient[0]))
    outages = _Outages(graph, sources, options.outages)

    initial = truth.comfort_index(sensor.read(plant.temperature, rng))
    shared = np.array([initial_row(float(c)) for c in initial])
    report_every = max(1, steps // 100)
    for k in range(steps):
        t = float(times[k])
        measured = sensor.read(plant.temperature, rng)
        power = plant.power
        ref = generator.reference(t, campus_meter_kw=float(power.sum()),
                                  ambient=float(ambient[k]))
        # np.take, not shared[sources]: the same rows, ~10× faster for a district
        received = np.take(shared, sources, axis=0)
        result = core.step(measured, power, ambient[k], received, ref, outages.alive(t))
        sink.store(k, plant.temperature, measured, power, result, ref,
                   generator.effective_commitment_kw)
        if isinstance(sink, _Trace):
            sink.counted[k], sink.saturated[k] = generator.outside.mask, core.saturated
        plant.step(result.ramp, ambient_mid[k], h)
        shared = result.shared
        if progress is not None and k % report_every == 0:
            progress(k / steps)
    if progress is not None:
        progress(1.0)

def leader_participation(model: BuildingParameters, graph: CommunicationGraph,
                         excluded: NDArray[np.bool_] | None = None) -> saturation.Participation:
    """Who the leader's sums count, tick by tick as the buildings saturate (the same
    hysteresis on the same ambient), without the ``excluded`` and those cut off behind them.
    The paper's mode keeps its behaviour: who follows at the event's warmest ambient
    (``following_for``), fixed over the plan."""
    return saturation.Participation(model, graph.source, graph.target, graph.leader,
                                    excluded=excluded)


def following_for(campus: Campus, schedule: CommitmentSchedule) -> NDArray[np.bool_]:
    """The buildings that can follow through the event (edge_agent/core/saturation.py)."""
    graph = campus.graph
    return saturation.for_event(campus.params, campus.ambient, schedule.start_s,
                                schedule.end_s, graph.source, graph.target, graph.leader,
                                excluded=campus.excluded_mask if campus.excluded else None)
