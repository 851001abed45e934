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
"""

from __future__ import annotations

import itertools
import logging
import math
from collections import defaultdict
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace

import networkx as nx
from shapely.geometry import MultiPoint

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


OPPOSITE = "~opposite"
PIECES = ("#before", "#after")


def node_segment(node: str) -> str:
    """The segment id of a cost-graph node (``<id>``, ``<id>#before``, ``<id>~opposite``...)."""
    node = node.removesuffix(OPPOSITE)
    for suffix in PIECES:
        node = node.removesuffix(suffix)
    return node


class NoRoute(NoCandidates):
    """Zero candidates found: no route from start to target in the drivable area."""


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
    """The directed cost graph; node attributes ``segment``, ``s0``, ``s1`` [m]."""

    graph: nx.DiGraph
    area: DrivableArea
    pieces: dict[str, tuple[str, ...]]  # segment id → its node ids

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
    return CostGraph(g, area, {k: tuple(v) for k, v in pieces.items()})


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
        for u, v in itertools.product(pieces.get(a, ()), pieces.get(b, ())):
            du, dv = nodes[u], nodes[v]
            lo, hi = sorted(_to_frame(area, sa, sb, frame, s) for s in (du["s0"], du["s1"]))
            if min(hi, dv["s1"]) - max(lo, dv["s0"]) > 0.0:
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


def window_around(area: DrivableArea, start: Location, target: Location, margin: float = 150.0):
    """A window polygon around start, target and the obstacles, grown by ``margin`` [m]."""
    m = area.segment_map
    points = [
        m[loc.segment].centerline.interpolate(min(loc.pos, m[loc.segment].length))
        for loc in (start, target)
    ]
    points += [o.polygon.centroid for o in area.overlay.obstacles]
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


def find_routes(
    area: DrivableArea,
    start: Location,
    target: Location,
    k: int | None = None,
    distinct: bool = True,
    share: float | None = None,
    window_margin: float | None = 150.0,
) -> list[Route]:
    """The k best loopless routes from ``start`` to ``target``, by cost.

    The routes come from :func:`dcpp_sumo.ksp.shortest_simple_paths`: the same sequence as
    Yen's algorithm, for about the price of one Dijkstra.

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
    window = window_around(area, start, target, window_margin) if window_margin else None
    return search_routes(build_cost_graph(area, window), start, target, k, distinct, share)


def search_routes(
    cg: CostGraph,
    start: Location,
    target: Location,
    k: int | None = None,
    distinct: bool = True,
    share: float | None = None,
) -> list[Route]:
    """:func:`find_routes` on a cost graph built already.

    The successor moves out of the start node are re-weighted for ``start`` in place.
    """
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
        return [_route(cg, [source], start, target)]
    _start_at(cg, source, start)
    routes: list[Route] = []
    accepted: list[tuple[frozenset[str], frozenset[str]]] = []
    try:
        paths = ksp.shortest_simple_paths(
            cg.graph, source, sink, weight="weight", max_ratio=MAX_COST_RATIO
        )
        for examined, (_, path) in enumerate(paths):
            signature = _signature(cg, path)
            if not distinct or _distinct(signature, accepted, share):
                accepted.append(signature)
                routes.append(_route(cg, path, start, target))
            if len(routes) == k or examined + 1 >= MAX_EXAMINED:
                break
    except nx.NetworkXNoPath:
        pass
    if not routes:
        raise NoRoute(
            f"Zero candidates found: no route from {start.segment}:{start.pos:g} to "
            f"{target.segment}:{target.pos:g} under profile {area.profile.name}"
        )
    routes.sort(key=lambda r: r.cost)
    return [replace(r, rank=i + 1) for i, r in enumerate(routes)]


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
