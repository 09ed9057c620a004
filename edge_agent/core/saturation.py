"""Buildings at their rated power: who cannot follow the consensus, and who is cut off by them.

A building whose baseline n(θamb − θset)/(ηR) (eq. 1 at the setpoint) exceeds its rated fleet
power n·rated cannot even hold its setpoint: it runs at rated power and warms whatever the plan
says, so it cannot follow the leader's comfort state (for Table 1, B4 above about 36.5 °C).
Such a building stops following (it publishes ``following = 0`` and stays at what it can
draw, like an isolated one), and a follower that hears the leader only through saturated
buildings is cut off and returns to its baseline too (beyond the paper, which assumes every
building can always follow).

Hysteresis: saturated from baseline ≥ rated, released below RELEASE_FRACTION of rated, so an
ambient hovering at the threshold does not make a building flap.  :class:`Hysteresis` is that
state in time, one ambient reading per control period: each building's core runs it on its
own ambient, and the leader's trajectory generator runs :class:`Participation` (the same
hysteresis for every building, and who is cut off behind the saturated) on the same ambient,
so its sums S_a, S_b change at the tick a building saturates or is released, and the
feasibility ceiling steps the same state along the forecast (docs/design.md, item 9).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from edge_agent.core.arrays import BoolArray, FloatArray
from edge_agent.core.graph import CommunicationGraph
from edge_agent.core.thermal import AmbientProfile, BuildingParameters

RELEASE_FRACTION = 0.98


def saturated(model: BuildingParameters, ambient: FloatArray | float) -> BoolArray:
    """Per building: its baseline at this ambient is at or above its rated power."""
    return np.asarray(model.counterfactual_power(ambient) >= model.max_power, dtype=bool)


def thresholds(model: BuildingParameters) -> tuple[FloatArray, FloatArray]:
    """Ambients [°C] at which each building saturates, and below which it is released: the
    baseline is linear in the ambient, n(θamb − θset)/(ηR) = P ⇔ θamb = θset + ηR·P/n."""
    per_kw = model.kelvin_per_kw
    return (model.setpoint + per_kw * model.max_power,
            model.setpoint + per_kw * RELEASE_FRACTION * model.max_power)


def update(state: BoolArray, model: BuildingParameters, ambient: FloatArray | float,
           limits: tuple[FloatArray, FloatArray] | None = None) -> BoolArray:
    """The saturation state after one reading of the ambient, with hysteresis; ``limits``:
    ``thresholds(model)``, precomputed by a caller that updates every control period."""
    on, off = thresholds(model) if limits is None else limits
    return np.asarray((ambient >= on) | (state & (ambient > off)), dtype=bool)


class Hysteresis:
    """The saturation state of a set of buildings, updated once per control period; checked
    only when some building could be saturated, so that a mild day costs one comparison."""

    def __init__(self, model: BuildingParameters) -> None:
        self.model = model
        self.limits = thresholds(model)
        self._release_floor = float(np.min(self.limits[1]))
        self.state: BoolArray = np.zeros(len(model), dtype=bool)
        self._any = False

    def update(self, ambient: FloatArray | float) -> BoolArray:
        """The state after this ambient reading [°C] (one per building, or one for all)."""
        warmest = ambient if isinstance(ambient, float) else float(np.max(ambient))
        if self._any or warmest > self._release_floor:
            self.state = update(self.state, self.model, ambient, self.limits)
            self._any = bool(self.state.any())
        return self.state


class Participation:
    """Who follows the leader at each tick: not saturated (:class:`Hysteresis`, every building
    at the ambient the leader reads, as the buildings at theirs), not excluded from the plan by
    the manager, and not cut off behind either (:func:`cut_off`, at the same tick)."""

    def __init__(self, model: BuildingParameters, source: NDArray[np.intp],
                 target: NDArray[np.intp], leader: int, excluded: BoolArray | None = None,
                 excluded_for: Callable[[Any], BoolArray | None] | None = None) -> None:
        """``excluded``: left out by the manager; ``excluded_for``: ``schedule ↦`` who is,
        asked by :meth:`plan` for each new plan (edge_agent/core/participation.py)."""
        self.hysteresis = Hysteresis(model)
        self.source, self.target, self.leader = source, target, leader
        n = len(model)
        self.excluded_for = excluded_for
        self.saturated: BoolArray = np.zeros(n, dtype=bool)
        self.excluded: BoolArray = np.zeros(n, dtype=bool) if excluded is None \
            else np.asarray(excluded, dtype=bool).copy()
        self._recount()

    @classmethod
    def of_campus(cls, config: Any,
                  excluded_for: Callable[[Any], BoolArray | None] | None = None
                  ) -> Participation:
        """For a campus file (a ``CampusConfig``): what the leader's generator tracks."""
        graph = CommunicationGraph.from_config(config)
        return cls(BuildingParameters.from_config(config.buildings), graph.source,
                   graph.target, graph.leader, excluded_for=excluded_for)

    def _recount(self) -> None:
        dropped = self.saturated | self.excluded
        self.cut_off: BoolArray = cut_off(dropped, self.source, self.target, self.leader)
        self.following: BoolArray = np.asarray(~dropped & ~self.cut_off, dtype=bool)

    def update(self, ambient: float) -> bool:
        """One ambient reading [°C]; whether who follows changed."""
        hot = self.hysteresis.update(ambient)
        if np.array_equal(hot, self.saturated):
            return False
        self.saturated = hot.copy()
        self._recount()
        return True

    def plan(self, schedule: Any) -> bool:
        """A new plan: who it excludes (``excluded_for``); whether who follows changed."""
        if self.excluded_for is None:
            return False
        named = self.excluded_for(schedule)
        excluded = np.zeros(len(self.saturated), dtype=bool) if named is None \
            else np.asarray(named, dtype=bool)
        if np.array_equal(excluded, self.excluded):
            return False
        self.excluded = excluded.copy()
        self._recount()
        return True


def cut_off(excluded: BoolArray, source: NDArray[np.intp], target: NDArray[np.intp],
            leader: int) -> BoolArray:
    """Buildings not excluded that the leader reaches only through excluded ones."""
    n = len(excluded)
    children: list[list[int]] = [[] for _ in range(n)]
    for s, t in zip(source.tolist(), target.tolist(), strict=True):
        if not excluded[s] and not excluded[t]:
            children[s].append(t)
    reached = np.zeros(n, dtype=bool)
    if not excluded[leader]:
        reached[leader] = True
        queue = deque([leader])
        while queue:
            for child in children[queue.popleft()]:
                if not reached[child]:
                    reached[child] = True
                    queue.append(child)
    return np.asarray(~reached & ~excluded, dtype=bool)


def participating(model: BuildingParameters, peak_ambient: float, source: NDArray[np.intp],
                  target: NDArray[np.intp], leader: int, excluded: BoolArray | None = None
                  ) -> tuple[BoolArray, BoolArray, BoolArray]:
    """(following, saturated, cut off) at the warmest ambient of an event; ``excluded``: the
    buildings the manager left out of it (edge_agent/core/participation.py), which do not
    follow either, and cut off those behind them in the same way."""
    hot = saturated(model, peak_ambient)
    out = hot if excluded is None else np.asarray(hot | excluded, dtype=bool)
    lost = cut_off(out, source, target, leader)
    return np.asarray(~out & ~lost, dtype=bool), hot, lost


def for_event(model: BuildingParameters, ambient: AmbientProfile, start_s: float, end_s: float,
              source: NDArray[np.intp], target: NDArray[np.intp], leader: int,
              step_s: float = 60.0, excluded: BoolArray | None = None) -> BoolArray:
    """Who follows the leader through an event: not saturated at its warmest ambient, not
    excluded, not cut off behind a saturated or excluded building."""
    times = np.arange(start_s, max(end_s, start_s) + step_s, step_s)
    return participating(model, float(np.max(ambient(times))), source, target, leader,
                         excluded)[0]


def for_campus(config: Any, weather: Callable[[], AmbientProfile] | None = None,
               excluded: Callable[[Any], BoolArray | None] | None = None
               ) -> Callable[[Any], BoolArray]:
    """``schedule ↦ who follows through it`` for a campus file (a ``CampusConfig``), at the
    best ambient there is when the plan arrives (``weather``, default the campus file's
    profile) and without the buildings ``excluded(schedule)`` names: what the leader's
    trajectory generator asks of each new plan."""
    params = BuildingParameters.from_config(config.buildings)
    graph = CommunicationGraph.from_config(config)
    profile = AmbientProfile.of_campus(config)

    def following(schedule: Any) -> BoolArray:
        ambient = profile if weather is None else weather()
        return for_event(params, ambient, schedule.start_s, schedule.end_s, graph.source,
                         graph.target, graph.leader,
                         excluded=None if excluded is None else excluded(schedule))
    return following
