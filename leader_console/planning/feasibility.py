"""The feasibility ceiling of a commitment schedule: the largest scale of it the campus can
deliver without any building needing negative power, more than its rated power, a ramp beyond
its limit, or a comfort index beyond its (control) band, along the consensus trajectory of
:mod:`edge_agent.core.trajectory`."""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from edge_agent.core.arrays import FloatArray
from edge_agent.core.saturation import Participation
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.thermal import AmbientProfile, BuildingParameters
from edge_agent.core.trajectory import participating_trajectory


@dataclass(frozen=True)
class Feasibility:
    """Whether the campus can deliver a schedule, and the largest scale of it that it can."""

    feasible: bool
    ceiling_kw: float  # the largest peak commitment of this schedule's shape
    binding_building: str
    binding_limit: str  # "zero power", "rated power", "ramp limit" or "comfort band"
    binding_time_s: float
    peak_kw: float
    # at some instant of the event and the hour after (the leader counts each out then)
    saturated: tuple[str, ...] = ()  # baseline above rated power: cannot follow
    cut_off: tuple[str, ...] = ()  # hear the leader only through saturated buildings
    peak_ambient_c: float = float("nan")  # the warmest ambient evaluated
    excluded: tuple[str, ...] = ()  # left out by the manager (edge_agent/core/participation.py)

    def saturation_note(self) -> str:
        """'' or who cannot follow at this ambient and why, in one line."""
        if not self.saturated:
            return ""
        note = (f"{', '.join(self.saturated)} saturated at {self.peak_ambient_c:.1f} °C "
                "(baseline above rated power: cannot follow)")
        if self.cut_off:
            note += f"; {', '.join(self.cut_off)} cut off behind it"
        return note + "; the others carry their shares"


def feasibility(schedule: CommitmentSchedule, model: BuildingParameters, leader: int,
                ambient: AmbientProfile, step: float = 30.0, ramp_headroom: float = 0.05,
                tail_s: float = 3600.0,
                edges: tuple[NDArray[np.intp], NDArray[np.intp]] | None = None,
                history_s: float = 3600.0, excluded: NDArray[np.bool_] | None = None
                ) -> Feasibility:
    """The feasibility ceiling: no building may need negative power, more than its rated power,
    a ramp beyond (1 − headroom)·ū, or a comfort index above 1 (the top of its control band
    Δθ_c = f·Δθ: beyond it a building whose zones follow only f of a setpoint move cannot be
    pushed, and one that follows all of it leaves its comfort band), anywhere on the consensus
    trajectory of the schedule,
    over the event and the ``tail_s`` after it (the plan still moves every building's share
    as ε_ref relaxes; the recovery leg is checked by ``rebound.plan_recovery``).

    Everything is linear in the schedule's scale, so one unit-scaled trajectory gives the
    ceiling as the minimum over buildings and time of limit/requirement.  Who follows changes
    in time as the leader's does (edge_agent/core/saturation.py ``Participation``, stepped on
    the forecast from ``history_s`` before the event for its hysteresis): a building counts
    while it is neither saturated nor ``excluded`` by the manager nor cut off behind those
    (``edges`` = the graph's source, target arrays; without them every building is taken to
    hear the leader), and the others carry the commitment.  At the tick who follows changes,
    the followers' shares step: they take the step up at their ramp limit within a tick or
    two, a transient the ramp check leaves out (it would bind any schedule at 1/step).
    """
    peak = schedule.peak_kw
    unit = schedule.scaled(1.0 / peak) if peak > 0 else schedule
    unit = unit.model_copy(update={"recovery": unit.recovery.model_copy(
        update={"enabled": False})})
    times = np.arange(schedule.start_s, schedule.end_s + tail_s, step)
    air = ambient(times)
    out = np.zeros(len(model), dtype=bool) if excluded is None else excluded
    source, target = edges if edges is not None else (
        np.full(len(model) - 1, leader, dtype=np.intp),
        np.array([i for i in range(len(model)) if i != leader], dtype=np.intp))
    since = schedule.start_s - history_s
    # stepped once over the hour before; each of the two passes over the event steps its copy
    warmed = _warmed(model, source, target, leader, ambient, since, times[0], step, out)
    comfort, rate, following = participating_trajectory(
        unit, model, leader, times, ambient=air, participation=copy.deepcopy(warmed))
    hot, lost = _dropping_out(warmed, air)
    reduction = model.reduction_for_state(comfort[:, None], rate[:, None])  # (T, n) per unit
    reduction_rate = np.gradient(reduction, step, axis=0)
    switched = np.zeros(len(times), dtype=bool)
    switched[1:] = np.any(following[1:] != following[:-1], axis=1)
    steady = following & ~(switched | np.r_[switched[1:], False])[:, None]
    reduction = np.where(following, reduction, 0.0)
    baseline = model.counterfactual_power(air[:, None])
    # ε − ½ is linear in the scale too: the trajectory starts at the setpoint (ε = ½)
    rise = np.broadcast_to((comfort - 0.5)[:, None], following.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        limits = {
            "zero power": np.where(reduction > 1e-12, baseline / reduction, np.inf),
            "rated power": np.where(reduction < -1e-12, (model.max_power - baseline) / -reduction,
                                    np.inf),
            "ramp limit": np.where(steady & (np.abs(reduction_rate) > 1e-15),
                                   (1 - ramp_headroom) * model.ramp_limit
                                   / np.abs(reduction_rate), np.inf),
            "comfort band": np.where(following & (rise > 1e-15), 0.5 / rise, np.inf),
        }
    best_name, best_value, best_index = "", np.inf, (0, 0)
    for name, values in limits.items():
        index = np.unravel_index(int(np.argmin(values)), values.shape)
        if values[index] < best_value:
            best_name, best_value, best_index = name, float(values[index]), (int(index[0]),
                                                                            int(index[1]))
    in_event = times < schedule.end_s
    # nobody left to follow at some instant of the event (the leader saturated): no ceiling
    nobody = hot[leader] or not following[in_event].any(axis=1).all()
    ceiling = 0.0 if nobody else max(best_value, 0.0)
    return Feasibility(feasible=peak <= ceiling, ceiling_kw=ceiling,
                       binding_building=model.ids[best_index[1]], binding_limit=best_name,
                       binding_time_s=float(times[best_index[0]]), peak_kw=peak,
                       saturated=_names(model.ids, hot), cut_off=_names(model.ids, lost),
                       peak_ambient_c=float(np.max(air)), excluded=_names(model.ids, out))


def _warmed(model: BuildingParameters, source: NDArray[np.intp], target: NDArray[np.intp],
            leader: int, ambient: AmbientProfile, from_s: float, to_s: float, step: float,
            excluded: NDArray[np.bool_]) -> Participation:
    """The leader's ``Participation`` stepped on the ambient from ``from_s`` to ``to_s``."""
    who = Participation(model, source, target, leader, excluded=excluded)
    for before in ambient(np.arange(from_s, to_s, step)):
        who.update(float(before))
    return who


def _dropping_out(who: Participation, air: FloatArray
                  ) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Who saturates, and who is cut off behind them, at some ambient of ``air``."""
    hot, lost = who.saturated.copy(), who.cut_off.copy()
    for a in air:
        who.update(float(a))
        hot, lost = hot | who.saturated, lost | who.cut_off
    return hot, lost


def _names(ids: tuple[str, ...], mask: NDArray[np.bool_]) -> tuple[str, ...]:
    return tuple(b for b, m in zip(ids, mask, strict=True) if m)
