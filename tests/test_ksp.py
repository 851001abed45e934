"""The sidetrack enumeration against networkx's Yen implementation on random graphs."""

from __future__ import annotations

import itertools
import math

import networkx as nx
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dcpp_sumo.dcpp.ksp import ReverseDijkstra, shortest_simple_paths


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


class _Given:
    """A :class:`dcpp_sumo.dcpp.ksp.Completion` of known distances (networkx's, on the reversed
    graph), handed over in increasing distance; counts the calls."""

    def __init__(self, dist: dict) -> None:
        self._dist = dist
        self._items = sorted(dist.items(), key=lambda kv: kv[1])
        self._given = 0
        self.calls = 0

    def distance(self, node) -> float:
        return self._dist.get(node, math.inf)

    def take(self, into: dict, limit: float) -> float:
        items = self._items
        while self._given < len(items) and items[self._given][1] <= limit:
            node, d = items[self._given]
            into[node] = d
            self._given += 1
        return items[self._given][1] if self._given < len(items) else math.inf


@settings(max_examples=300, deadline=None)
@given(weighted_digraphs(), st.integers(0, 4), st.integers(1, 8))
def test_a_completed_reverse_dijkstra_gives_the_same_paths(g, after, k):
    """Finishing the reverse Dijkstra from a compiled search's distances (taken in increasing
    distance, only as far as needed) changes nothing: the same paths in the same order."""
    source, target = 0, len(g) - 1
    given_dist = nx.single_source_dijkstra_path_length(g.reverse(), target, weight="weight")
    completions: list[_Given] = []

    def complete() -> _Given:
        completions.append(_Given(given_dist))
        return completions[-1]

    def paths(**kw) -> list | None:
        try:
            return list(itertools.islice(shortest_simple_paths(g, source, target, **kw), k))
        except nx.NetworkXNoPath:
            return None

    assert paths(complete=complete, complete_after=after) == paths()
    assert len(completions) <= 1


def test_a_completed_reverse_dijkstra_settles_only_what_is_asked():
    """After completion, nodes are settled in increasing distance as far as a query needs."""
    g = nx.DiGraph()
    g.add_weighted_edges_from([("a", "t", 1), ("b", "a", 1), ("c", "b", 1), ("d", "c", 1)])
    tree = ReverseDijkstra(g, "t", complete=lambda: _Given({"t": 0, "a": 1, "b": 2, "c": 3,
                                                             "d": 4}))  # fmt: skip
    assert tree.settle("b")
    assert tree.dist == {"t": 0, "a": 1, "b": 2}
    assert tree.radius == 3
    assert not tree.settle("x") and tree.radius == 3  # no such node: nothing more settled
    assert not tree.settle("d", limit=3.5) and tree.radius == 4
    assert [tree.hop(n) for n in ("a", "b", "c")] == ["t", "a", "b"]
