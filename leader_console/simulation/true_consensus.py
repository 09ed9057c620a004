"""The true consensus error δ of eq. (9) over many samples at once (observer errors, KPIs)."""

from __future__ import annotations

import numpy as np

from edge_agent.core.arrays import FloatArray
from edge_agent.core.graph import CommunicationGraph


class ConsensusError:
    """eq. (9) for a graph, its edge order sorted once (a streamed run asks every chunk)."""

    def __init__(self, graph: CommunicationGraph) -> None:
        order = np.argsort(graph.target, kind="stable")
        targets = graph.target[order]
        self.leader = graph.leader
        self.sources, self.weights = graph.source[order], graph.weight[order]
        self.starts = np.flatnonzero(np.r_[True, targets[1:] != targets[:-1]]) \
            if len(targets) else np.zeros(0, dtype=np.intp)
        self.receivers = targets[self.starts]
        self.in_degree = graph.in_degree()

    def __call__(self, values: FloatArray, plan: FloatArray) -> FloatArray:
        """(T, n) values, (T,) plan → (T, n).  Each sample's row is computed on its own, so
        any subset of samples gives the same numbers."""
        received = np.zeros_like(values)
        if len(self.starts):
            weighted = values[:, self.sources] * self.weights
            received[:, self.receivers] = np.add.reduceat(weighted, self.starts, axis=1)
        out = self.in_degree * values - received
        out[:, self.leader] -= plan
        return np.asarray(out, dtype=np.float64)


def consensus_over_time(graph: CommunicationGraph, values: FloatArray, plan: FloatArray
                        ) -> FloatArray:
    """eq. (9) for every sample at once: (T, n) values, (T,) plan → (T, n)."""
    return ConsensusError(graph)(values, plan)
