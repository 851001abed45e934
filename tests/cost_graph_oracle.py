"""An independent Phase I reference: the cost graph built by the tests themselves, in networkx.

Built from the segment map, the overlay and the profile alone, by the rules of
docs/routing.md (nodes: usable segments, a blocked one split into ``#before``/``#after``
pieces of at least 1 m, an oncoming lane also as ``<id>~opposite``; successor moves d = the
node's length; sideways moves d = the lateral gap where the two nodes lie side by side;
``c = w1 d + w2 / p(u)``, plus ``w2 / p_solid_line`` across a solid line), without any code of
``dcpp_sumo.dcpp.cost_graph``. networkx's Dijkstra and Yen on it are the reference the fast
search is compared with.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass

import networkx as nx

from dcpp_sumo.dcpp.drivable import DrivableArea
from dcpp_sumo.dcpp.routing import MAX_COST_RATIO, Location

MIN_PIECE = 1.0  # [m] docs/routing.md: shorter pieces of a blocked segment are dropped
OPPOSITE = "~opposite"
EPS = 1e-6
ROUNDING = 1e-3  # [m] Route.intervals hold positions to the millimetre


@dataclass(frozen=True)
class Oracle:
    """The reference graph of one drivable area (node attributes ``segment``, ``s0``, ``s1``;
    edge attributes ``weight``, ``d``, ``move``, ``solid``)."""

    area: DrivableArea
    graph: nx.DiGraph

    def node_at(self, loc: Location) -> str | None:
        """The node holding ``loc`` (None: not drivable there)."""
        for n in _own_nodes(self.graph, loc.segment):
            a = self.graph.nodes[n]
            if a["s0"] - EPS <= loc.pos <= a["s1"] + EPS:
                return n
        return None

    def started(self, start: Location) -> nx.DiGraph:
        """A copy with the successor moves out of the start node counted from ``start``."""
        g = self.graph.copy()
        source = self.node_at(start)
        prof = self.area.profile
        for _, _v, e in g.out_edges(source, data=True):
            if e["move"] == "successor":
                e["d"] = g.nodes[source]["s1"] - start.pos
                e["weight"] = prof.w1 * e["d"] + prof.w2 / self.preference(source)
        return g

    def preference(self, node: str) -> float:
        """p(i) of a node."""
        prof, sid = self.area.profile, self.graph.nodes[node]["segment"]
        if node.endswith(OPPOSITE):
            own = [p for p in self.area.params[sid] if prof.allows(p)]
            return prof.preference("opposite_lane") + sum(prof.preference(p) for p in own)
        return self.area.preference[sid]

    def edge_cost(self, g: nx.DiGraph, nodes) -> float:
        """The sum of the edge costs along ``nodes`` on ``g`` (a :meth:`started` graph)."""
        return sum(g[u][v]["weight"] for u, v in itertools.pairwise(nodes))

    def route_cost(self, g: nx.DiGraph, route) -> float:
        """A route's cost on ``g``: its edges, plus ``w1`` times the metres it drives in the
        target node (from where it says it enters it: to :data:`ROUNDING`)."""
        entry, leave = route.intervals[-1]
        return self.edge_cost(g, route.nodes) + self.area.profile.w1 * (leave - entry)

    def cost_tolerance(self) -> float:
        """How far a route's cost may be from :meth:`route_cost` (the rounded interval)."""
        return 2 * ROUNDING * self.area.profile.w1 + 1e-9

    def k_shortest(self, start: Location, target: Location, k: int) -> list[float] | None:
        """Yen's k cheapest loopless paths' edge costs, none over MAX_COST_RATIO × the best
        (None: no route; [0.0]: start and target in one node)."""
        source, sink = self.node_at(start), self.node_at(target)
        if source == sink:
            return None if target.pos < start.pos else [0.0]
        g = self.started(start)
        if not nx.has_path(g, source, sink):
            return None
        costs = [
            self.edge_cost(g, p)
            for p in itertools.islice(nx.shortest_simple_paths(g, source, sink, "weight"), k)
        ]
        return [c for c in costs if c <= MAX_COST_RATIO * costs[0] + 1e-9]


def oracle(area: DrivableArea) -> Oracle:
    """The reference cost graph of the whole of ``area``."""
    m, prof = area.segment_map, area.profile
    usable = sorted(sid for sid in m.segments if area.usable(sid))
    g = nx.DiGraph()
    for sid in usable:
        for name, s0, s1 in _pieces(area, sid):
            g.add_node(name, segment=sid, s0=s0, s1=s1)
    if prof.allows("opposite_lane"):
        for a, b in m.opposite.items():
            if _onroad(area, a) and _onroad(area, b) and b not in area.overlay.blocked:
                g.add_node(b + OPPOSITE, segment=b, s0=0.0, s1=m[b].length)
    o = Oracle(area, g)
    for u, a in list(g.nodes(data=True)):  # successor moves: end of u to the start of v
        if u.endswith(OPPOSITE) or a["s1"] < m[a["segment"]].length - EPS:
            continue
        d = a["s1"] - a["s0"]
        for nxt in m.successors.get(a["segment"], ()):
            for v in [n for n in _own_nodes(g, nxt) if g.nodes[n]["s0"] <= EPS]:
                w = prof.w1 * d + prof.w2 / o.preference(u)
                g.add_edge(u, v, weight=w, d=d, move="successor", solid=False)
    for a, b, frame, solid in _beside(area):
        gap = (m[a].width + m[b].width) / 2.0
        for u, v in itertools.product(_nodes_of(g, a, frame), _nodes_of(g, b, frame, True)):
            if _overlap(area, g, u, v, frame) > 0.0:
                w = prof.w1 * gap + prof.w2 / o.preference(u)
                if solid:
                    w += prof.w2 / prof.preference("solid_line")
                g.add_edge(u, v, weight=w, d=gap, move="lateral", solid=solid)
    return o


def _onroad(area: DrivableArea, sid: str) -> bool:
    return area.usable(sid) and "junction" not in area.segment_map[sid].attributes


def _pieces(area: DrivableArea, sid: str) -> Iterator[tuple[str, float, float]]:
    length = area.segment_map[sid].length
    if sid not in area.overlay.blocked:
        yield sid, 0.0, length
        return
    b0, b1 = area.overlay.blocked[sid]
    if b0 >= MIN_PIECE:
        yield sid + "#before", 0.0, b0
    if length - b1 >= MIN_PIECE:
        yield sid + "#after", b1, length


def _beside(area: DrivableArea) -> Iterator[tuple[str, str, str, bool]]:
    """(a, b, frame, solid) for the sideways moves between segments (b's ``~opposite`` node
    for frame ``reverse``, and back)."""
    m, prof = area.segment_map, area.profile
    for a in m.segments:
        if not _onroad(area, a):
            continue
        for side in (m.left, m.right):
            nb = side.get(a)
            if nb is None or not _onroad(area, nb.segment):
                continue
            if nb.can_change:
                yield a, nb.segment, "same", False
            elif prof.allows("solid_line"):
                yield a, nb.segment, "same", True
        host = m[a].host_lane
        if host and area.usable(host):
            yield a, host, "to_host", False
            yield host, a, "from_host", False
    if prof.allows("opposite_lane"):
        for a, b in m.opposite.items():
            if _onroad(area, a) and _onroad(area, b) and b not in area.overlay.blocked:
                yield a, b, "reverse", False  # a to b~opposite
                yield b, a, "unreverse", False  # b~opposite to a


def _nodes_of(g: nx.DiGraph, sid: str, frame: str, target: bool = False) -> list[str]:
    opposite = (frame == "reverse" and target) or (frame == "unreverse" and not target)
    if opposite:
        return [sid + OPPOSITE] if sid + OPPOSITE in g else []
    return _own_nodes(g, sid)


def _own_nodes(g: nx.DiGraph, sid: str) -> list[str]:
    """The nodes of segment ``sid`` driven in its direction: itself or its pieces."""
    return [n for n in (sid, sid + "#before", sid + "#after") if n in g]


def _overlap(area: DrivableArea, g: nx.DiGraph, u: str, v: str, frame: str) -> float:
    """How far [m along v] u and v lie side by side: u's extent mapped onto v's segment."""
    m = area.segment_map
    a, b = g.nodes[u]["segment"], g.nodes[v]["segment"]
    la, lb = m[a].length, m[b].length

    def onto(s: float) -> float:
        if frame == "same":
            return s * lb / la if la > 0 else s
        if frame in ("reverse", "unreverse"):
            return lb - s * lb / la if la > 0 else lb - s
        if frame == "to_host":
            h0, h1 = m[a].host_range
            return h0 + s * (h1 - h0) / la if la > 0 else h0
        h0, h1 = m[b].host_range  # from_host
        return (s - h0) * lb / (h1 - h0) if h1 > h0 else 0.0

    lo, hi = sorted((onto(g.nodes[u]["s0"]), onto(g.nodes[u]["s1"])))
    return min(hi, g.nodes[v]["s1"]) - max(lo, g.nodes[v]["s0"])
