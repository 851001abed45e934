"""Phase I's cost graph over a drivable area: nodes, moves and the paper's edge cost.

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
the target node; distances out of the start node count from the start position
(:func:`started`).

One form: :class:`CostGraph`, plain dicts (adjacency both ways, edge data, node labels). The
graph of the whole area without obstacles is built once per map and profile
(:mod:`dcpp_sumo.dcpp.graph_cache`); :func:`with_obstacles` derives a request's graph from it by
copying only the adjacency entries its blocked segments change.
"""

from __future__ import annotations

import itertools
import threading
from collections import defaultdict
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cached_property

from dcpp_sumo.dcpp.drivable import DrivableArea
from dcpp_sumo.errors import InputError

MIN_PIECE = 1.0
"""Pieces of a blocked segment shorter than this [m] are dropped."""
OPPOSITE = "~opposite"
"""Node-id suffix of an oncoming lane driven against its direction."""
PIECES = ("#before", "#after")
"""Node-id suffixes of the two pieces of a blocked segment."""


def node_segment(node: str) -> str:
    """The segment id of a cost-graph node (``<id>``, ``<id>#before``, ``<id>~opposite``...)."""
    node = node.removesuffix(OPPOSITE)
    for suffix in PIECES:
        node = node.removesuffix(suffix)
    return node


@dataclass(frozen=True)
class Location:
    """A position ``pos`` [m] along segment ``segment``."""

    segment: str
    pos: float


@dataclass(frozen=True, eq=False)
class CostGraph:
    """The directed cost graph as plain dicts: what the search runs on.

    ``node[n]``: the node's attributes (``segment``, ``s0``, ``s1`` [m], ``params``, ``pref``);
    ``data[u][v]``: the edge's (``weight``, ``d`` [m], ``move``, ``transition``, lateral moves
    also ``frame``); ``succ[u][v]`` and ``pred[v][u]``: its weight; ``pieces[segment]``: its
    nodes. (The search's order does not depend on the order of these dicts:
    :mod:`dcpp_sumo.dcpp.ksp`.)

    For building routes quickly: ``segment[n]``; ``params_at[n]`` (only the nodes with O+
    parameters); ``transitions[u][v]`` (only the moves with a transition); ``special``: the
    nodes whose id is not their segment's (pieces, oncoming lanes); ``spans[n]``: ``s0`` and
    ``s1`` rounded to mm. ``free``: the whole area's graph without obstacles. ``built``: the
    segments whose nodes and moves were built for this graph (the rest is shared with the
    graph without obstacles). ``lock``: held while a search re-weights the start node's moves
    in place (:func:`started`; a graph with obstacles shares its free graph's lock: they share
    inner dicts). ``rows``: what routes are read from of a node, filled as routes are built
    (:mod:`dcpp_sumo.dcpp.routing`); a graph with obstacles reads and fills its free graph's
    (``shared_rows``) for the nodes it shares unchanged with it (all but ``changed``).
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
    built: frozenset[str] = frozenset()
    lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    rows: dict[str, tuple] = field(default_factory=dict, repr=False)
    shared_rows: dict[str, tuple] | None = field(default=None, repr=False)
    changed: frozenset[str] = field(default=frozenset(), repr=False)

    def __len__(self) -> int:
        """The number of nodes."""
        return len(self.node)

    def node_at(self, loc: Location) -> str:
        """The node containing ``loc``; InputError when not in the drivable area."""
        nodes = self.pieces.get(loc.segment)
        if not nodes:
            raise InputError(
                f"location {loc.segment}:{loc.pos:g}: not a usable segment of the drivable area"
            )
        for node in nodes:
            data = self.node[node]
            if data["s0"] - 1e-6 <= loc.pos <= data["s1"] + 1e-6:
                return node
        raise InputError(
            f"location {loc.segment}:{loc.pos:g}: inside the blocked part of the segment"
        )

    def edges(self) -> Iterator[tuple[str, str, dict]]:
        """Every move as ``(u, v, data)``."""
        for u, nbrs in self.data.items():
            for v, e in nbrs.items():
                yield u, v, e

    @cached_property
    def param_nodes(self) -> frozenset[str]:
        return frozenset(self.params_at)

    @cached_property
    def transition_nodes(self) -> frozenset[str]:
        return frozenset(self.transitions)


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


def to_frame(area: DrivableArea, a: str, b: str, frame: str, s: float) -> float:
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
                lo, hi = sorted(to_frame(area, sa, sb, frame, s) for s in (du["s0"], du["s1"]))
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


def build(area: DrivableArea, usable: set[str], free: bool = False) -> CostGraph:
    """The cost graph over the segments ``usable`` of ``area`` (``free``: ``area`` has no
    obstacles and ``usable`` is all its usable segments)."""
    nodes, pieces, edges = _parts(area, usable)
    data: dict[str, dict] = {n: {} for n in nodes}
    for u, v, e in edges:  # an edge given twice merges its data into the first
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
    fixed = {k: tuple(v) for k, v in pieces.items()}
    return CostGraph(nodes, data, succ, pred, fixed, *_labels(nodes, data), free=free,
                     built=frozenset(usable))  # fmt: skip


def with_obstacles(
    base: CostGraph, area: DrivableArea, beside: Mapping[str, tuple[str, ...]]
) -> CostGraph:
    """The whole graph of ``area``: ``base`` (its graph without obstacles) with the blocked
    segments split (``beside``: segment → the segments a sideways move joins it to).

    The blocked segments and every segment a move may join them to (successors, predecessors,
    neighbours, opposite and host lanes, areas along them) are built as a small graph; its
    moves to and from the pieces replace those of the blocked segments' nodes (and of their
    ``~opposite`` nodes, which a blocked lane has none of). Only the adjacency entries that
    change are copied.
    """
    m = area.segment_map
    blocked = sorted(sid for sid in area.overlay.blocked if area.usable(sid))
    if not blocked:
        return base
    near = set(blocked)
    for sid in blocked:
        near.update(m.successors.get(sid, ()), m.predecessors.get(sid, ()), beside.get(sid, ()))
    rebuilt = {sid for sid in near if area.usable(sid)}
    nodes, pieces, edges = _parts(area, rebuilt)
    new = [n for sid in blocked for n in pieces.get(sid, ())]
    fresh = set(new)
    gone = {n for sid in blocked for n in (sid, sid + OPPOSITE) if n in base.node}
    g = _Copy.of(base)
    outs, ins = g.remove(base, gone)
    g.add_nodes(new, nodes)
    copied = g.add_moves(edges, fresh, outs | fresh, ins)
    transitions = {u: moves for u, moves in g.transitions.items() if moves}
    special = (base.special - gone) | {n for n in new if n != g.segment[n]}
    return CostGraph(g.node, g.data, g.succ, g.pred, _pieces_after(base, blocked, pieces),
                     g.segment, g.params_at, transitions, special, g.spans, False,
                     frozenset(rebuilt), base.lock, shared_rows=base.rows,
                     changed=frozenset(copied))  # fmt: skip


@dataclass
class _Copy:
    """The per-node tables of a graph being changed: shallow copies of the cached graph's,
    an entry copied again only where it changes."""

    node: dict
    data: dict
    succ: dict
    pred: dict
    segment: dict
    params_at: dict
    spans: dict
    transitions: dict

    @classmethod
    def of(cls, base: CostGraph) -> _Copy:
        return cls(dict(base.node), dict(base.data), dict(base.succ), dict(base.pred),
                   dict(base.segment), dict(base.params_at), dict(base.spans),
                   dict(base.transitions))  # fmt: skip

    def remove(self, base: CostGraph, gone: set[str]) -> tuple[set[str], set[str]]:
        """Drop the nodes ``gone`` and the moves to and from them; return the surviving nodes
        that lost moves to one (outs) and from one (ins)."""
        outs, ins = set(), set()
        for r in gone:
            ins.update(base.succ[r])
            outs.update(base.pred[r])
            del self.node[r], self.data[r], self.succ[r], self.pred[r]
            del self.segment[r], self.spans[r]
            self.params_at.pop(r, None)
            self.transitions.pop(r, None)
        outs -= gone
        ins -= gone
        transitions = self.transitions
        for u in outs:
            self.data[u] = {v: e for v, e in base.data[u].items() if v not in gone}
            self.succ[u] = {v: w for v, w in base.succ[u].items() if v not in gone}
            if u in transitions:
                transitions[u] = {v: t for v, t in transitions[u].items() if v not in gone}
        for v in ins:
            self.pred[v] = {u: w for u, w in base.pred[v].items() if u not in gone}
        return outs, ins

    def add_nodes(self, new: list[str], nodes: Mapping[str, dict]) -> None:
        """Add the pieces ``new`` (their attributes in ``nodes``), without moves yet."""
        for n in new:
            self.node[n], self.data[n], self.succ[n], self.pred[n] = nodes[n], {}, {}, {}
            self.segment[n], self.spans[n] = nodes[n]["segment"], _span(nodes[n])
            if nodes[n]["params"]:
                self.params_at[n] = nodes[n]["params"]

    def add_moves(self, edges, fresh: set[str], copied: set[str], ins: set[str]) -> set[str]:
        """Add the moves of ``edges`` that touch a piece (``fresh``); return every node whose
        moves were copied (``copied`` grows)."""
        data, succ, pred, transitions = self.data, self.succ, self.pred, self.transitions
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
        return copied


def _pieces_after(base: CostGraph, blocked: list[str], pieces: Mapping[str, list]) -> dict:
    """The pieces per segment once the ``blocked`` segments are split into ``pieces``."""
    all_pieces = dict(base.pieces)
    for sid in blocked:
        all_pieces.pop(sid + OPPOSITE, None)
        if pieces.get(sid):
            all_pieces[sid] = tuple(pieces[sid])
        else:
            all_pieces.pop(sid, None)
    return all_pieces


@contextmanager
def started(g: CostGraph, source: str, start: Location, area: DrivableArea) -> Iterator[dict]:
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
