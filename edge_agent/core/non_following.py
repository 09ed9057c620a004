"""Buildings that stop following mid-event: the others carry their share at once (beyond the paper).

A building whose own control has the actuator (an operator override, or readings its agent
cannot trust) says so in its power reading, and the campus meter lists it with its metered
power.  The leader then sums S_a, S_b over the buildings that still follow and takes what each
non-follower j still delivers, D_j, off their commitment, ξ0 = (R_eff − Σ D_j − S_a'(ε0 − ½))/S_b';
a building that follows again is summed once its D_j is back at its share (docs/design.md,
"Beyond the paper", item 10).  A building the meter never heard (its controller never started:
it runs on its own controls) is out of the sum with D_j = 0.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping

import numpy as np

from edge_agent.core.arrays import BoolArray
from edge_agent.core.thermal import BuildingParameters

# ticks (of 5 s: one minute) a building following again must stay within one tick's ramp of its
# share before the leader sums it again
SETTLE_TICKS = 12


class NonFollowing:
    """Who the leader's sum leaves out, and what they deliver [kW], one update per tick."""

    def __init__(self, model: BuildingParameters, base: BoolArray | None, step_s: float) -> None:
        """``base``: the buildings the plan counts on at all (default every one)."""
        self.model, self.step_s = model, step_s
        self.base: BoolArray = np.ones(len(model), dtype=bool) if base is None else base
        self.reductions: dict[int, float] = {}  # D_j of the buildings out of the sum
        self._settling: dict[int, int] = {}  # ticks in a row a returning one is at its share

    def _left(self) -> BoolArray:
        left = self.base.copy()
        left[list(self.reductions)] = False
        return left

    @property
    def mask(self) -> BoolArray:
        """The buildings summed into the aggregate (all of ``base`` if none would be left)."""
        left = self._left()
        return left if left.any() else self.base

    @property
    def delivered_kw(self) -> float:
        """Σ D_j of the buildings out of the sum (0 if nobody would be left to carry it)."""
        return float(sum(self.reductions.values())) if self._left().any() else 0.0

    def update(self, reported: Mapping[int, float] | None, ambient: float, comfort_index: float,
               comfort_rate: float, committing: bool,
               rejoining: Mapping[int, float] | None = None,
               unheard: Collection[int] = ()) -> bool:
        """``reported``: building index → metered kW of those not following at this tick
        (None: no meter reading, hold); ``rejoining``: those following again lately, with
        theirs; ``unheard``: those the meter never heard, at their baseline; whether the set
        left out changed."""
        before = set(self.reductions)
        if not committing:
            self.reductions, self._settling = {}, {}
        elif reported is not None:
            self.reductions = self._next(reported, rejoining or {}, unheard, ambient,
                                         comfort_index, comfort_rate)
        return set(self.reductions) != before

    def _next(self, reported: Mapping[int, float], rejoining: Mapping[int, float],
              unheard: Collection[int], ambient: float, comfort_index: float,
              comfort_rate: float) -> dict[int, float]:
        model = self.model
        baseline = model.counterfactual_power(ambient)
        out = {j: float(baseline[j] - p) for j, p in reported.items() if self.base[j]}
        out |= {j: 0.0 for j in unheard if self.base[j] and j not in out}
        returning = [j for j in self.reductions if j not in out]
        if returning:
            share = model.reduction_for_state(comfort_index, comfort_rate)
            for j in returning:  # following again: summed once its share is back
                step = float(model.ramp_limit[j]) * self.step_s
                d = float(baseline[j] - rejoining[j]) if j in rejoining else \
                    self.reductions[j] + float(np.clip(share[j] - self.reductions[j], -step,
                                                       step))
                # back at its share for SETTLE_TICKS in a row: a building catching up on the
                # others' comfort overshoots its share on the way, and summed at the crossing
                # its overshoot would be delivered on top of the others' part
                near = abs(float(share[j]) - d) <= step
                self._settling[j] = self._settling.get(j, 0) + 1 if near else 0
                if self._settling[j] < SETTLE_TICKS:
                    out[j] = d
        self._settling = {j: n for j, n in self._settling.items() if j in out}
        return out
