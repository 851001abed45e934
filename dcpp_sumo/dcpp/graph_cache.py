"""The caches of Phase I, in one place: what a segment map and a profile make of the cost graph.

What the profile makes of the map does not depend on the obstacles, so the graph of the whole
drivable area without obstacles is built once per segment map and profile and kept as long as
the map (:func:`free_graph`; keyed weakly on the map, and on the profile object and the drivable
area's ``params``/``preference`` mappings, as
:func:`dcpp_sumo.dcpp.drivable.calculate_drivable_area` caches them). A request's graph
(:func:`drivable_graph`) is that graph with its obstacles' segments rebuilt
(:func:`dcpp_sumo.dcpp.cost_graph.with_obstacles`, which needs :func:`beside` of the map). On
the graph without obstacles, searches far from the target finish their reverse Dijkstra with
scipy's compiled one on a sparse-matrix mirror of the same weights (:func:`compiled`, kept as
long as the graph). The graph itself memoizes what routes are read from of its nodes
(``CostGraph.rows``).
"""

from __future__ import annotations

import math
import weakref
from collections import defaultdict
from collections.abc import Mapping
from dataclasses import replace
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from dcpp_sumo.dcpp.cost_graph import CostGraph, build, with_obstacles
from dcpp_sumo.dcpp.drivable import DrivableArea, MapOverlay

if TYPE_CHECKING:
    from dcpp_sumo.network.segments import SegmentMap

_NO_OBSTACLES = MapOverlay((), MappingProxyType({}))

_FREE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""SegmentMap → id(profile) → (profile, params, preference, the graph without obstacles)."""
_BESIDE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""SegmentMap → :func:`beside` of it."""
_COMPILED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""CostGraph → its :class:`Compiled` mirror."""


def free_graph(area: DrivableArea) -> CostGraph:
    """The graph of the whole drivable area without obstacles, cached per map and profile."""
    m, profile = area.segment_map, area.profile
    per_map = _FREE.setdefault(m, {})
    cached = per_map.get(id(profile))
    if (
        cached is None
        or cached[0] is not profile
        or cached[1] is not area.params
        or cached[2] is not area.preference
    ):
        free = replace(area, overlay=_NO_OBSTACLES)
        usable = {sid for sid in m.segments if area.usable(sid)}
        cached = (profile, area.params, area.preference, build(free, usable, free=True))
        per_map[id(profile)] = cached
    return cached[3]


def adopt_free_graph(area: DrivableArea, graph: CostGraph) -> None:
    """Use ``graph`` (what :func:`free_graph` built for an equal map and profile, read back
    from a disk cache) as the graph without obstacles of ``area``'s map and profile from now
    on (``area``: its view, :func:`dcpp_sumo.dcpp.drivable.profile_view`)."""
    _FREE.setdefault(area.segment_map, {})[id(area.profile)] = (
        area.profile,
        area.params,
        area.preference,
        graph,
    )


def drivable_graph(area: DrivableArea) -> CostGraph:
    """The whole cost graph of ``area``, its obstacles included: the cached graph without
    obstacles itself when none blocks a usable segment."""
    return with_obstacles(free_graph(area), area, beside(area.segment_map))


def beside(m: SegmentMap) -> Mapping[str, tuple[str, ...]]:
    """Segment → the segments a sideways move may lead to or come from (neighbours, opposite
    lanes both ways, host lane and the areas along a lane); cached per map."""
    cached = _BESIDE.get(m)
    if cached is None:
        near: dict[str, set[str]] = defaultdict(set)
        pairs = [(a, n.segment) for side in (m.left, m.right) for a, n in side.items()]
        pairs += list(m.opposite.items())
        pairs += [(s.id, s.host_lane) for s in m if s.host_lane]
        for a, b in pairs:
            near[a].add(b)
            near[b].add(a)
        cached = _BESIDE[m] = {k: tuple(sorted(v)) for k, v in near.items()}
    return cached


def adopt_beside(m: SegmentMap, near: Mapping[str, tuple[str, ...]]) -> None:
    """Use ``near`` (what :func:`beside` made of an equal map, read back from a disk cache) as
    :func:`beside` of ``m`` unless it has one already."""
    _BESIDE.setdefault(m, dict(near))


class Compiled:
    """A cached graph's reverse adjacency as a compressed sparse matrix, for scipy's compiled
    Dijkstra: the same weights, so the same distances (:func:`dcpp_sumo.dcpp.ksp.LazyDijkstra`)."""

    def __init__(self, g: CostGraph, replaced: Mapping[tuple[str, str], float]) -> None:
        names = list(g.node)
        index = {n: i for i, n in enumerate(names)}
        indptr, indices, data, pos = [0], [], [], {}
        for v in names:
            for u, w in g.pred[v].items():
                pos[v, u] = len(data)
                indices.append(index[u])
                data.append(replaced.get((v, u), w))  # the weights without a start's
            indptr.append(len(data))
        self.names = np.array(names, dtype=object)
        self.index, self.pos = index, pos
        n = len(names)
        self.matrix = csr_matrix(
            (
                np.array(data, dtype=np.float64),
                np.array(indices, dtype=np.int32),
                np.array(indptr, dtype=np.int32),
            ),
            shape=(n, n),
        )

    def distances(self, origin: str, moves: list[tuple[tuple[str, str], float]]) -> SortedDistances:
        """Every node's distance to ``origin``, with ``moves`` re-weighted (in place in the
        matrix for the search: the caller holds the graph's lock)."""
        data = self.matrix.data
        saved = [(self.pos[key], w) for key, w in moves]
        saved = [(i, data[i], w) for i, w in saved]
        try:
            for i, _, w in saved:
                data[i] = w
            dist = dijkstra(self.matrix, indices=self.index[origin])
        finally:
            for i, old, _ in saved:
                data[i] = old
        return SortedDistances(self, dist)


class SortedDistances:
    """A compiled Dijkstra's distances, handed over in increasing distance
    (:class:`dcpp_sumo.dcpp.ksp.Completion`): a search converts only the nodes it looks at."""

    def __init__(self, compiled: Compiled, dist) -> None:
        order = dist.argsort()  # ties in any order: they are taken together
        ordered = dist[order]
        self._reach = int(ordered.searchsorted(math.inf))  # the reachable nodes
        self._names, self._order, self._ordered = compiled.names, order, ordered
        self._dist, self._index = dist, compiled.index
        self._given = 0
        self._search = ordered.searchsorted

    def distance(self, node) -> float:
        i = self._index.get(node)
        return math.inf if i is None else float(self._dist[i])

    def take(self, into: dict, limit: float) -> float:
        hi = min(int(self._search(limit, "right")), self._reach)
        lo = self._given
        if hi > lo:
            names = self._names[self._order[lo:hi]].tolist()
            dist = self._ordered[lo:hi].tolist()
            into.update(zip(names, dist, strict=True))
            self._given = hi
        return float(self._ordered[hi]) if hi < self._reach else math.inf


def compiled(g: CostGraph, replaced: Mapping[tuple[str, str], float]) -> Compiled:
    """``g``'s sparse-matrix mirror, built on first use and kept as long as ``g``
    (``replaced``: the weights a search has re-weighted in place meanwhile, ``pred`` keys)."""
    found = _COMPILED.get(g)
    if found is None:
        found = _COMPILED[g] = Compiled(g, replaced)
    return found
