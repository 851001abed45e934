"""K shortest loopless paths by sidetracks (Eppstein's enumeration, with a plain heap).

One reverse Dijkstra from the target gives every node's distance to it and the shortest-path
tree. Every s–t walk is then the tree path with a sequence of *sidetracks* (edges off the
tree); a sidetrack (u, v) costs ``w(u, v) + dist[v] - dist[u] >= 0`` on top of the walk it
extends. Walks are popped from a heap in cost order and the ones that repeat a node are
skipped, so the loopless paths come out in exact cost order — the same sequence as Yen's
algorithm — for about the price of one Dijkstra plus a little work per path.
(Eppstein 1998, "Finding the k shortest paths"; Hoffman & Pavley 1959.)
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Iterator

import networkx as nx

MAX_POPS = 50_000
"""Walks examined at most before the enumeration gives up (a guard, never hit on road graphs)."""


class LazyDijkstra:
    """Distances from (or, ``reverse``, to) ``origin`` and next hops, settled lazily: only as
    far as a query needs."""

    def __init__(self, graph: nx.DiGraph, origin, weight: str = "weight", reverse: bool = False):
        # networkx's adjacency dicts: the fast path, read only
        self._adjacent = graph._pred if reverse else graph._succ
        self._weight = weight
        self.dist: dict = {}  # settled nodes only
        self.nxt: dict = {}  # reverse: the next hop towards the origin; else the previous one
        self._best = {origin: 0.0}
        self._hop: dict = {}
        self._counter = itertools.count()
        self._heap = [(0.0, next(self._counter), origin)]

    @property
    def radius(self) -> float:
        """Every node not settled yet is at least this far from the origin."""
        return self._heap[0][0] if self._heap else float("inf")

    def settle(self, node, limit: float = float("inf")) -> bool:
        """Run until ``node`` is settled (True) or the radius passes ``limit`` (False)."""
        heap, best, weight = self._heap, self._best, self._weight
        while node not in self.dist and heap and heap[0][0] <= limit:
            d, _, v = heapq.heappop(heap)
            if v in self.dist:
                continue
            self.dist[v] = d
            if v in self._hop:
                self.nxt[v] = self._hop[v]
            for u, data in self._adjacent[v].items():
                du = d + data[weight]
                if du < best.get(u, float("inf")):
                    best[u] = du
                    self._hop[u] = v
                    heapq.heappush(heap, (du, next(self._counter), u))
        return node in self.dist

    def settle_within(self, limit: float) -> None:
        """Settle every node at most ``limit`` away; :attr:`radius` is then above it."""
        self.settle(_NEVER, limit)


_NEVER = object()
"""A node no graph has."""


class ReverseDijkstra(LazyDijkstra):
    """Distances to ``target`` and next hops towards it, settled lazily."""

    def __init__(self, graph: nx.DiGraph, target, weight: str = "weight") -> None:
        super().__init__(graph, target, weight, reverse=True)


def reverse_dijkstra(graph: nx.DiGraph, target, weight: str = "weight") -> tuple[dict, dict]:
    """Distance of every node to ``target`` and its next hop on a shortest path there."""
    tree = ReverseDijkstra(graph, target, weight)
    tree.settle_within(float("inf"))
    return tree.dist, tree.nxt


def _walk(source, target, sidetracks: tuple, nxt: dict) -> tuple[list, int]:
    """Nodes of the walk (tree path from ``source``, leaving the tree at each sidetrack) and
    the index of the last sidetrack's head (0 without sidetracks)."""
    nodes = [source]
    node = source
    head = 0
    for u, v in sidetracks:
        while node != u:
            node = nxt[node]
            nodes.append(node)
        node = v
        nodes.append(v)
        head = len(nodes) - 1
    while node != target:
        node = nxt[node]
        nodes.append(node)
    return nodes, head


def _first_repeat(nodes: list) -> int:
    """Index of the first node that occurs a second time (``len(nodes)`` when none does)."""
    seen = set()
    for i, node in enumerate(nodes):
        if node in seen:
            return i
        seen.add(node)
    return len(nodes)


def shortest_simple_paths(
    graph: nx.DiGraph, source, target, weight: str = "weight", max_ratio: float = math.inf
) -> Iterator[tuple[float, list]]:
    """Yield ``(cost, nodes)`` of the loopless source–target paths in increasing cost.

    ``max_ratio`` ends the enumeration at the first path costing more than that many times the
    shortest: where few loopless paths exist, the walks with loops would otherwise go on and
    on. The reverse Dijkstra is settled lazily: a sidetrack into a node not settled yet waits in the
    heap under a lower bound of its cost until the search has to look at it.

    Raises
    ------
    networkx.NetworkXNoPath
        When the target cannot be reached from the source.
    """
    tree = ReverseDijkstra(graph, target, weight)
    if not tree.settle(source):
        raise nx.NetworkXNoPath(f"no path from {source} to {target}")
    dist, nxt, succ = tree.dist, tree.nxt, graph._succ
    counter = itertools.count()
    heap: list = [(dist[source], next(counter), (), None)]
    pops = 0
    max_cost = max_ratio * dist[source] if dist[source] > 0 else math.inf
    while heap and pops < MAX_POPS:
        cost, _, sidetracks, pending = heapq.heappop(heap)
        if cost > max_cost:
            return
        if pending is not None:  # v's distance is needed now; it is at least `radius`
            u, v, w, parent, radius = pending
            if tree.settle(v, limit=radius):
                heapq.heappush(
                    heap,
                    (parent + w + dist[v] - dist[u], next(counter), (*sidetracks, (u, v)), None),
                )
            elif tree.radius < float("inf"):
                bound = parent + w + tree.radius - dist[u]
                pending = (u, v, w, parent, tree.radius)
                heapq.heappush(heap, (bound, next(counter), sidetracks, pending))
            continue
        pops += 1
        nodes, start = _walk(source, target, sidetracks, nxt)
        repeat = _first_repeat(nodes)
        if repeat <= start:
            continue  # every extension keeps this repeated node
        if repeat == len(nodes):
            yield cost, nodes
        for u in nodes[start : min(repeat, len(nodes) - 1)]:  # deviating later keeps the repeat
            for v, data in succ[u].items():
                if v == nxt[u]:
                    continue
                w = data[weight]
                if v in dist:
                    heapq.heappush(
                        heap,
                        (cost + w + dist[v] - dist[u], next(counter), (*sidetracks, (u, v)), None),
                    )
                else:
                    bound = cost + w + tree.radius - dist[u]
                    pending = (u, v, w, cost, tree.radius)
                    heapq.heappush(heap, (bound, next(counter), sidetracks, pending))
