"""Communication graph: Laplacian, leader pinning, spanning-tree check, consensus sums (eq. 9–10).

Every building, the leader included, is a node.  Follower i hears building j when a_ij > 0
(``from = j, to = i`` in the campus file); a_i0 > 0 for followers that hear the leader B0.
The leader itself is pinned with weight 1 to a virtual node, the manager's plan, so that one
formula serves all:

    δ_i = Σ_j a_ij (x_i − x_j) + p_i (x_i − x_plan)            (eq. 9; p_i = 1 only for B0)

An :class:`InEdges` holds the in-edges of any subset of buildings: the whole campus for the
in-process simulator, one building for an edge agent.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from edge_agent.config.campus import CampusConfig
from edge_agent.core.arrays import FloatArray

IndexArray = NDArray[np.intp]


@dataclass(frozen=True)
class InEdges:
    """In-edges of ``len(degree)`` local buildings; edge e brings ``sources[e]`` to
    ``target[e]``."""

    target: IndexArray  # local index of the receiving building, per edge
    weight: FloatArray  # a_ij, per edge
    sources: tuple[str, ...]  # id of the sending building, per edge
    pin: FloatArray  # weight on the manager's plan, per local building
    degree: FloatArray  # Σ_j a_ij + pin, per local building

    def with_alive(self, alive: NDArray[np.bool_]) -> tuple[InEdges, NDArray[np.bool_]]:
        """Drop dead in-edges, renormalizing each building's remaining weights so that its
        in-degree (and so its designed loop gain) stays the same.  Also returns, per local
        building, whether it has no source left (no live in-edge and no pin)."""
        live_weight = np.where(alive, self.weight, 0.0)
        total = np.bincount(self.target, weights=self.weight, minlength=len(self.degree))
        remaining = np.bincount(self.target, weights=live_weight, minlength=len(self.degree))
        scale = np.divide(total, remaining, out=np.zeros_like(total), where=remaining > 0)
        isolated = (remaining <= 0) & (self.pin <= 0)
        return replace(self, weight=live_weight * scale[self.target]), isolated

    def combine(self, own: FloatArray, neighbours: FloatArray, plan: float) -> FloatArray:
        """Σ_j a_ij (own_i − neighbour_j) + pin_i (own_i − plan)  (eq. 9 and 10)."""
        received = np.bincount(self.target, weights=self.weight * neighbours,
                               minlength=len(self.degree))
        return self.degree * own - received - self.pin * plan

    def neighbour_sum(self, neighbours: FloatArray, plan: float) -> FloatArray:
        """Σ_j a_ij neighbour_j + pin_i plan, per local building."""
        received = np.bincount(self.target, weights=self.weight * neighbours,
                               minlength=len(self.degree))
        return received + self.pin * plan


@dataclass(frozen=True)
class CommunicationGraph:
    ids: tuple[str, ...]
    leader: int
    source: IndexArray  # per edge
    target: IndexArray  # per edge
    weight: FloatArray  # per edge

    @classmethod
    def from_config(cls, config: CampusConfig) -> CommunicationGraph:
        index = {b: i for i, b in enumerate(config.ids)}
        edges = config.graph.edges
        return cls(
            ids=tuple(config.ids),
            leader=index[config.leader],
            source=np.array([index[e.source] for e in edges], dtype=np.intp),
            target=np.array([index[e.target] for e in edges], dtype=np.intp),
            weight=np.array([e.weight for e in edges], dtype=np.float64),
        )

    @property
    def size(self) -> int:
        return len(self.ids)

    def adjacency(self) -> FloatArray:
        """A with A[i, j] = a_ij over all buildings (leader included)."""
        matrix = np.zeros((self.size, self.size))
        np.add.at(matrix, (self.target, self.source), self.weight)
        return matrix

    @property
    def followers(self) -> list[int]:
        return [i for i in range(self.size) if i != self.leader]

    def paper_matrices(self) -> tuple[FloatArray, FloatArray]:
        """(L, D0) over the followers, in campus order, as in Section IV."""
        adjacency = self.adjacency()
        f = self.followers
        among = adjacency[np.ix_(f, f)]
        laplacian = np.diag(among.sum(axis=1)) - among
        pinning = np.diag(adjacency[f, self.leader])
        return laplacian, pinning

    def has_spanning_tree(self) -> bool:
        """Assumption 1, checked algebraically: L + D0 is nonsingular.

        For a weighted digraph, L + D0 is a nonsingular M-matrix iff every follower is
        reachable from the leader.
        """
        laplacian, pinning = self.paper_matrices()
        if laplacian.size == 0:
            return True
        return bool(np.linalg.matrix_rank(laplacian + pinning) == laplacian.shape[0])

    def in_degree(self) -> FloatArray:
        """d_i = Σ_j a_ij + pin_i for every building (the leader's pin to the plan is 1)."""
        degree = np.bincount(self.target, weights=self.weight, minlength=self.size).astype(
            np.float64)
        degree[self.leader] += 1.0
        return degree

    def in_edges(self, local: list[int] | None = None) -> InEdges:
        """In-edges of the buildings ``local`` (all by default), with local target indices."""
        local = list(range(self.size)) if local is None else local
        position = {g: k for k, g in enumerate(local)}
        chosen = [e for e in range(len(self.target)) if int(self.target[e]) in position]
        pin = np.array([1.0 if g == self.leader else 0.0 for g in local])
        degree = self.in_degree()[np.asarray(local, dtype=np.intp)]
        return InEdges(
            target=np.array([position[int(self.target[e])] for e in chosen], dtype=np.intp),
            weight=self.weight[chosen].astype(np.float64),
            sources=tuple(self.ids[int(self.source[e])] for e in chosen),
            pin=pin,
            degree=degree,
        )

    def neighbours_of(self, building: str) -> list[str]:
        """Buildings whose data ``building`` uses (its in-neighbours), nothing else."""
        k = self.ids.index(building)
        return [self.ids[int(s)] for s, t in zip(self.source, self.target, strict=True) if t == k]

    def source_index(self, local: list[int] | None = None) -> IndexArray:
        """Global index of each in-edge's sender, in :meth:`in_edges` order."""
        local = list(range(self.size)) if local is None else local
        wanted = set(local)
        return np.array([int(self.source[e]) for e in range(len(self.target))
                         if int(self.target[e]) in wanted], dtype=np.intp)
