"""Graph Laplacian, pinning matrix, spanning-tree check and the consensus sums of eq. (9)."""

from __future__ import annotations

import numpy as np
from numpy.testing import assert_allclose

from edge_agent.core.graph import CommunicationGraph
from leader_console.simulation.simulate import Campus


def hops_from_leader(graph: CommunicationGraph) -> dict[str, int]:
    """Breadth-first hop count of every building from the leader along the graph's edges."""
    hops = {graph.ids[graph.leader]: 0}
    frontier = [graph.leader]
    while frontier:
        nxt = []
        for node in frontier:
            for s, t in zip(graph.source, graph.target, strict=True):
                if s == node and graph.ids[int(t)] not in hops:
                    hops[graph.ids[int(t)]] = hops[graph.ids[node]] + 1
                    nxt.append(int(t))
        frontier = nxt
    return hops


def test_laplacian_and_pinning(campus: Campus) -> None:
    laplacian, pinning = campus.graph.paper_matrices()
    assert laplacian.shape == (5, 5)
    assert_allclose(laplacian.sum(axis=1), 0.0)
    assert_allclose(np.diag(pinning), [1, 1, 0, 0, 0])  # B1, B2 hear B0
    assert campus.graph.has_spanning_tree()
    assert hops_from_leader(campus.graph) == {"B0": 0, "B1": 1, "B2": 1, "B3": 2, "B4": 2,
                                               "B5": 3}


def test_unreachable_follower_makes_l_plus_d0_singular() -> None:
    graph = CommunicationGraph(ids=("B0", "B1", "B2"), leader=0, source=np.array([0]),
                               target=np.array([1]), weight=np.array([1.0]))
    assert not graph.has_spanning_tree()


def test_combine_is_eq_9(campus: Campus) -> None:
    graph = campus.graph
    rng = np.random.default_rng(3)
    x = rng.normal(size=6)
    plan = 0.3
    edges = graph.in_edges()
    got = edges.combine(x, x[graph.source_index()], plan)
    adjacency = graph.adjacency()
    expected = np.array([sum(adjacency[i, j] * (x[i] - x[j]) for j in range(6))
                         for i in range(6)])
    expected[graph.leader] += x[graph.leader] - plan  # B0 pinned to the manager's plan
    assert_allclose(got, expected)


def test_local_view_of_one_building(campus: Campus) -> None:
    graph = campus.graph
    b4 = graph.ids.index("B4")
    edges = graph.in_edges([b4])
    assert edges.sources == ("B2", "B3")
    assert graph.neighbours_of("B4") == ["B2", "B3"]
    assert_allclose(edges.degree, [2.0])
    assert_allclose(edges.pin, [0.0])
    assert_allclose(graph.in_edges([graph.leader]).pin, [1.0])
