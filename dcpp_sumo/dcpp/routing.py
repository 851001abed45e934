"""Phase I: the cost graph over the drivable area and the k best loopless routes.

Nodes are the usable segments of a :class:`~dcpp_sumo.dcpp.drivable.DrivableArea`; a segment the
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

The whole graph, exactly, at any distance: :func:`find_routes` always searches the whole
drivable area. What the profile makes of the map does not depend on the obstacles, so the
graph without obstacles is built once per segment map and profile and kept as long as the map
(cached like :func:`dcpp_sumo.dcpp.drivable.calculate_drivable_area`, keyed on the map, the profile
object and the drivable area's preference mappings; plain dicts, no networkx). A request's
obstacles change copies of only the few adjacency entries they touch (the blocked segments,
split into their pieces, and their neighbours); its start re-weights the start node's
successor moves (counted from the start position) in place, under the graph's lock, for the
search only. The enumeration's reverse Dijkstra from the target settles nodes only as far
as the routes need, so a DCPP request 30 m past an obstacle (a graph with obstacles) looks at
a few dozen nodes; on the graph without obstacles it is scipy's compiled Dijkstra on the same
weights (:data:`COMPLETE_AFTER`), whose distances the search takes in increasing order only
as far as it needs them. :func:`build_cost_graph` builds the same graph as a networkx
``DiGraph`` (also over a window only), for inspection and as the reference: the search's
order depends on the weights and node ids only (:mod:`dcpp_sumo.dcpp.ksp`), so both give the same
routes, equal costs included.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import threading
import weakref
from collections import defaultdict
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field, replace
from functools import cached_property
from types import MappingProxyType

import networkx as nx
from shapely.geometry import MultiPoint

from dcpp_sumo.dcpp import ksp
from dcpp_sumo.dcpp.drivable import DrivableArea, MapOverlay
from dcpp_sumo.errors import DcppError, InputError, NoCandidates

log = logging.getLogger(__name__)

MIN_PIECE = 1.0
"""Pieces of a blocked segment shorter than this [m] are dropped."""
MAX_EXAMINED = 60
"""Loopless routes examined at most while looking for k distinct ones."""
MAX_COST_RATIO = 10.0
"""Routes costing more than this times the best one are not offered."""
WINDOW_MARGIN = 150.0
"""Margin [m] of :func:`window_around` (the one window Phase I searched before it was exact)."""


OPPOSITE = "~opposite"
PIECES = ("#before", "#after")


def node_segment(node: str) -> str:
    """The segment id of a cost-graph node (``<id>``, ``<id>#before``, ``<id>~opposite``...)."""
    node = node.removesuffix(OPPOSITE)
    for suffix in PIECES:
        node = node.removesuffix(suffix)
    return node


class NoRoute(NoCandidates):
    """Zero candidates found: no route from start to target in the (whole) drivable area."""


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


def _node_at(pieces: Mapping, attrs: Mapping, loc: Location, where: str) -> str:
    nodes = pieces.get(loc.segment)
    if not nodes:
        raise InputError(f"location {loc.segment}:{loc.pos:g}: not a usable segment of {where}")
    for node in nodes:
        data = attrs[node]
        if data["s0"] - 1e-6 <= loc.pos <= data["s1"] + 1e-6:
            return node
    raise InputError(f"location {loc.segment}:{loc.pos:g}: inside the blocked part of the segment")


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
        return _node_at(self.pieces, self.graph._node, loc, "the window")


@dataclass(frozen=True, eq=False)
class _Graph:
    """A cost graph as plain dicts: what the search runs on.

    ``node[n]``: the node's attributes (``segment``, ``s0``, ``s1``, ``params``, ``pref``);
    ``data[u][v]``: the edge's (``weight``, ``d``, ``move``, ``transition``, lateral moves also
    ``frame``); ``succ[u][v]`` and ``pred[v][u]``: its weight; ``pieces[segment]``: its nodes.
    (The search's order does not depend on the order of these dicts: :mod:`dcpp_sumo.dcpp.ksp`.)

    For building routes quickly: ``segment[n]``; ``params_at[n]`` (only the nodes with O+
    parameters); ``transitions[u][v]`` (only the moves with a transition); ``special``: the
    nodes whose id is not their segment's (pieces, oncoming lanes); ``spans[n]``: ``s0`` and
    ``s1`` rounded as :attr:`Route.intervals` holds them. ``free``: the cached graph without
    obstacles (:func:`_bulk` may mirror it). ``lock``: held while a search re-weights the start
    node's moves in place (views of a cached graph share its lock: they share its inner dicts).
    ``rows``: what :func:`_route` reads of a node, as tuples, filled as routes are built
    (:func:`_row`; never for a search's start node, whose moves the search re-weights); a view
    of the cached graph with obstacles reads and fills the cached graph's (``shared_rows``) for
    the nodes it shares unchanged with it (all but ``changed``).
    """

    node: Mapping[str, dict]
    data: Mapping[str, dict[str, dict]]
    succ: Mapping[str, dict[str, float]]
    pred: Mapping[str, dict[str, float]]
    pieces: Mapping[str, tuple[str, ...]]
    segment: Mapping[str, str]
    params_at: Mapping[str, frozenset[str]]
    transitions: Mapping[str, dict[str, str]]
    special: frozenset[str]
    spans: Mapping[str, tuple[float, float]]
    free: bool = False
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    rows: dict[str, tuple] = field(default_factory=dict, repr=False)
    shared_rows: dict[str, tuple] | None = field(default=None, repr=False)
    changed: frozenset[str] = field(default=frozenset(), repr=False)

    def node_at(self, loc: Location) -> str:
        return _node_at(self.pieces, self.node, loc, "the drivable area")

    @cached_property
    def param_nodes(self) -> frozenset[str]:
        return frozenset(self.params_at)

    @cached_property
    def transition_nodes(self) -> frozenset[str]:
        return frozenset(self.transitions)

    def to_cost_graph(self, area: DrivableArea) -> CostGraph:
        """The same graph as a networkx :class:`CostGraph` (its own copies of the data)."""
        g = nx.DiGraph()
        with self.lock:
            g.add_nodes_from(self.node.items())
            g.add_edges_from((u, v, e) for u, nbrs in self.data.items() for v, e in nbrs.items())
        return CostGraph(g, area, dict(self.pieces), None)

    @staticmethod
    def of(cg: CostGraph) -> _Graph:
        """A networkx cost graph's dicts (read, not copied; the weights converted)."""
        g = cg.graph
        succ, pred = ksp.weighted(g)
        return _Graph(g._node, g._succ, succ, pred, cg.pieces, *_labels(g._node, g._succ))


def _labels(node: Mapping[str, dict], data: Mapping[str, dict[str, dict]]) -> tuple:
    """``segment``, ``params_at``, ``transitions``, ``special`` and ``spans`` of a graph."""
    transitions: dict[str, dict[str, str]] = {}
    for u, nbrs in data.items():
        moves = {v: e["transition"] for v, e in nbrs.items() if e["transition"]}
        if moves:
            transitions[u] = moves
    segment = {n: a["segment"] for n, a in node.items()}
    return (
        segment,
        {n: a["params"] for n, a in node.items() if a["params"]},
        transitions,
        frozenset(n for n, sid in segment.items() if n != sid),
        {n: _span(a) for n, a in node.items()},
    )


def _span(attrs: Mapping) -> tuple[float, float]:
    return round(attrs["s0"], 3), round(attrs["s1"], 3)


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
    for a in sorted(on_road):  # inside junctions, as in SUMO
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


def _parts(area: DrivableArea, usable: set[str]) -> tuple[dict, dict[str, list[str]], list]:
    """Nodes (with attributes), pieces and edges ``(u, v, data)`` of the graph over ``usable``."""
    profile = area.profile
    nodes: dict[str, dict] = {}
    pieces: dict[str, list[str]] = defaultdict(list)
    for node, sid, s0, s1 in _pieces(area, sorted(usable)):
        pref = area.preference[sid]
        nodes[node] = {"segment": sid, "s0": s0, "s1": s1, "params": area.params[sid], "pref": pref}
        pieces[sid].append(node)
    lateral = list(_lateral_pairs(area, usable))
    if profile.allows("opposite_lane"):
        lateral += _opposite_nodes(nodes, area, usable, pieces)
    edges = list(_successor_edges(area, usable, nodes, pieces))
    edges += _lateral_edges(area, lateral, nodes, pieces)
    return nodes, pieces, edges


def build_cost_graph(area: DrivableArea, window=None) -> CostGraph:
    """The Phase I graph over D as a networkx graph, restricted to the segments meeting
    ``window`` (a shapely geometry; None: the whole drivable area). The same graph as the one
    :func:`find_routes` searches (from its cache), nodes and edges in the same order."""
    m = area.segment_map
    ids = [s.id for s in m.query(window)] if window is not None else list(m.segments)
    usable = {sid for sid in ids if area.usable(sid)}
    nodes, pieces, edges = _parts(area, usable)
    g = nx.DiGraph()
    g.add_nodes_from(nodes.items())
    g.add_edges_from(edges)
    inside = frozenset(usable) if window is not None else None
    return CostGraph(g, area, {k: tuple(v) for k, v in pieces.items()}, inside)


def _successor_edges(area: DrivableArea, usable: set[str], nodes: dict, pieces: dict) -> Iterator:
    """(u, v, data) for the moves along SUMO connections, end of one node to start of next."""
    m, w1, w2 = area.segment_map, area.profile.w1, area.profile.w2
    for sid in sorted(usable):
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


def _points(area: DrivableArea, start: Location, target: Location):
    m = area.segment_map
    return [
        m[loc.segment].centerline.interpolate(min(loc.pos, m[loc.segment].length))
        for loc in (start, target)
    ]


# --- the cached graph and what a request changes in it ------------------------------------

_NO_OBSTACLES = MapOverlay((), MappingProxyType({}))

_BASES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""SegmentMap → id(profile) → (profile, params, preference, the graph without obstacles)."""


def _graph_of(nodes: dict, pieces: Mapping, edges: list) -> _Graph:
    """A :class:`_Graph` of nodes and edges; an edge given twice merges its data into the
    first, as networkx's ``add_edges_from`` does."""
    data: dict[str, dict] = {n: {} for n in nodes}
    for u, v, e in edges:
        old = data[u].get(v)
        if old is None:
            data[u][v] = e
        else:
            old.update(e)
    succ = {u: {v: e["weight"] for v, e in nbrs.items()} for u, nbrs in data.items()}
    pred: dict[str, dict[str, float]] = {n: {} for n in nodes}
    for u, nbrs in succ.items():
        for v, w in nbrs.items():
            pred[v][u] = w
    pieces = {k: tuple(v) for k, v in pieces.items()}
    return _Graph(nodes, data, succ, pred, pieces, *_labels(nodes, data))


def _free_graph(area: DrivableArea) -> _Graph:
    """The graph of the whole drivable area without obstacles, cached per map and profile."""
    m, profile = area.segment_map, area.profile
    per_map = _BASES.setdefault(m, {})
    cached = per_map.get(id(profile))
    if (
        cached is None
        or cached[0] is not profile
        or cached[1] is not area.params
        or cached[2] is not area.preference
    ):
        free = replace(area, overlay=_NO_OBSTACLES)
        usable = {sid for sid in m.segments if area.usable(sid)}
        graph = replace(_graph_of(*_parts(free, usable)), free=True)
        cached = (profile, area.params, area.preference, graph)
        per_map[id(profile)] = cached
    return cached[3]


def prepare(area: DrivableArea) -> None:
    """Build what the map and the profile make of Phase I (the graph every request of that map
    and profile then reads, and what a first search fills lazily): the co-simulation calls it
    before the clock starts, as an automated vehicle loads its map before it drives, so no
    assistance request pays for it. One search between two lanes far apart warms the rest."""
    graph = _free_graph(area)
    lanes = sorted(
        (s for s in area.segment_map if s.kind == "lane" and s.id in graph.node and s.length > 2.0),
        key=lambda s: (s.centerline.coords[0][0], s.id),
    )
    if len(lanes) < 2:
        return
    with contextlib.suppress(DcppError):  # a map without a way across: nothing more to warm
        find_routes(area, Location(lanes[0].id, 1.0), Location(lanes[-1].id, 1.0))


def _drivable_graph(area: DrivableArea) -> _Graph:
    """The whole graph of ``area``: the cached free graph with the blocked segments split.

    The blocked segments and every segment a move may join them to (successors, predecessors,
    neighbours, opposite and host lanes, areas along them) are built as a small graph; its
    moves to and from the pieces replace those of the blocked segments' nodes (and of their
    ``~opposite`` nodes, which a blocked lane has none of). Only the adjacency entries that
    change are copied.
    """
    base = _free_graph(area)
    m = area.segment_map
    blocked = sorted(sid for sid in area.overlay.blocked if area.usable(sid))
    if not blocked:
        return base
    beside = _beside(m)
    near = set(blocked)
    for sid in blocked:
        near.update(m.successors.get(sid, ()), m.predecessors.get(sid, ()), beside.get(sid, ()))
    nodes, pieces, edges = _parts(area, {sid for sid in near if area.usable(sid)})
    new = [n for sid in blocked for n in pieces.get(sid, ())]
    fresh = set(new)
    gone = {n for sid in blocked for n in (sid, sid + OPPOSITE) if n in base.node}
    node, data, succ, pred = dict(base.node), dict(base.data), dict(base.succ), dict(base.pred)
    segment, params_at, spans = dict(base.segment), dict(base.params_at), dict(base.spans)
    transitions = dict(base.transitions)
    outs, ins = set(), set()  # surviving nodes that lose moves to / from a removed one
    for r in gone:
        ins.update(base.succ[r])
        outs.update(base.pred[r])
        del node[r], data[r], succ[r], pred[r], segment[r], spans[r]
        params_at.pop(r, None)
        transitions.pop(r, None)
    outs -= gone
    ins -= gone
    for u in outs:
        data[u] = {v: e for v, e in base.data[u].items() if v not in gone}
        succ[u] = {v: w for v, w in base.succ[u].items() if v not in gone}
        if u in transitions:
            transitions[u] = {v: t for v, t in transitions[u].items() if v not in gone}
    for v in ins:
        pred[v] = {u: w for u, w in base.pred[v].items() if u not in gone}
    for n in new:
        node[n], data[n], succ[n], pred[n] = nodes[n], {}, {}, {}
        segment[n], spans[n] = nodes[n]["segment"], _span(nodes[n])
        if nodes[n]["params"]:
            params_at[n] = nodes[n]["params"]
    copied = outs | fresh
    added: dict[str, list[str]] = defaultdict(list)
    for u, v, e in edges:
        if u not in fresh and v not in fresh:
            continue  # a move between two unchanged nodes: the cached graph has it
        if u not in copied:
            data[u], succ[u] = dict(data[u]), dict(succ[u])
            copied.add(u)
        old = data[u].get(v)
        if old is None:
            data[u][v] = e
        else:
            old.update(e)
        succ[u][v] = data[u][v]["weight"]
        added[v].append(u)
    for v, us in added.items():
        for u in us:
            moves = dict(transitions.get(u, {}))
            moves.pop(v, None)
            if data[u][v]["transition"]:
                moves[v] = data[u][v]["transition"]
            transitions[u] = moves
    for v, us in added.items():
        if v not in fresh and v not in ins:
            pred[v] = dict(pred[v])
        for u in us:
            pred[v][u] = succ[u][v]
    all_pieces = dict(base.pieces)
    for sid in blocked:
        all_pieces.pop(sid + OPPOSITE, None)
        if pieces.get(sid):
            all_pieces[sid] = tuple(pieces[sid])
        else:
            all_pieces.pop(sid, None)
    transitions = {u: moves for u, moves in transitions.items() if moves}
    special = (base.special - gone) | {n for n in new if n != segment[n]}
    return _Graph(node, data, succ, pred, all_pieces, segment, params_at, transitions, special,
                  spans, False, base.lock, shared_rows=base.rows,
                  changed=frozenset(copied))  # fmt: skip


@contextmanager
def _started(g: _Graph, source: str, start: Location, area: DrivableArea) -> Iterator[dict]:
    """``g`` with the successor moves out of ``source`` counted from ``start``, in place and
    under ``g.lock``; restored on leaving. Gives the weights it replaced, ``pred`` keys."""
    profile, attrs, out = area.profile, g.node[source], g.data[source]
    d = attrs["s1"] - start.pos
    weight = profile.w1 * d + profile.w2 / attrs["pref"]
    with g.lock:
        moves = [v for v, e in out.items() if e["move"] == "successor"]
        saved = [(v, out[v], g.succ[source][v], g.pred[v][source]) for v in moves]
        try:
            for v in moves:
                out[v] = {**out[v], "d": d, "weight": weight}
                g.succ[source][v] = g.pred[v][source] = weight
            yield {(v, source): wp for v, _, _, wp in saved}
        finally:
            for v, e, ws, wp in saved:
                out[v], g.succ[source][v], g.pred[v][source] = e, ws, wp


COMPLETE_AFTER = 0
"""Nodes the reverse Dijkstra settles in Python (at most; a fifth of a smaller graph's) before
the one of a cached graph is finished compiled. None: a compiled run over a whole city costs
about as much as settling a hundred nodes in Python, and the search converts only the
distances it looks at, so even a near request gains nothing from settling in Python first."""

_BULKS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class _Bulk:
    """A cached graph's reverse adjacency as a compressed sparse matrix, for scipy's compiled
    Dijkstra: the same weights, so the same distances (:func:`dcpp_sumo.dcpp.ksp.LazyDijkstra`)."""

    def __init__(self, g: _Graph, replaced: Mapping[tuple[str, str], float]) -> None:
        import numpy as np
        from scipy.sparse import csr_matrix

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

    def distances(self, origin: str, moves: list[tuple[tuple[str, str], float]]) -> _Sorted:
        """Every node's distance to ``origin``, with ``moves`` re-weighted (in place in the
        matrix for the search: the caller holds the graph's lock)."""
        from scipy.sparse.csgraph import dijkstra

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
        return _Sorted(self, dist)


class _Sorted:
    """A compiled Dijkstra's distances, handed over in increasing distance
    (:class:`dcpp_sumo.dcpp.ksp.Completion`): a search converts only the nodes it looks at."""

    def __init__(self, bulk: _Bulk, dist) -> None:
        order = dist.argsort()  # ties in any order: they are taken together
        ordered = dist[order]
        self._reach = int(ordered.searchsorted(math.inf))  # the reachable nodes
        self._names, self._order, self._ordered = bulk.names, order, ordered
        self._dist, self._index = dist, bulk.index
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


def _bulk(g: _Graph, replaced: Mapping[tuple[str, str], float]) -> _Bulk:
    found = _BULKS.get(g)
    if found is None:
        found = _BULKS[g] = _Bulk(g, replaced)
    return found


def _start_at(cg: CostGraph, source: str, start: Location) -> None:
    """Let the successor moves out of the start node count only the distance from ``start``
    (on a networkx cost graph, in place)."""
    profile, node = cg.area.profile, cg.graph._node[source]
    for data in cg.graph.succ[source].values():
        if data["move"] == "successor":
            data["d"] = node["s1"] - start.pos
            data["weight"] = profile.w1 * data["d"] + profile.w2 / node["pref"]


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


# --- routes -----------------------------------------------------------------------------------


def _row(g: _Graph, u: str, w1: float) -> tuple:
    """What :func:`_route` reads of node u: its moves ``v → (d, weight - w1 d, successor?,
    transition, frame)``, its attributes, ``s0``, its rounded span and its length [m]."""
    attrs = g.node[u]
    moves = {
        v: (e["d"], e["weight"] - w1 * e["d"], e["move"] == "successor", e["transition"],
            e.get("frame"))
        for v, e in g.data[u].items()
    }  # fmt: skip
    return moves, attrs, attrs["s0"], g.spans[u], max(attrs["s1"] - attrs["s0"], 0.0)


def _cached_row(g: _Graph, v: str, w1: float) -> tuple:
    """:func:`_row` of v, kept in ``g.rows`` (or the cached graph's, v unchanged there)."""
    rows = g.shared_rows
    if rows is None or v in g.changed:
        rows = g.rows
    row = rows.get(v)
    if row is None:
        row = rows[v] = _row(g, v, w1)
    return row


def _route(g: _Graph, area: DrivableArea, nodes: list[str], start: Location, target: Location):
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
        ends = sorted(_to_frame(area, sv, su, _BACK[frame], s) for s in (dv["s0"], dv["s1"]))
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
        entry = _to_frame(area, su, sv, frame, leave)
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


def _signature(g: _Graph, nodes: list[str]) -> tuple[frozenset[str], frozenset[str]]:
    """Segments and O+ parameters of a path: what an operator tells options apart by."""
    if not g.special or g.special.isdisjoint(nodes):
        segments = frozenset(nodes)
    else:
        segments = frozenset(map(g.segment.__getitem__, nodes))
    return segments, _parameters(g, nodes)


def _parameters(g: _Graph, nodes: list[str]) -> frozenset[str]:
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
    g: _Graph,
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
    """A Phase I search: the routes and the cost graph they come from.

    ``graph``: the whole drivable area's cost graph as the search saw it (the start node's
    successor moves counted from the start), as a networkx :class:`CostGraph` built when first
    asked for.
    """

    routes: tuple[Route, ...]
    searched: _Graph = field(repr=False)
    area: DrivableArea = field(repr=False)
    start: Location | None = field(default=None, repr=False)

    @cached_property
    def graph(self) -> CostGraph:
        cg = self.searched.to_cost_graph(self.area)
        source = cg.node_at(self.start)
        if len(self.routes[0].nodes) > 1:
            _start_at(cg, source, self.start)
        return cg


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
    g = _drivable_graph(area)
    routes = _search(g, area, start, target, k, distinct, share, max_ratio)
    return RouteSearch(tuple(_result(routes, area, start, target)), g, area, start)


def search_routes(
    cg: CostGraph,
    start: Location,
    target: Location,
    k: int | None = None,
    distinct: bool = True,
    share: float | None = None,
) -> list[Route]:
    """:func:`find_routes` on a networkx cost graph built already (its routes, whatever the
    window). The successor moves out of the start node are re-weighted for ``start`` in place.
    """
    source, sink = cg.node_at(start), cg.node_at(target)
    if source != sink:
        _start_at(cg, source, start)
    routes = _search(_Graph.of(cg), cg.area, start, target, k, distinct, share, at_start=False)
    return _result(routes, cg.area, start, target)


def _result(routes: list[Route], area: DrivableArea, start: Location, target: Location):
    if not routes:
        raise NoRoute(
            f"Zero candidates found: no route from {start.segment}:{start.pos:g} to "
            f"{target.segment}:{target.pos:g} under profile {area.profile.name}"
        )
    return routes


def _search(
    g: _Graph,
    area: DrivableArea,
    start: Location,
    target: Location,
    k: int | None,
    distinct: bool,
    share: float | None,
    max_ratio: float = MAX_COST_RATIO,
    at_start: bool = True,
) -> list[Route]:
    """The routes on ``g`` (``at_start``: the start node's moves re-weighted meanwhile)."""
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
    with _started(g, source, start, area) if at_start else nullcontext({}) as replaced:
        complete = None
        if g.free:  # a cached graph: far searches finish the reverse Dijkstra compiled

            def complete() -> dict[str, float]:
                moves = [((v, source), g.pred[v][source]) for v in g.succ[source]]
                return _bulk(g, replaced).distances(sink, moves)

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
