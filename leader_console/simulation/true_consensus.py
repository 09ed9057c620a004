"""The true consensus error δ of eq. (9) over many samples at once (observer errors, KPIs)."""

from __future__ import annotations

import numpy as np

from edge_agent.core.arrays import FloatArray
from edge_agent.core.graph import CommunicationGraph


def consensus_over_time(graph: CommunicationGraph, values: FloatArray, plan: FloatArray
                        ) -> FloatArray:
    """eq. (9) for every sample at once: (T, n) values, (T,) plan → (T, n).  Each sample's
    row is computed on its own, so any subset of samples gives the same numbers."""
    received = np.zeros_like(values)
    order = np.argsort(graph.target, kind="stable")
    targets = graph.target[order]
    weighted = values[:, graph.source[order]] * graph.weight[order]
    if len(targets):
        starts = np.flatnonzero(np.r_[True, targets[1:] != targets[:-1]])
        received[:, targets[starts]] = np.add.reduceat(weighted, starts, axis=1)
    out = graph.in_degree() * values - received
    out[:, graph.leader] -= plan
    return np.asarray(out, dtype=np.float64)
