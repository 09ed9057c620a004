"""The feasibility ceiling of a commitment schedule: the largest scale of it the campus can
deliver without any building needing negative power, more than its rated power, or a ramp
beyond its limit, along the consensus trajectory of :mod:`edge_agent.core.trajectory`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from edge_agent.core.saturation import participating, saturated
from edge_agent.core.schedule import CommitmentSchedule
from edge_agent.core.thermal import AmbientProfile, BuildingParameters
from edge_agent.core.trajectory import leader_trajectory


@dataclass(frozen=True)
class Feasibility:
    """Whether the campus can deliver a schedule, and the largest scale of it that it can."""

    feasible: bool
    ceiling_kw: float  # the largest peak commitment of this schedule's shape
    binding_building: str
    binding_limit: str  # "zero power", "rated power" or "ramp limit"
    binding_time_s: float
    peak_kw: float
    saturated: tuple[str, ...] = ()  # baseline above rated power: cannot follow
    cut_off: tuple[str, ...] = ()  # hear the leader only through saturated buildings
    peak_ambient_c: float = float("nan")  # the warmest ambient of the event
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
                excluded: NDArray[np.bool_] | None = None) -> Feasibility:
    """The feasibility ceiling: no building may need negative power, more than its rated power,
    or a ramp beyond (1 − headroom)·ū, anywhere on the consensus trajectory of the schedule.

    Everything is linear in the schedule's scale, so one unit-scaled trajectory gives the
    ceiling as the minimum over buildings and time of limit/requirement.  Buildings saturated
    at the event's warmest ambient, and those cut off behind them (``edges`` = the graph's
    source, target arrays), do not follow: the others carry the commitment
    (edge_agent/core/saturation.py); so do the buildings ``excluded`` from the event (and
    those cut off behind them).  The recovery leg is checked by ``rebound.plan_recovery``.
    """
    peak = schedule.peak_kw
    unit = schedule.scaled(1.0 / peak) if peak > 0 else schedule
    unit = unit.model_copy(update={"recovery": unit.recovery.model_copy(
        update={"enabled": False})})
    times = np.arange(schedule.start_s, schedule.end_s + tail_s, step)
    hottest = float(np.max(ambient(times)))
    out = np.zeros(len(model), dtype=bool) if excluded is None else excluded
    if edges is None:  # no graph given: only the saturated and excluded themselves drop out
        hot = saturated(model, hottest)
        following, lost = ~hot & ~out, np.zeros(len(model), dtype=bool)
    else:
        following, hot, lost = participating(model, hottest, *edges, leader, out)
    comfort, rate = leader_trajectory(unit, model, leader, times, following)
    reduction = model.reduction_for_state(comfort[:, None], rate[:, None])  # (T, n) per unit
    reduction = np.where(following, reduction, 0.0)
    baseline = model.counterfactual_power(ambient(times)[:, None])
    reduction_rate = np.gradient(reduction, step, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        limits = {
            "zero power": np.where(reduction > 1e-12, baseline / reduction, np.inf),
            "rated power": np.where(reduction < -1e-12, (model.max_power - baseline) / -reduction,
                                    np.inf),
            "ramp limit": np.where(np.abs(reduction_rate) > 1e-15,
                                   (1 - ramp_headroom) * model.ramp_limit
                                   / np.abs(reduction_rate), np.inf),
        }
    best_name, best_value, best_index = "", np.inf, (0, 0)
    for name, values in limits.items():
        index = np.unravel_index(int(np.argmin(values)), values.shape)
        if values[index] < best_value:
            best_name, best_value, best_index = name, float(values[index]), (int(index[0]),
                                                                            int(index[1]))
    ceiling = max(best_value, 0.0) if following.any() else 0.0
    return Feasibility(feasible=peak <= ceiling, ceiling_kw=ceiling,
                       binding_building=model.ids[best_index[1]], binding_limit=best_name,
                       binding_time_s=float(times[best_index[0]]), peak_kw=peak,
                       saturated=_names(model.ids, hot), cut_off=_names(model.ids, lost),
                       peak_ambient_c=hottest, excluded=_names(model.ids, out))


def _names(ids: tuple[str, ...], mask: NDArray[np.bool_]) -> tuple[str, ...]:
    return tuple(b for b, m in zip(ids, mask, strict=True) if m)
