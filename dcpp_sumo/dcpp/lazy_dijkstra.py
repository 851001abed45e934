"""Dijkstra towards a target, settled lazily: every node's distance to the target and its next
hop on a shortest path, computed only as far as a caller asks (:class:`LazyDijkstra`), or
handed all at once by a compiled search (:class:`Completion`). The graph is a networkx
``DiGraph`` or a :class:`Weighted` (plain dicts of weights both ways). Used by
:mod:`~dcpp_sumo.dcpp.ksp`.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Mapping
from typing import NamedTuple, Protocol

import networkx as nx

_INF = math.inf


class Weighted(NamedTuple):
    """A directed graph as dicts of edge weights: ``succ[u][v]`` and ``pred[v][u]`` (the same
    edges both ways; every node has an entry in both)."""

    succ: Mapping
    pred: Mapping


def weighted(graph: nx.DiGraph | Weighted, weight: str = "weight") -> Weighted:
    """``graph`` as a :class:`Weighted` (a networkx graph is converted: O(edges))."""
    if isinstance(graph, Weighted):
        return graph
    # networkx's adjacency dicts: the fast path, read only
    succ = {u: {v: d[weight] for v, d in nbrs.items()} for u, nbrs in graph._succ.items()}
    pred = {v: {u: d[weight] for u, d in nbrs.items()} for v, nbrs in graph._pred.items()}
    return Weighted(succ, pred)


class Completion(Protocol):
    """Every node's distance to (or from) an origin at once, handed over in increasing
    distance: what :class:`LazyDijkstra` takes from a compiled search instead of settling on."""

    def distance(self, node) -> float:
        """The node's distance (infinite when it cannot be reached, or is no node)."""

    def take(self, into: dict, limit: float) -> float:
        """Put the nodes at most ``limit`` away into ``into`` (node → distance; those given
        before may be given again, with the same distance), and return the least distance of
        the nodes left (infinite when none is left)."""


class LazyDijkstra:
    """Distances from (or, ``reverse``, to) ``origin`` and next hops, settled lazily: only as
    far as a query needs. Of two nodes at the same distance the smaller is settled first, and
    of two equally short hops the one to the smaller node is kept.

    ``complete``: a function giving every node's distance at once (a :class:`Completion`;
    e.g. a compiled Dijkstra on the same weights), called once more than ``complete_after``
    nodes are settled: from then on, nodes are settled from it in increasing distance (as far
    as a query needs, as before), and the next hops of the nodes it settled are found when
    asked for (:meth:`hop`), by the same rule.
    """

    def __init__(
        self,
        graph: nx.DiGraph | Weighted,
        origin,
        weight: str = "weight",
        reverse: bool = False,
        complete: Callable[[], Completion] | None = None,
        complete_after: int = 0,
    ):
        adjacency = weighted(graph, weight)
        self._adjacent = adjacency.pred if reverse else adjacency.succ
        self._away = adjacency.succ if reverse else adjacency.pred
        self.dist: dict = {}  # settled nodes only
        self.nxt: dict = {}  # reverse: the next hop towards the origin; else the previous one
        self._best = {origin: 0.0}
        self._hop: dict = {}
        self._heap = [(0.0, origin)]
        self._origin = origin
        self._complete, self._complete_after = complete, complete_after
        self._rest: Completion | None = None  # once completed: what is left to settle
        self._radius = 0.0  # once completed: the radius

    @property
    def radius(self) -> float:
        """Every node not settled yet is at least this far from the origin."""
        if self._rest is not None:
            return self._radius
        return self._heap[0][0] if self._heap else _INF

    def settle(self, node, limit: float = _INF) -> bool:
        """Run until ``node`` is settled (True) or the radius passes ``limit`` (False)."""
        if self._rest is not None:
            return self._settle_rest(node, limit)
        heap, best, dist, nxt, hop = self._heap, self._best, self.dist, self.nxt, self._hop
        adjacent, pop, push = self._adjacent, heapq.heappop, heapq.heappush
        while node not in dist and heap and heap[0][0] <= limit:
            if self._complete is not None and len(dist) > self._complete_after:
                self._finish()
                return self._settle_rest(node, limit)
            d, v = pop(heap)
            if v in dist:
                continue
            dist[v] = d
            if v in hop:
                nxt[v] = hop[v]
            for u, w in adjacent[v].items():
                du = d + w
                bu = best.get(u, _INF)
                if du < bu:
                    best[u] = du
                    hop[u] = v
                    push(heap, (du, u))
                elif du == bu and u not in dist and v < hop[u]:
                    hop[u] = v  # as short: the smaller hop
        return node in dist

    def _finish(self) -> None:
        """Every distance from :attr:`_complete`: settled from it from now on."""
        self._rest = self._complete()
        self._complete = None
        self._radius = self._heap[0][0] if self._heap else _INF
        self._heap.clear()

    def _settle_rest(self, node, limit: float) -> bool:
        dist = self.dist
        if node in dist:
            return True
        rest = self._rest
        upto = rest.distance(node)
        if upto == limit == _INF and node is not _NEVER:
            return False  # it cannot be reached: nothing to settle for it
        upto = min(limit, upto)
        if upto >= self._radius:
            self._radius = rest.take(dist, upto)
        return node in dist

    def peek(self, node) -> float | None:
        """The node's distance when it is known without settling anything: settled, or (once
        completed) from the completion, infinite when it cannot be reached; else None."""
        found = self.dist.get(node)
        if found is None and self._rest is not None:
            return self._rest.distance(node)
        return found

    def hop(self, node):
        """The next hop of a settled node (towards the origin when ``reverse``)."""
        found = self.nxt.get(node)
        if found is None and node != self._origin:
            away = self._away[node]
            if len(away) == 1:  # the only way on (a settled node has one)
                found = next(iter(away))
            else:  # the shortest way on, of two as short the one to the smaller node
                get, best = self.dist.get, _INF
                for v, w in away.items():
                    dv = get(v)
                    if dv is not None:
                        dv += w
                        if dv < best or (dv == best and v < found):
                            best, found = dv, v
            self.nxt[node] = found
        return found

    def settle_within(self, limit: float) -> None:
        """Settle every node at most ``limit`` away; :attr:`radius` is then above it."""
        self.settle(_NEVER, limit)


_NEVER = object()
"""A node no graph has."""


class ReverseDijkstra(LazyDijkstra):
    """Distances to ``target`` and next hops towards it, settled lazily."""

    def __init__(
        self,
        graph: nx.DiGraph | Weighted,
        target,
        weight: str = "weight",
        complete: Callable[[], Completion] | None = None,
        complete_after: int = 0,
    ) -> None:
        super().__init__(graph, target, weight, True, complete, complete_after)
