"""The sidetrack enumeration against networkx's Yen implementation on random graphs."""

from __future__ import annotations

import itertools

import networkx as nx
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dcpp_sumo.ksp import shortest_simple_paths


@st.composite
def weighted_digraphs(draw):
    n = draw(st.integers(2, 12))
    g = nx.DiGraph()
    g.add_nodes_from(range(n))
    pairs = [(u, v) for u in range(n) for v in range(n) if u != v]
    chosen = draw(st.lists(st.sampled_from(pairs), max_size=40, unique=True))
    for u, v in chosen:
        g.add_edge(u, v, weight=draw(st.integers(1, 20)) / 2.0)
    return g


def _cost(g, path):
    return sum(g.edges[u, v]["weight"] for u, v in itertools.pairwise(path))


@settings(max_examples=300, deadline=None)
@given(weighted_digraphs(), st.integers(1, 6))
def test_same_costs_as_yen(g, k):
    source, target = 0, len(g) - 1
    try:
        yen = list(itertools.islice(nx.shortest_simple_paths(g, source, target, "weight"), k))
    except nx.NetworkXNoPath:
        with pytest.raises(nx.NetworkXNoPath):
            list(shortest_simple_paths(g, source, target))
        return
    ours = list(itertools.islice(shortest_simple_paths(g, source, target), k))
    assert [round(c, 9) for c, _ in ours] == [round(_cost(g, p), 9) for p in yen]
    for cost, path in ours:
        assert path[0] == source and path[-1] == target
        assert len(set(path)) == len(path)  # loopless
        assert cost == pytest.approx(_cost(g, path))
    assert len({tuple(p) for _, p in ours}) == len(ours)  # each path once


def test_known_graph():
    g = nx.DiGraph()
    g.add_weighted_edges_from([("s", "a", 1), ("a", "t", 1), ("s", "b", 1), ("b", "t", 2),
                               ("a", "b", 0.5), ("b", "a", 0.1), ("s", "t", 5)])  # fmt: skip
    paths = list(shortest_simple_paths(g, "s", "t"))
    assert [p for _, p in paths] == [
        ["s", "a", "t"],
        ["s", "b", "a", "t"],
        ["s", "b", "t"],
        ["s", "a", "b", "t"],
        ["s", "t"],
    ]
    assert [c for c, _ in paths] == pytest.approx([2.0, 2.1, 3.0, 3.5, 5.0])
