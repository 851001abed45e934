"""Phase I: the cost graph over the drivable area and the k best loopless routes.

Nodes are the usable segments of a :class:`~dcpp_sumo.drivable.DrivableArea`; a segment the
overlay blocks over ``(s0, s1)`` becomes two nodes, ``<id>#before`` (``[0, s0]``) and
``<id>#after`` (``[s1, length]``). Directed edges:

- successor moves (SUMO connections): ``d(i, j)`` = length of node i [m];
- lateral moves to a same-edge neighbour and between an area segment (parking, bus stop,
  off-road) and its host lane, where the two nodes overlap along the road: ``d(i, j)`` = the
  lateral gap between their centre lines [m] (as lanelet2's distance cost treats lane
  changes). A move across a line a passenger car may not cross is a ``solid_line``
  transition: it adds ``w2 / p_solid_line`` and counts one crossing. No lane changes inside
  junctions.
- the oncoming lane: where O+ has ``opposite_lane``, each opposite lane b of a lane a is also
  a node ``<b>~opposite`` (b driven against its direction), on which ``opposite_lane`` is
  present: ``p = p_opposite_lane`` (plus b's own area parameters), reached from and left to
  a sideways like a neighbour.

Edge cost, the paper's formula: ``c(i, j) = w1 d(i, j) + w2 / p(i)`` with
``p(i) = Σ_k h_k(i) p_k(i)`` from the drivable area (nominal segments: the nominal
preference). A route's cost is the sum over its edges plus ``w1`` times the distance into
the target node; distances out of the start node count from the start position.

Windows, exactly: :func:`find_routes` builds the graph only over a window around start, target
and obstacles (:data:`WINDOW_MARGIN` first) and returns its routes only when they are provably
those of the whole drivable area. The enumeration examined the window's loopless paths up to a
cost, its *horizon* (the last path examined, or ``MAX_COST_RATIO`` × the best when it ran out);
a path of the whole graph that leaves the window costs at least the cheapest way from the start
to a move out of the window plus the cheapest way from a move into it to the target (two
disjoint parts of it, both inside the window: :func:`leave_bound`). When that bound exceeds the
horizon, the whole graph's enumeration examines the same paths (up to the order of equal
costs); otherwise the window grows, and after :data:`MAX_WINDOWS` windows, or once a window
would cover :data:`WHOLE_SHARE` of the map, the whole graph is searched.
"""

from __future__ import annotations

import itertools
import logging
import math
import weakref
from collections import defaultdict
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, replace

import networkx as nx
from shapely import affinity
from shapely.geometry import MultiPoint, Point, Polygon, box

from dcpp_sumo import ksp
from dcpp_sumo.drivable import DrivableArea
from dcpp_sumo.errors import InputError, NoCandidates

log = logging.getLogger(__name__)

MIN_PIECE = 1.0
"""Pieces of a blocked segment shorter than this [m] are dropped."""
MAX_EXAMINED = 60
"""Loopless routes examined at most while looking for k distinct ones."""
MAX_COST_RATIO = 10.0
"""Routes costing more than this times the best one are not offered."""
WINDOW_MARGIN = 150.0
"""Margin [m] of the first window around start, target and obstacles."""
MAX_WINDOWS = 4
"""Windows tried, each larger, before the whole graph is searched."""
WHOLE_SHARE = 0.5
"""A window covering this share of the map's bounding box is not built: the whole graph is."""
WINDOW_SLACK = 50.0
"""[m] of slack on each side of a grown window (:func:`reach_window`)."""


OPPOSITE = "~opposite"
PIECES = ("#before", "#after")


def node_segment(node: str) -> str:
    """The segment id of a cost-graph node (``<id>``, ``<id>#before``, ``<id>~opposite``...)."""
    node = node.removesuffix(OPPOSITE)
    for suffix in PIECES:
        node = node.removesuffix(suffix)
    return node


class NoRoute(NoCandidates):
    """Zero candidates found: no route from start to target in the drivable area.

    ``graphs``: the cost graphs :func:`route_search` built to know it (``whole_graph``: the
    last was the whole drivable area's); 0 when raised elsewhere.
    """

    graphs: int = 0
    whole_graph: bool = False


@dataclass(frozen=True)
class Location:
    """A position ``pos`` [m] along segment ``segment``."""

    segment: str
    pos: float


@dataclass(frozen=True)
class OddModification:
    """An O+ parameter a route uses: metres on it, crossings (transitions), and the time [s]
    it takes at the parameter's speed cap (candidates only; None without a cap)."""

    parameter: str
    length_m: float
    count: int
    duration_s: float | None = None


@dataclass(frozen=True)
class Route:
    """One Phase I route: node ids, the segments in order, cost and its parts."""

    nodes: tuple[str, ...]
    segments: tuple[str, ...]
    cost: float
    distance_cost: float
    preference_cost: float
    distance_m: float
    odd_modifications: tuple[OddModification, ...]
    intervals: tuple[tuple[float, float], ...] = ()  # per node: entry and exit [m along it]
    rank: int = 0

    @property
    def parameters(self) -> frozenset[str]:
        """The O+ parameters the route uses."""
        return frozenset(m.parameter for m in self.odd_modifications)


@dataclass(frozen=True, eq=False)
class CostGraph:
    """The directed cost graph; node attributes ``segment``, ``s0``, ``s1`` [m].

    ``window``: the usable segments it was built over (None: the whole drivable area).
    """

    graph: nx.DiGraph
    area: DrivableArea
    pieces: dict[str, tuple[str, ...]]  # segment id → its node ids
    window: frozenset[str] | None = None

    def node_at(self, loc: Location) -> str:
        """The node containing ``loc``; InputError when not in the drivable area."""
        nodes = self.pieces.get(loc.segment)
        if not nodes:
            raise InputError(
                f"location {loc.segment}:{loc.pos:g}: not a usable segment of the window"
            )
        for node in nodes:
            data = self.graph.nodes[node]
            if data["s0"] - 1e-6 <= loc.pos <= data["s1"] + 1e-6:
                return node
        raise InputError(
            f"location {loc.segment}:{loc.pos:g}: inside the blocked part of the segment"
        )


def _pieces(area: DrivableArea, segment_ids) -> Iterator[tuple[str, str, float, float]]:
    """(node, segment, s0, s1) for every usable segment, split around blocked intervals."""
    blocked = area.overlay.blocked
    for sid in segment_ids:
        length = area.segment_map[sid].length
        if sid not in blocked:
            yield sid, sid, 0.0, length
            continue
        b0, b1 = blocked[sid]
        if b0 >= MIN_PIECE:
            yield sid + PIECES[0], sid, 0.0, b0
        if length - b1 >= MIN_PIECE:
            yield sid + PIECES[1], sid, b1, length


def _lateral_pairs(
    area: DrivableArea, usable: set[str]
) -> Iterator[tuple[str, str, str | None, str]]:
    """(a, b, transition, frame) for every lateral move between usable segments."""
    m = area.segment_map
    on_road = {sid for sid in usable if "junction" not in m[sid].attributes}  # no lane changes
    for a in on_road:  # inside junctions, as in SUMO
        for side in (m.left, m.right):
            nb = side.get(a)
            if nb is not None and nb.segment in on_road:
                yield a, nb.segment, None if nb.can_change else "solid_line", "same"
        host = m[a].host_lane
        if host in usable:
            yield a, host, None, "to_host"
            yield host, a, None, "from_host"


def _to_frame(area: DrivableArea, a: str, b: str, frame: str, s: float) -> float:
    """Position ``s`` along segment a, expressed along segment b [m]."""
    m = area.segment_map
    la, lb = m[a].length, m[b].length
    if frame == "same":
        return s * lb / la if la > 0 else s
    if frame == "reverse":
        return lb - s * lb / la if la > 0 else lb - s
    if frame == "to_host":
        h0, h1 = m[a].host_range
        return h0 + s * (h1 - h0) / la if la > 0 else h0
    h0, h1 = m[b].host_range  # from_host
    return (s - h0) * lb / (h1 - h0) if h1 > h0 else 0.0


def build_cost_graph(area: DrivableArea, window=None) -> CostGraph:
    """The Phase I graph over D, restricted to segments meeting ``window`` (a shapely geometry)."""
    m, profile = area.segment_map, area.profile
    ids = [s.id for s in m.query(window)] if window is not None else list(m.segments)
    usable = {sid for sid in ids if area.usable(sid)}
    nodes: dict[str, dict] = {}
    pieces: dict[str, list[str]] = defaultdict(list)
    for node, sid, s0, s1 in _pieces(area, sorted(usable)):
        pref = area.preference[sid]
        nodes[node] = {"segment": sid, "s0": s0, "s1": s1, "params": area.params[sid], "pref": pref}
        pieces[sid].append(node)
    lateral = list(_lateral_pairs(area, usable))
    if profile.allows("opposite_lane"):
        lateral += _opposite_nodes(nodes, area, usable, pieces)
    g = nx.DiGraph()
    g.add_nodes_from(nodes.items())
    g.add_edges_from(_successor_edges(area, usable, nodes, pieces))
    g.add_edges_from(_lateral_edges(area, lateral, nodes, pieces))
    inside = frozenset(usable) if window is not None else None
    return CostGraph(g, area, {k: tuple(v) for k, v in pieces.items()}, inside)


def _successor_edges(area: DrivableArea, usable: set[str], nodes: dict, pieces: dict) -> Iterator:
    """(u, v, data) for the moves along SUMO connections, end of one node to start of next."""
    m, w1, w2 = area.segment_map, area.profile.w1, area.profile.w2
    for sid in usable:
        own = pieces.get(sid)
        if not own or nodes[own[-1]]["s1"] < m[sid].length - 1e-6:
            continue
        u = nodes[own[-1]]
        d = u["s1"] - u["s0"]
        data = {"weight": w1 * d + w2 / u["pref"], "d": d, "move": "successor", "transition": None}
        for nxt in m.successors.get(sid, ()):
            first = pieces.get(nxt)
            if first and nodes[first[0]]["s0"] <= 1e-6:
                yield own[-1], first[0], dict(data)


def _lateral_edges(area: DrivableArea, lateral: list, nodes: dict, pieces: dict) -> Iterator:
    """(u, v, data) for the sideways moves between pieces that lie beside each other."""
    m, profile, w1, w2 = area.segment_map, area.profile, area.profile.w1, area.profile.w2
    for a, b, transition, frame in lateral:
        if transition and not profile.allows(transition):
            continue
        sa, sb = a.removesuffix(OPPOSITE), b.removesuffix(OPPOSITE)
        gap = (m[sa].width + m[sb].width) / 2.0
        extra = w2 / profile.preference(transition) if transition == "solid_line" else 0.0
        counted = transition if extra or b.endswith(OPPOSITE) else None
        la, lb = m[sa].length, m[sb].length
        aligned = frame in ("same", "reverse")
        for u, v in itertools.product(pieces.get(a, ()), pieces.get(b, ())):
            du, dv = nodes[u], nodes[v]
            if aligned and du["s0"] == dv["s0"] == 0.0 and du["s1"] == la and dv["s1"] == lb:
                overlap = lb  # two whole lanes side by side
            else:
                lo, hi = sorted(_to_frame(area, sa, sb, frame, s) for s in (du["s0"], du["s1"]))
                overlap = min(hi, dv["s1"]) - max(lo, dv["s0"])
            if overlap > 0.0:
                weight = w1 * gap + w2 / du["pref"] + extra
                yield (
                    u,
                    v,
                    {
                        "weight": weight,
                        "d": gap,
                        "move": "lateral",
                        "transition": counted,
                        "frame": frame,
                    },
                )


def _opposite_nodes(
    nodes: dict, area: DrivableArea, usable: set[str], pieces: dict[str, list[str]]
) -> list[tuple[str, str, str, str]]:
    """Add ``<b>~opposite`` nodes for the oncoming lanes; return their lateral pairs."""
    m, profile = area.segment_map, area.profile
    pairs = []
    for a, b in m.opposite.items():
        if not (a in usable and b in usable and b not in area.overlay.blocked):
            continue
        if "junction" in m[a].attributes or "junction" in m[b].attributes:
            continue
        node = b + OPPOSITE
        if node not in nodes:
            pref = profile.preference("opposite_lane") + sum(
                profile.preference(p) for p in area.params[b] if profile.allows(p)
            )
            params = area.params[b] | {"opposite_lane"}
            nodes[node] = {
                "segment": b,
                "s0": 0.0,
                "s1": m[b].length,
                "params": params,
                "pref": pref,
            }
            pieces[node] = [node]
        pairs += [(a, node, "opposite_lane", "reverse"), (node, a, "opposite_lane", "reverse")]
    return pairs


def window_around(
    area: DrivableArea, start: Location, target: Location, margin: float = WINDOW_MARGIN
):
    """A window polygon around start, target and the obstacles, grown by ``margin`` [m]."""
    points = _points(area, start, target) + [o.polygon.centroid for o in area.overlay.obstacles]
    return MultiPoint(points).convex_hull.buffer(margin)


def _route(cg: CostGraph, nodes: list[str], start: Location, target: Location) -> Route:
    """The Route along ``nodes``: costs from the edge data, metres and ODD modifications.

    These helpers read networkx's adjacency dicts (``_node``, ``_succ``) directly: the views
    cost more than the work here.
    """
    g, w1 = cg.graph, cg.area.profile.w1
    edges = [g._succ[u][v] for u, v in itertools.pairwise(nodes)]
    intervals = _intervals(cg, nodes, start, target)
    on = [
        abs(b - a) if n.endswith(OPPOSITE) else max(b - a, 0.0)
        for n, (a, b) in zip(nodes, intervals, strict=True)
    ]
    tail = on[-1]
    dist_cost = w1 * (sum(e["d"] for e in edges) + tail)
    pref_cost = sum(e["weight"] - w1 * e["d"] for e in edges)
    used: dict[str, list[float]] = defaultdict(lambda: [0.0, 0])
    for e in edges:
        if e["transition"]:
            used[e["transition"]][1] += 1
    for node, metres in zip(nodes, on, strict=True):
        for param in g._node[node]["params"]:
            used[param][0] += metres
    mods = tuple(OddModification(p, round(v[0], 2), int(v[1])) for p, v in sorted(used.items()))
    segments = tuple(dict.fromkeys(g._node[n]["segment"] for n in nodes))
    return Route(
        tuple(nodes),
        segments,
        dist_cost + pref_cost,
        dist_cost,
        pref_cost,
        round(sum(on), 2),
        mods,
        tuple((round(a, 3), round(b, 3)) for a, b in intervals),
    )


def _signature(cg: CostGraph, nodes: list[str]) -> tuple[frozenset[str], frozenset[str]]:
    """Segments and O+ parameters of a path: what an operator tells options apart by."""
    g = cg.graph
    params = {p for n in nodes for p in g._node[n]["params"]}
    params |= {g._succ[u][v]["transition"] for u, v in itertools.pairwise(nodes)} - {None}
    return frozenset(g._node[n]["segment"] for n in nodes), frozenset(params)


def _intervals(cg: CostGraph, nodes: list[str], start: Location, target: Location) -> list:
    """Where each node is entered and left [m along its segment], in driving order.

    A successor move leaves a node at its end and enters the next at its start. A sideways
    move happens where both nodes lie side by side: as early as possible into a node that is
    at least as preferred (back to the lane after a bypass, or a plain lane change), as late
    as possible into a less preferred one (stay in the lane until the obstacle), so the O+
    metres are the ones the bypass needs.
    """
    g = cg.graph
    entry = start.pos
    out = []
    for u, v in itertools.pairwise(nodes):
        du, dv, e = g._node[u], g._node[v], g._succ[u][v]
        if e["move"] == "successor":
            out.append((entry, du["s1"]))
            entry = dv["s0"]
            continue
        su, sv = du["segment"], dv["segment"]
        back = {
            "same": "same",
            "reverse": "reverse",
            "to_host": "from_host",
            "from_host": "to_host",
        }
        ends = sorted(_to_frame(cg.area, sv, su, back[e["frame"]], s) for s in (dv["s0"], dv["s1"]))
        lo, hi = max(ends[0], du["s0"]), min(ends[1], du["s1"])
        forward = not u.endswith(OPPOSITE)
        early = dv["pref"] >= du["pref"]
        if forward:
            leave = max(lo, min(entry, hi)) if early else hi
            leave = max(leave, entry) if entry <= hi else hi
        else:
            leave = min(hi, max(entry, lo)) if early else lo
            leave = min(leave, entry) if entry >= lo else lo
        out.append((entry, leave))
        entry = _to_frame(cg.area, su, sv, e["frame"], leave)
    last = g._node[nodes[-1]]["s0"] if len(nodes) > 1 else start.pos
    out.append(
        (entry if len(nodes) > 1 else last, max(target.pos, entry if len(nodes) > 1 else last))
    )
    return out


def _start_at(cg: CostGraph, source: str, start: Location) -> None:
    """Let the successor moves out of the start node count only the distance from ``start``."""
    profile, node = cg.area.profile, cg.graph._node[source]
    for data in cg.graph.succ[source].values():
        if data["move"] == "successor":
            data["d"] = node["s1"] - start.pos
            data["weight"] = profile.w1 * data["d"] + profile.w2 / node["pref"]


def _distinct(
    signature: tuple[frozenset[str], frozenset[str]],
    accepted: list[tuple[frozenset[str], frozenset[str]]],
    share: float,
) -> bool:
    """False when an accepted path has the same parameters and shares > ``share`` of segments."""
    segments, params = signature
    for other_segments, other_params in accepted:
        if params == other_params:
            common = len(segments & other_segments) / max(
                min(len(segments), len(other_segments)), 1
            )
            if common > share:
                return False
    return True


@dataclass(frozen=True, eq=False)
class RouteSearch:
    """A Phase I search: the routes, the cost graph they come from, and how it was found.

    ``window``: the polygon (net XY) in which the routes were proved to be the whole drivable
    area's (None: the whole graph was searched); ``graphs``: cost graphs built on the way.
    """

    routes: tuple[Route, ...]
    graph: CostGraph
    window: Polygon | None
    graphs: int


def find_routes(
    area: DrivableArea,
    start: Location,
    target: Location,
    k: int | None = None,
    distinct: bool = True,
    share: float | None = None,
    window_margin: float | None = WINDOW_MARGIN,
    max_ratio: float = MAX_COST_RATIO,
) -> list[Route]:
    """The k best loopless routes from ``start`` to ``target``, by cost, none costing more
    than ``max_ratio`` times the best.

    The routes come from :func:`dcpp_sumo.ksp.shortest_simple_paths`: the same sequence as
    Yen's algorithm, for about the price of one Dijkstra. They are the whole drivable area's
    best, at any distance: the search starts in a window of ``window_margin`` [m] around the
    scene and grows it until the routes provably lie inside (module docstring);
    ``window_margin=None`` searches the whole graph at once.

    With ``distinct``, routes that an operator would not see as different (same O+
    parameters, more than ``share`` of their segments in common; default: the profile's
    ``distinct_share``) are skipped in favour of the
    next one; ``distinct=False`` gives the pure k-shortest (Yen) result.

    Raises
    ------
    InputError
        Start or target not in the drivable area, or inside a blocked interval.
    NoRoute
        No route exists ("Zero candidates found").
    """
    search = route_search(area, start, target, k, distinct, share, window_margin, max_ratio)
    return list(search.routes)


def route_search(
    area: DrivableArea,
    start: Location,
    target: Location,
    k: int | None = None,
    distinct: bool = True,
    share: float | None = None,
    window_margin: float | None = WINDOW_MARGIN,
    max_ratio: float = MAX_COST_RATIO,
) -> RouteSearch:
    """:func:`find_routes` with the cost graph and the window it was proved in.

    The first window is :func:`window_around` with ``window_margin``; a larger one is the
    ellipse around start and target that holds every point a path costing the horizon could
    reach (:func:`reach_window`, ``horizon / w1`` plus :data:`WINDOW_SLACK` each side), at
    least 1.5 times the last one's reach (3 times when the last window had no route at all).
    """
    graphs, whole = 0, box(*area.segment_map.bounds)
    window = window_around(area, start, target, window_margin) if window_margin else None
    reach = _distance(area, start, target) + 2.0 * (window_margin or 0.0)
    while window is not None and graphs < MAX_WINDOWS:
        if window.intersection(whole).area >= WHOLE_SHARE * whole.area:
            break  # cheaper to search everything than to build most of it and prove
        cg = build_cost_graph(area, window)
        graphs += 1
        found = _search(cg, start, target, k, distinct, share, max_ratio)
        bound = leave_bound(cg, found.source, found.sink, found.horizon)
        if bound == math.inf or found.horizon < bound:  # inf: no path can leave the window
            return _result(found, cg, window, graphs, start, target)
        w1 = area.profile.w1
        need = found.horizon / w1 + 2.0 * WINDOW_SLACK if w1 > 0 else math.inf
        reach = max(1.5 * reach, need) if math.isfinite(need) else 3.0 * reach
        log.debug("window %d not proved (horizon %.1f): reach %.0f m", graphs, found.horizon, reach)
        window = reach_window(area, start, target, reach)
    cg = build_cost_graph(area)
    found = _search(cg, start, target, k, distinct, share, max_ratio)
    return _result(found, cg, None, graphs + 1, start, target)


def _points(area: DrivableArea, start: Location, target: Location):
    m = area.segment_map
    return [
        m[loc.segment].centerline.interpolate(min(loc.pos, m[loc.segment].length))
        for loc in (start, target)
    ]


def _distance(area: DrivableArea, start: Location, target: Location) -> float:
    a, b = _points(area, start, target)
    return a.distance(b)


def reach_window(area: DrivableArea, start: Location, target: Location, reach: float):
    """The ellipse of the points p with ``|p - start| + |p - target| <= reach`` [m] (start and
    target as points of the net): all that a path of that length could touch, if the lanes are
    at least as long as the straight line; with the obstacles' centroids."""
    a_pt, b_pt = _points(area, start, target)
    d = a_pt.distance(b_pt)
    major = max(reach, d + 1.0) / 2.0
    minor = math.sqrt(max(major**2 - (d / 2.0) ** 2, 1.0))
    angle = math.degrees(math.atan2(b_pt.y - a_pt.y, b_pt.x - a_pt.x))
    ellipse = affinity.scale(Point(0.0, 0.0).buffer(1.0, quad_segs=16), major, minor)
    ellipse = affinity.rotate(ellipse, angle, origin=(0.0, 0.0))
    ellipse = affinity.translate(ellipse, (a_pt.x + b_pt.x) / 2.0, (a_pt.y + b_pt.y) / 2.0)
    obstacles = [o.polygon.centroid for o in area.overlay.obstacles]
    return ellipse.union(MultiPoint(obstacles).buffer(WINDOW_SLACK)) if obstacles else ellipse


def _result(
    found: _Found, cg: CostGraph, window, graphs: int, start: Location, target: Location
) -> RouteSearch:
    if not found.routes:
        error = NoRoute(
            f"Zero candidates found: no route from {start.segment}:{start.pos:g} to "
            f"{target.segment}:{target.pos:g} under profile {cg.area.profile.name}"
        )
        error.graphs, error.whole_graph = graphs, window is None
        raise error
    return RouteSearch(tuple(found.routes), cg, window, graphs)


@dataclass(frozen=True)
class _Found:
    """The routes of one graph; ``horizon``: every loopless path of the graph cheaper than it
    (in edge weight, as the enumeration orders them) was examined."""

    routes: list[Route]
    horizon: float
    source: str
    sink: str


def leave_bound(cg: CostGraph, source: str, sink: str, limit: float = math.inf) -> float:
    """A lower bound on the edge weight of every ``source``–``sink`` path of the whole graph
    that leaves the window of ``cg`` (inf: none can; always inf on a whole graph).

    Such a path is inside the window up to its first move out, u → x, and again from its
    last move in, y → v: it costs at least ``dist(source, u) + c(u, x)`` plus
    ``c(y, v) + dist(v, sink)``, two disjoint parts of it, with both distances within the
    window and the moves' costs bounded from the map (:func:`_exit_cost`,
    :func:`_entry_cost`). The distances are settled only up to ``limit``: a bound above it is
    returned as soon as it is known.
    """
    if cg.window is None:
        return math.inf
    forward = ksp.LazyDijkstra(cg.graph, source)
    forward.settle_within(limit)
    exits = (d + _exit_cost(cg, u, u == source) for u, d in forward.dist.items())
    out = min(min(exits, default=math.inf), forward.radius)
    if out > limit:
        return out
    back = ksp.LazyDijkstra(cg.graph, sink, reverse=True)
    back.settle_within(limit - out)
    entries = (d + _entry_cost(cg, v) for v, d in back.dist.items())
    return out + min(min(entries, default=math.inf), back.radius)


def _outside(cg: CostGraph, segments) -> list[str]:
    """The drivable ``segments`` that are not in the window of ``cg``."""
    inside, area = cg.window, cg.area
    return [s for s in segments if s not in inside and area.usable(s)]


def _exit_cost(cg: CostGraph, node: str, is_source: bool) -> float:
    """Least cost of a move from ``node`` out of the window (inf: none): a successor move
    costs at least the node's length (from the start position on the start node: >= 0) and a
    sideways move the lateral gap, each plus ``w2 / p(node)``."""
    m, profile, data = cg.area.segment_map, cg.area.profile, cg.graph._node[node]
    sid = data["segment"]
    gaps = [(m[sid].width + m[x].width) / 2.0 for x in _outside(cg, _beside(m).get(sid, ()))]
    if not node.endswith(OPPOSITE) and _outside(cg, m.successors.get(sid, ())):
        gaps.append(0.0 if is_source else data["s1"] - data["s0"])
    return profile.w1 * min(gaps, default=math.inf) + profile.w2 / data["pref"]


def _entry_cost(cg: CostGraph, node: str) -> float:
    """Least cost of a move into the window onto ``node`` (inf: none): from a predecessor at
    least its length (its last piece when blocked) plus ``w2 / p`` of it, sideways at least the
    lateral gap."""
    m, area, profile = cg.area.segment_map, cg.area, cg.area.profile
    sid = cg.graph._node[node]["segment"]
    gaps = [(m[sid].width + m[y].width) / 2.0 for y in _outside(cg, _beside(m).get(sid, ()))]
    costs = [profile.w1 * g for g in gaps]
    if not node.endswith(OPPOSITE):
        blocked = area.overlay.blocked
        for y in _outside(cg, m.predecessors.get(sid, ())):
            length = m[y].length - (blocked[y][1] if y in blocked else 0.0)
            costs.append(profile.w1 * length + profile.w2 / area.preference[y])
    return min(costs, default=math.inf)


_BESIDE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _beside(m) -> Mapping[str, tuple[str, ...]]:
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


def search_routes(
    cg: CostGraph,
    start: Location,
    target: Location,
    k: int | None = None,
    distinct: bool = True,
    share: float | None = None,
) -> list[Route]:
    """:func:`find_routes` on a cost graph built already (its routes, whatever the window).

    The successor moves out of the start node are re-weighted for ``start`` in place.
    """
    found = _search(cg, start, target, k, distinct, share)
    return list(_result(found, cg, None, 0, start, target).routes)


def _search(
    cg: CostGraph,
    start: Location,
    target: Location,
    k: int | None,
    distinct: bool,
    share: float | None,
    max_ratio: float = MAX_COST_RATIO,
) -> _Found:
    area = cg.area
    k = area.profile.k if k is None else k
    share = area.profile.distinct_share if share is None else share
    if k < 1:
        raise InputError(f"k: must be >= 1, got {k}")
    source, sink = cg.node_at(start), cg.node_at(target)
    if source == sink:
        if target.pos < start.pos:
            raise NoRoute(
                f"Zero candidates found: target {target.segment}:{target.pos:g} "
                "lies behind the start"
            )
        return _Found([_route(cg, [source], start, target)], -math.inf, source, sink)
    _start_at(cg, source, start)
    routes: list[Route] = []
    accepted: list[tuple[frozenset[str], frozenset[str]]] = []
    horizon = math.inf  # no path at all: nothing is proved inside a window
    try:
        paths = ksp.shortest_simple_paths(
            cg.graph, source, sink, weight="weight", max_ratio=max_ratio
        )
        for examined, (cost, path) in enumerate(paths):
            if examined == 0:  # if the paths run out: those up to where the ratio ends them
                horizon = max_ratio * cost if cost > 0 else math.inf
            signature = _signature(cg, path)
            if not distinct or _distinct(signature, accepted, share):
                accepted.append(signature)
                routes.append(_route(cg, path, start, target))
            if len(routes) == k or examined + 1 >= MAX_EXAMINED:
                horizon = cost
                break
    except nx.NetworkXNoPath:
        pass
    routes.sort(key=lambda r: r.cost)
    return _Found([replace(r, rank=i + 1) for i, r in enumerate(routes)], horizon, source, sink)


def target_past(segment_map, lanes: list[str], lane: str, pos: float, distance: float) -> Location:
    """The point ``distance`` [m] past ``pos`` on ``lane`` along the lane sequence ``lanes``.

    ``lanes`` is the ego's planned route as consecutive segments (internal lanes included);
    it must contain ``lane``. Past the end of the sequence the target is its last point.
    """
    if lane not in lanes:
        raise InputError(f"lane {lane!r} is not on the planned route")
    remaining = distance
    for i, sid in enumerate(lanes[lanes.index(lane) :]):
        length = segment_map[sid].length
        here = pos if i == 0 else 0.0
        if here + remaining <= length:
            return Location(sid, here + remaining)
        remaining -= length - here
    return Location(lanes[-1], segment_map[lanes[-1]].length)


def straight_ahead(segment_map, lane: str, distance: float, route: Sequence[str] = ()) -> list[str]:
    """Lanes from ``lane`` on for ``distance`` [m]: along ``route`` (edge ids) where a successor
    leads on it, else the successor that turns least."""
    lanes = [lane]
    covered = segment_map[lane].length
    while covered < distance:
        options = [s for s in segment_map.successors.get(lanes[-1], ()) if s not in lanes]
        if not options:
            break
        following = _next_route_edge(segment_map, lanes, route)
        on_route = [s for s in options if following and _leads_to(segment_map, s, following)]
        heading = _end_heading(segment_map[lanes[-1]])
        lanes.append(
            min(
                on_route or options,
                key=lambda s: abs(_turn(heading, _start_heading(segment_map[s]))),
            )
        )
        covered += segment_map[lanes[-1]].length
    return lanes


def _next_route_edge(segment_map, lanes: list[str], route: Sequence[str]) -> str | None:
    """The route edge after the last normal edge of ``lanes`` (None off the route)."""
    for sid in reversed(lanes):
        edge = segment_map[sid].edge
        if edge in route and not edge.startswith(":"):
            i = list(route).index(edge)
            return route[i + 1] if i + 1 < len(route) else None
    return None


def _leads_to(segment_map, sid: str, edge: str, depth: int = 3) -> bool:
    """``sid`` is on ``edge``, or an internal lane that leads there within ``depth`` steps."""
    seg_edge = segment_map[sid].edge
    if seg_edge == edge:
        return True
    if depth == 0 or not seg_edge.startswith(":"):
        return False
    return any(_leads_to(segment_map, s, edge, depth - 1)
               for s in segment_map.successors.get(sid, ()))  # fmt: skip


def _end_heading(seg) -> float:
    (x0, y0), (x1, y1) = seg.centerline.coords[-2], seg.centerline.coords[-1]
    return math.atan2(y1 - y0, x1 - x0)


def _start_heading(seg) -> float:
    (x0, y0), (x1, y1) = seg.centerline.coords[0], seg.centerline.coords[1]
    return math.atan2(y1 - y0, x1 - x0)


def _turn(a: float, b: float) -> float:
    return (b - a + math.pi) % (2 * math.pi) - math.pi


def routes_to_json(routes: list[Route]) -> list[dict]:
    """Routes as documented in docs/routing.md."""
    return [
        {
            "rank": r.rank,
            "cost": round(r.cost, 4),
            "distance_m": r.distance_m,
            "distance_cost": round(r.distance_cost, 4),
            "preference_cost": round(r.preference_cost, 4),
            "segments": list(r.segments),
            "nodes": list(r.nodes),
            "odd_modifications": [
                {"parameter": m.parameter, "length_m": m.length_m, "count": m.count}
                for m in r.odd_modifications
            ],
        }
        for r in routes
    ]
