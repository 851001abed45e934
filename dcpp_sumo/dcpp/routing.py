"""Phase I: the k best loopless routes over the cost graph of the drivable area.

The cost graph and the paper's edge cost are :mod:`dcpp_sumo.dcpp.cost_graph`'s; a route's
cost is the sum over its edges plus ``w1`` times the distance into the target node, the
distances out of the start node counted from the start position.

The whole graph, exactly, at any distance: :func:`find_routes` always searches the whole
drivable area. Its graph comes from :mod:`dcpp_sumo.dcpp.graph_cache` (the graph without
obstacles built once per map and profile, a request's obstacles applied to copies of the few
entries they touch); the start re-weights the start node's successor moves in place, under the
graph's lock, for the search only. The enumeration's reverse Dijkstra from the target
(:mod:`dcpp_sumo.dcpp.ksp`) settles nodes only as far as the routes need, so a DCPP request
30 m past an obstacle (a graph with obstacles) looks at a few dozen nodes; on the graph without
obstacles it is scipy's compiled Dijkstra on the same weights (:data:`COMPLETE_AFTER`), whose
distances the search takes in increasing order only as far as it needs them. The search's
order depends on the weights and node ids only (:mod:`dcpp_sumo.dcpp.ksp`).
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import networkx as nx

from dcpp_sumo.dcpp import graph_cache, ksp
from dcpp_sumo.dcpp.cost_graph import OPPOSITE, CostGraph, Location, started, to_frame
from dcpp_sumo.dcpp.drivable import DrivableArea
from dcpp_sumo.errors import DcppError, InputError, NoCandidates

log = logging.getLogger(__name__)

MAX_EXAMINED = 60
"""Loopless routes examined at most while looking for k distinct ones."""
MAX_COST_RATIO = 10.0
"""Routes costing more than this times the best one are not offered."""


class NoRoute(NoCandidates):
    """Zero candidates found: no route from start to target in the (whole) drivable area."""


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


def prepare(area: DrivableArea) -> None:
    """Build what the map and the profile make of Phase I (the graph every request of that map
    and profile then reads, and what a first search fills lazily): the co-simulation calls it
    before the clock starts, as an automated vehicle loads its map before it drives, so no
    assistance request pays for it. One search between two lanes far apart warms the rest."""
    graph = graph_cache.free_graph(area)
    lanes = sorted(
        (s for s in area.segment_map if s.kind == "lane" and s.id in graph.node and s.length > 2.0),
        key=lambda s: (s.centerline.coords[0][0], s.id),
    )
    if len(lanes) < 2:
        return
    with contextlib.suppress(DcppError):  # a map without a way across: nothing more to warm
        find_routes(area, Location(lanes[0].id, 1.0), Location(lanes[-1].id, 1.0))


COMPLETE_AFTER = 0
"""Nodes the reverse Dijkstra settles in Python (at most; a fifth of a smaller graph's) before
the one of a cached graph is finished compiled. None: a compiled run over a whole city costs
about as much as settling a hundred nodes in Python, and the search converts only the
distances it looks at, so even a near request gains nothing from settling in Python first."""

# --- routes -----------------------------------------------------------------------------------


def _row(g: CostGraph, u: str, w1: float) -> tuple:
    """What :func:`_route` reads of node u: its moves ``v → (d, weight - w1 d, successor?,
    transition, frame)``, its attributes, ``s0``, its rounded span and its length [m]."""
    attrs = g.node[u]
    moves = {
        v: (e["d"], e["weight"] - w1 * e["d"], e["move"] == "successor", e["transition"],
            e.get("frame"))
        for v, e in g.data[u].items()
    }  # fmt: skip
    return moves, attrs, attrs["s0"], g.spans[u], max(attrs["s1"] - attrs["s0"], 0.0)


def _cached_row(g: CostGraph, v: str, w1: float) -> tuple:
    """:func:`_row` of v, kept in ``g.rows`` (or the cached graph's, v unchanged there)."""
    rows = g.shared_rows
    if rows is None or v in g.changed:
        rows = g.rows
    row = rows.get(v)
    if row is None:
        row = rows[v] = _row(g, v, w1)
    return row


def _route(g: CostGraph, area: DrivableArea, nodes: list[str], start: Location, target: Location):
    """The Route along ``nodes``: costs from the edge data, metres and ODD modifications.

    One pass over the moves: where each node is entered and left [m along its segment]. A
    successor move leaves a node at its end and enters the next at its start. A sideways move
    happens where both nodes lie side by side: as early as possible into a node that is at
    least as preferred (back to the lane after a bypass, or a plain lane change), as late as
    possible into a less preferred one (stay in the lane until the obstacle), so the O+
    metres are the ones the bypass needs.
    """
    w1, rows = area.profile.w1, g.rows
    rounded: list[tuple[float, float]] = []  # the intervals, to mm
    on: list[float] = []  # metres driven on each node
    used: dict[str, list[float]] = {}
    d_sum = pref_sum = 0.0
    entry, whole = start.pos, False  # whole: entered at its start by a successor move
    u = nodes[0]
    moves, du, _, span, length = _row(g, u, w1)  # the start's moves: as re-weighted now
    for v in itertools.islice(nodes, 1, None):
        d, pref, successor, transition, frame = moves[v]
        row = rows.get(v)
        if row is None:
            row = _cached_row(g, v, w1)
        d_sum += d
        pref_sum += pref
        if transition:
            used.setdefault(transition, [0.0, 0])[1] += 1
        if successor:
            if whole:
                rounded.append(span)
                on.append(length)
            else:
                rounded.append((round(entry, 3), span[1]))
                on.append(max(du["s1"] - entry, 0.0))
            moves, du, entry, span, length = row
            whole, u = True, v
            continue
        dv = row[1]
        su, sv = du["segment"], dv["segment"]
        ends = sorted(to_frame(area, sv, su, _BACK[frame], s) for s in (dv["s0"], dv["s1"]))
        lo, hi = max(ends[0], du["s0"]), min(ends[1], du["s1"])
        early = dv["pref"] >= du["pref"]
        if not u.endswith(OPPOSITE):
            leave = max(lo, min(entry, hi)) if early else hi
            leave = max(leave, entry) if entry <= hi else hi
            on.append(max(leave - entry, 0.0))
        else:
            leave = min(hi, max(entry, lo)) if early else lo
            leave = min(leave, entry) if entry >= lo else lo
            on.append(abs(leave - entry))
        rounded.append((round(entry, 3), round(leave, 3)))
        entry = to_frame(area, su, sv, frame, leave)
        moves, du, _, span, length = row
        whole, u = False, v
    if len(nodes) == 1:
        entry = start.pos
    leave = max(target.pos, entry)
    rounded.append((round(entry, 3), round(leave, 3)))
    on.append(abs(leave - entry) if u.endswith(OPPOSITE) else max(leave - entry, 0.0))
    if g.params_at:
        params_at = g.params_at
        for node, metres in zip(nodes, on, strict=True):
            for param in params_at.get(node, ()):
                used.setdefault(param, [0.0, 0])[0] += metres
    dist_cost = w1 * (d_sum + on[-1])
    mods = tuple(OddModification(p, round(v[0], 2), int(v[1])) for p, v in sorted(used.items()))
    if not g.special or g.special.isdisjoint(nodes):
        segments = tuple(nodes)  # every node is its segment (and a path visits it once)
    else:
        segments = tuple(dict.fromkeys(map(g.segment.__getitem__, nodes)))
    return Route(
        tuple(nodes),
        segments,
        dist_cost + pref_sum,
        dist_cost,
        pref_sum,
        round(sum(on), 2),
        mods,
        tuple(rounded),
    )


def _signature(g: CostGraph, nodes: list[str]) -> tuple[frozenset[str], frozenset[str]]:
    """Segments and O+ parameters of a path: what an operator tells options apart by."""
    if not g.special or g.special.isdisjoint(nodes):
        segments = frozenset(nodes)
    else:
        segments = frozenset(map(g.segment.__getitem__, nodes))
    return segments, _parameters(g, nodes)


def _parameters(g: CostGraph, nodes: list[str]) -> frozenset[str]:
    """The O+ parameters of a path: on its nodes, and the transitions of its moves."""
    params: set[str] = set()
    if g.params_at:
        hits = g.param_nodes.intersection(nodes)
        if hits:
            params_at = g.params_at
            params = params.union(*[params_at[n] for n in hits])
    if g.transitions:
        hits = g.transition_nodes.intersection(nodes)
        if hits:
            following, transitions = dict(itertools.pairwise(nodes)), g.transitions
            for u in hits:
                t = transitions[u].get(following.get(u))
                if t:
                    params.add(t)
    return frozenset(params)


_BACK = {"same": "same", "reverse": "reverse", "to_host": "from_host", "from_host": "to_host"}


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


def _distinct_path(
    g: CostGraph,
    nodes: list[str],
    accepted: list[tuple[frozenset[str], frozenset[str]]],
    share: float,
) -> tuple[frozenset[str], frozenset[str]] | None:
    """The path's signature when it is distinct from every accepted one (:func:`_distinct`),
    else None; a path whose nodes are all their segments' is compared without building its
    set of segments first (a loopless path has as many as it has nodes)."""
    if not accepted or (g.special and not g.special.isdisjoint(nodes)):
        signature = _signature(g, nodes)
        return signature if _distinct(signature, accepted, share) else None
    params, count = _parameters(g, nodes), len(nodes)
    for other_segments, other_params in accepted:
        if params == other_params:
            common = len(other_segments.intersection(nodes)) / max(
                min(count, len(other_segments)), 1
            )
            if common > share:
                return None
    return frozenset(nodes), params


@dataclass(frozen=True, eq=False)
class RouteSearch:
    """A Phase I search: the routes and the cost graph they come from (``graph``: the whole
    drivable area's, its obstacles included; the start node's moves as without a start)."""

    routes: tuple[Route, ...]
    graph: CostGraph = field(repr=False)


def find_routes(
    area: DrivableArea,
    start: Location,
    target: Location,
    k: int | None = None,
    distinct: bool = True,
    share: float | None = None,
    max_ratio: float = MAX_COST_RATIO,
) -> list[Route]:
    """The k best loopless routes from ``start`` to ``target``, by cost, none costing more
    than ``max_ratio`` times the best.

    The routes come from :func:`dcpp_sumo.dcpp.ksp.shortest_simple_paths`: the same sequence as
    Yen's algorithm, for about the price of one Dijkstra. They are the whole drivable area's
    best, at any distance: the search runs on the whole graph (module docstring).

    Cached across calls, keyed on the segment map (weakly), the profile object and the
    drivable area's ``params``/``preference`` mappings: the cost graph without obstacles, what
    routes are read from of its nodes (filled as routes are built), and (built on its first
    search) its mirror as a sparse matrix for scipy's Dijkstra.
    Everything that depends on the request (the overlay's blocked segments, the start
    position, the search and its trees, heaps and detours) is computed per call.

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
    search = route_search(area, start, target, k, distinct, share, max_ratio)
    return list(search.routes)


def route_search(
    area: DrivableArea,
    start: Location,
    target: Location,
    k: int | None = None,
    distinct: bool = True,
    share: float | None = None,
    max_ratio: float = MAX_COST_RATIO,
) -> RouteSearch:
    """:func:`find_routes` with the cost graph the routes come from."""
    g = graph_cache.drivable_graph(area)
    routes = _search(g, area, start, target, k, distinct, share, max_ratio)
    return RouteSearch(tuple(_result(routes, area, start, target)), g)


def _result(routes: list[Route], area: DrivableArea, start: Location, target: Location):
    if not routes:
        raise NoRoute(
            f"Zero candidates found: no route from {start.segment}:{start.pos:g} to "
            f"{target.segment}:{target.pos:g} under profile {area.profile.name}"
        )
    return routes


def _search(
    g: CostGraph,
    area: DrivableArea,
    start: Location,
    target: Location,
    k: int | None,
    distinct: bool,
    share: float | None,
    max_ratio: float = MAX_COST_RATIO,
) -> list[Route]:
    """The routes on ``g`` (the start node's moves re-weighted meanwhile)."""
    k = area.profile.k if k is None else k
    share = area.profile.distinct_share if share is None else share
    if k < 1:
        raise InputError(f"k: must be >= 1, got {k}")
    source, sink = g.node_at(start), g.node_at(target)
    if source == sink:
        if target.pos < start.pos:
            raise NoRoute(
                f"Zero candidates found: target {target.segment}:{target.pos:g} "
                "lies behind the start"
            )
        return [_route(g, area, [source], start, target)]
    routes: list[Route] = []
    accepted: list[tuple[frozenset[str], frozenset[str]]] = []
    with started(g, source, start, area) as replaced:
        complete = None
        if g.free:  # a cached graph: far searches finish the reverse Dijkstra compiled

            def complete() -> dict[str, float]:
                moves = [((v, source), g.pred[v][source]) for v in g.succ[source]]
                return graph_cache.compiled(g, replaced).distances(sink, moves)

        paths = ksp.shortest_simple_paths(
            ksp.Weighted(g.succ, g.pred),
            source,
            sink,
            max_ratio=max_ratio,
            complete=complete,
            complete_after=min(COMPLETE_AFTER, len(g.node) // 5),
        )
        try:
            for examined, (_, path) in enumerate(paths):
                signature = _distinct_path(g, path, accepted, share) if distinct else ()
                if signature is not None:
                    accepted.append(signature)
                    routes.append(_route(g, area, path, start, target))
                if len(routes) == k or examined + 1 >= MAX_EXAMINED:
                    break
        except nx.NetworkXNoPath:
            pass
        finally:
            paths.close()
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
