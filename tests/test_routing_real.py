"""Phase I on real SUMO networks against sumolib's own shortest route (integration, slow).

With the nominal ODD, no obstacle and ``w2 = 0`` the cost is pure distance, so the best route
must be SUMO's shortest route for a passenger car. Routes are found as ``find_routes`` finds
them by default: in a window around start and target, grown until it proves them the whole
graph's (``tests/test_routing_window.py`` compares with the whole graph directly); the last
test places start and target at random positions on their lanes.

sumolib is the independent implementation: ``getShortestPath(from, to, vClass="passenger")``
(read in ``sumolib/net/__init__.py``, ``getOptimalPath``) is an *edge-level* Dijkstra whose
cost is the full length of every edge on the path (the first and the last included, as no
positions are given) plus, between two consecutive edges, the *shortest* chain of internal
lanes over all connections between them that allow the class (``getInternalPath``). Lane
permissions count at the connection level only (from lane, to lane and connection must allow
``passenger``); lane changes are free and unrestricted (sumolib reads no
``changeLeft``/``changeRight``).

Our graph is lane-level, so three differences are expected and bounded here exactly:

- a lane change costs the lateral gap ``(w_a + w_b) / 2`` (about 3.2 m), so where sumolib's
  shortest edge sequence needs more lane changes (or a longer internal lane on the lane the
  car is on) than a slightly longer one, our best route may legitimately take the other one;
- between two edges we drive one particular connection's internal lanes, which can be longer
  than the shortest one sumolib adds;
- the segment map drops lanes shorter than 0.5 m (SUMO internal stubs, a few tiny normal
  edges) and splices their predecessors to their successors, so those metres are missing.

Hence the comparison has a second independent reference: a lane-level Dijkstra built here from
sumolib's lanes and connections (lengths, widths and permissions from sumolib; lane ``type``
and ``changeLeft``/``changeRight``, which sumolib does not read, from the XML). Our best route
must be optimal on that graph up to the stubs, and wherever its edge sequence differs from
sumolib's without being an equal-cost tie, sumolib's edges driven lane by lane must cost at
least as much as our route.
"""

from __future__ import annotations

import dataclasses
import gzip
import itertools
import random
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import cache

import networkx as nx
import pytest
import sumolib

from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.drivable import DrivableArea, calculate_drivable_area, update_map
from dcpp_sumo.dcpp.routing import Location, NoRoute, Route, find_routes
from dcpp_sumo.network.segments import SegmentMap, load_segment_map
from tests.conftest import NETWORKS, shared_network
from tests.cost_graph_oracle import oracle

NETS = {
    "tavf-hamburg": "TAVF-Hamburg/network.net.xml.gz",
    "doerpfeldstr": "Doerpfeldstr/net.net.xml.gz",
    "bologna-acosta": "bologna/acosta/acosta_buslanes.net.xml",
    "bologna-pasubio": "bologna/pasubio/pasubio_buslanes.net.xml",
    "carla-town03": "carla-town03/Town03.net.xml",
}
PAIRS = 40  # random (from edge, to edge) pairs per net
SEED = 20240611
VCLASS = "passenger"
PROFILES = NETWORKS.parent / "odd_profiles"
PROFILE = dataclasses.replace(odd.load_profile(PROFILES / "nominal.toml"), w2=0.0)
"""The nominal ODD with w2 = 0: cost = w1 * distance, w1 = 1 /m."""
MIN_LENGTH = 0.5  # [m] lanes shorter than this are dropped by the segment map (its docstring)
TIE = 0.1  # [m] equal-cost edge sequences: sumolib's costs are sums of 2-decimal lengths
EPS = 1e-6
# OpenDRIVE lane types that are not a (nominal) driving lane, independent of segments.py.
NON_DRIVING_TYPES = frozenset(
    {
        "sidewalk",
        "walking",
        "parking",
        "biking",
        "shoulder",
        "border",
        "stop",
        "curb",
        "restricted",
        "median",
        "rail",
        "tram",
    }
)


# ---------------------------------------------------------------------------------------------
# The independent side: sumolib and the XML


def _xml_root(path) -> ET.Element:
    raw = path.read_bytes()
    if raw[:2] == b"\x1f\x8b":
        raw = gzip.decompress(raw)
    return ET.fromstring(raw)


def _may_change(value: str | None) -> bool:
    """``changeLeft``/``changeRight``: absent = everybody may change; else the classes listed."""
    if value is None:
        return True
    classes = value.split()
    return classes == ["all"] or VCLASS in classes


@dataclass(frozen=True)
class XmlLane:
    type: str | None  # lane ``type``, or the edge ``type`` split by '|' (OpenDRIVE nets)
    change_left: bool
    change_right: bool


def _xml_lanes(path) -> dict[str, XmlLane]:
    out = {}
    for edge in _xml_root(path).iter("edge"):
        edge_type = edge.get("type") or ""
        per_lane = edge_type.split("|") if edge_type and "." not in edge_type else []
        for lane in edge.iter("lane"):
            index = int(lane.get("index", "0"))
            lane_type = lane.get("type")
            if lane_type is None and index < len(per_lane):
                lane_type = per_lane[index] or None
            out[lane.get("id")] = XmlLane(
                lane_type,
                _may_change(lane.get("changeLeft")),
                _may_change(lane.get("changeRight")),
            )
    return out


def _drivable(lane: sumolib.net.lane.Lane, xml: dict[str, XmlLane]) -> bool:
    """A lane of the nominal ODD: passenger cars allowed and not typed as something else."""
    lane_type = (xml[lane.getID()].type or "").lower()
    return lane.allows(VCLASS) and lane_type not in NON_DRIVING_TYPES


def _lane_graph(net: sumolib.net.Net, xml: dict[str, XmlLane]) -> nx.DiGraph:
    """Lane-level graph from sumolib: a move out of lane u costs u's length; a lane change
    between neighbours of one normal edge costs half their widths; none inside junctions."""
    g = nx.DiGraph()
    lanes = [lane for edge in net.getEdges(withInternal=True) for lane in edge.getLanes()]
    ok = {lane.getID() for lane in lanes if _drivable(lane, xml)}
    for lane in lanes:
        if lane.getID() not in ok:
            continue
        for c in lane.getOutgoing():
            nxt = c.getViaLaneID() or c.getToLane().getID()
            if nxt in ok and c.allows(VCLASS):
                g.add_edge(lane.getID(), nxt, weight=lane.getLength(), move="successor")
    for edge in net.getEdges(withInternal=False):
        by_index = sorted(edge.getLanes(), key=lambda lane: lane.getIndex())
        for lo, hi in itertools.pairwise(by_index):
            if lo.getID() not in ok or hi.getID() not in ok:
                continue
            gap = (lo.getWidth() + hi.getWidth()) / 2.0
            if xml[lo.getID()].change_left:
                g.add_edge(lo.getID(), hi.getID(), weight=gap, move="lateral")
            if xml[hi.getID()].change_right:
                g.add_edge(hi.getID(), lo.getID(), weight=gap, move="lateral")
    return g


def _lane_distance(g: nx.DiGraph, net, source: str, target: str, lanes=None) -> float:
    """Shortest lane-level distance from the start of ``source`` to the end of ``target``
    (optionally only over ``lanes``); inf when unreachable."""
    sub = g.subgraph(lanes) if lanes is not None else g
    try:
        d = nx.dijkstra_path_length(sub, source, target, weight="weight")
    except (nx.NetworkXNoPath, nx.NodeNotFound):
        return float("inf")
    return d + net.getLane(target).getLength()


def _edge_cost(net, edges: list[str]) -> float | None:
    """sumolib's cost of an edge sequence (as getShortestPath computes it); None when two
    consecutive edges are not connected for passenger cars."""
    seq = [net.getEdge(e) for e in edges]
    cost = seq[0].getLength()
    for e1, e2 in itertools.pairwise(seq):
        conns = e1.getAllowedOutgoing(VCLASS).get(e2)
        if not conns:
            return None
        _, internal = net.getInternalPath(conns)
        cost += e2.getLength() + (internal if internal < 1e300 else 0.0)
    return cost


def _degenerate_edge(edge) -> bool:
    return all(lane.getLength() < MIN_LENGTH for lane in edge.getLanes())


# ---------------------------------------------------------------------------------------------
# One net: both sides, and the pairs


@dataclass(frozen=True, eq=False)
class RealNet:
    name: str
    segment_map: SegmentMap
    area: DrivableArea
    net: sumolib.net.Net
    xml: dict[str, XmlLane]
    lane_graph: nx.DiGraph
    start_edges: tuple[str, ...]  # normal edges with a drivable lane of >= MIN_LENGTH
    stubs: frozenset[str]  # drivable lanes shorter than MIN_LENGTH


@cache
def real_net(name: str) -> RealNet:
    assert PROFILE.w1 == 1.0 and PROFILE.w2 == 0.0 and not PROFILE.parameters
    path = shared_network(NETS[name])
    segment_map = load_segment_map(path)
    area = calculate_drivable_area(segment_map, update_map(segment_map, []), PROFILE)
    net = sumolib.net.readNet(str(path), withInternal=True)
    xml = _xml_lanes(path)
    edges = tuple(
        sorted(
            e.getID()
            for e in net.getEdges(withInternal=False)
            if e.getFunction() == ""
            and any(
                _drivable(lane, xml) and lane.getLength() >= MIN_LENGTH for lane in e.getLanes()
            )
        )
    )
    lane_graph = _lane_graph(net, xml)
    stubs = frozenset(n for n in lane_graph if net.getLane(n).getLength() < MIN_LENGTH)
    return RealNet(name, segment_map, area, net, xml, lane_graph, edges, stubs)


@dataclass
class Pair:
    """One (from edge, to edge) comparison; ``kind`` classifies the outcome."""

    a: str
    b: str
    sumo_edges: list[str] | None  # sumolib's path (normal edges)
    sumo_cost: float | None
    start: Location | None = None
    target: Location | None = None
    route: Route | None = None
    our_edges: list[str] = field(default_factory=list)  # with the dropped (< 0.5 m) ones
    lane_optimum: float = float("inf")  # independent lane-level Dijkstra, start → target
    realised: float | None = None  # lane-level: sumolib's edges driven lane by lane
    kind: str = ""  # exact | tie | lane-level | both-none | lane-level-none | ...
    problems: list[str] = field(default_factory=list)

    def __str__(self) -> str:
        return f"{self.a} -> {self.b}"


def _drivable_lanes(rn: RealNet, edge: str) -> list[str]:
    lanes = sorted(rn.net.getEdge(edge).getLanes(), key=lambda lane: lane.getIndex())
    return [
        lane.getID() for lane in lanes if _drivable(lane, rn.xml) and lane.getLength() >= MIN_LENGTH
    ]


def _end_lanes(rn: RealNet, path) -> tuple[list[str], list[str]]:
    """Start lanes of edge A that connect to sumolib's second edge, target lanes of edge B
    that sumolib's last-but-one edge connects to: the comparison stays edge-level (no lane
    change forced at either end). All drivable lanes where no such lane is drivable."""
    first, last = _drivable_lanes(rn, path[0].getID()), _drivable_lanes(rn, path[-1].getID())
    out = {c.getFromLane().getID() for c in path[0].getAllowedOutgoing(VCLASS)[path[1]]}
    into = {c.getToLane().getID() for c in path[-2].getAllowedOutgoing(VCLASS)[path[-1]]}
    return [x for x in first if x in out] or first, [x for x in last if x in into] or last


def _our_edges(segment_map: SegmentMap, route: Route) -> list[str]:
    edges = [
        segment_map[s].edge for s in route.segments if "junction" not in segment_map[s].attributes
    ]
    return [e for i, e in enumerate(edges) if i == 0 or edges[i - 1] != e]


def _route_breakdown(rn: RealNet, route: Route) -> tuple[float, float, float, list[str], list[str]]:
    """Our route re-measured on sumolib's lanes: (distance, lateral gaps, stub metres, the
    normal edges driven with the dropped ones put back, problems).

    Each successor move must be a sumolib connection (or a chain through lanes < 0.5 m: their
    length is the stub metres the map leaves out); each lateral move a lane change between
    neighbouring lanes of one edge. distance = the sumolib lengths of the lanes left by a
    successor move and of the target lane (start at 0, target at the end) + the gaps; the
    stubs are not in it."""
    net, g, problems = rn.net, rn.lane_graph, []
    distance = gaps = stubs = 0.0
    lanes = [route.nodes[0]]
    for u, v in itertools.pairwise(route.nodes):
        if g.has_edge(u, v) and g[u][v]["move"] == "lateral":
            gaps += g[u][v]["weight"]
            lanes.append(v)
            continue
        distance += net.getLane(u).getLength()
        if g.has_edge(u, v):
            lanes.append(v)
            continue
        # a chain over dropped stubs: u → s1 → ... → v with every s_i shorter than MIN_LENGTH
        stub_graph = g.subgraph({u, v} | rn.stubs)
        try:
            chain = nx.dijkstra_path(stub_graph, u, v, weight="weight")
        except (nx.NetworkXNoPath, nx.NodeNotFound):
            problems.append(f"move {u} -> {v} is neither a sumolib connection nor a lane change")
            continue
        stubs += sum(net.getLane(n).getLength() for n in chain[1:-1])
        lanes += chain[1:]
    distance += net.getLane(route.nodes[-1]).getLength()  # target at the end of its lane
    edges = [net.getLane(n).getEdge() for n in lanes]
    normal = [e.getID() for e in edges if e.getFunction() == ""]
    normal = [e for i, e in enumerate(normal) if i == 0 or normal[i - 1] != e]
    return distance + gaps, gaps, stubs, normal, problems


def _internal_spread(rn: RealNet, route: Route) -> float:
    """Metres our internal lanes exceed sumolib's shortest internal chain, over all junctions."""
    m, net = rn.segment_map, rn.net
    spread, run, prev_edge = 0.0, 0.0, None
    for node in route.nodes:
        seg = m[node]
        if "junction" in seg.attributes:
            run += net.getLane(node).getLength()
            continue
        if prev_edge is not None and prev_edge != seg.edge:
            e1, e2 = net.getEdge(prev_edge), net.getEdge(seg.edge)
            _, shortest = net.getInternalPath(e1.getAllowedOutgoing(VCLASS).get(e2, []))
            spread += max(run - (shortest if shortest < 1e300 else 0.0), 0.0)
        prev_edge, run = seg.edge, 0.0
    return spread


def _compare(rn: RealNet, a: str, b: str) -> Pair:
    net, m = rn.net, rn.segment_map
    path, cost = net.getShortestPath(net.getEdge(a), net.getEdge(b), vClass=VCLASS)
    if path is None:
        pair = Pair(a, b, None, None, kind="both-none")
        ref = oracle(rn.area).graph
        for la, lb in itertools.product(_drivable_lanes(rn, a), _drivable_lanes(rn, b)):
            if la in ref and lb in ref and nx.has_path(ref, la, lb):
                pair.kind = "ours-only"
                pair.problems.append(f"sumolib: no route, ours: {la} reaches {lb}")
            if _lane_distance(rn.lane_graph, net, la, lb) < float("inf"):
                pair.problems.append(f"sumolib: no route, but its lanes connect {la} to {lb}")
        la, lb = _drivable_lanes(rn, a)[0], _drivable_lanes(rn, b)[0]
        pair.start, pair.target = Location(la, 0.0), Location(lb, m[lb].length)
        try:
            find_routes(rn.area, pair.start, pair.target, k=1)
            pair.problems.append(f"sumolib: no route, find_routes: a route {la} -> {lb}")
        except NoRoute:
            pass
        return pair
    sumo_edges = [e.getID() for e in path]
    pair = Pair(a, b, sumo_edges, cost)
    starts, targets = _end_lanes(rn, path)
    la, lb = starts[0], targets[0]
    pair.start, pair.target = Location(la, 0.0), Location(lb, m[lb].length)
    pair.lane_optimum = _lane_distance(rn.lane_graph, net, la, lb)
    try:
        routes = find_routes(rn.area, pair.start, pair.target, k=1)
    except NoRoute:
        if pair.lane_optimum < float("inf"):
            pair.kind = "ours-none"
            pair.problems.append(
                f"find_routes: NoRoute {la} -> {lb}, sumolib: {cost:.2f} m, lane-level "
                f"{pair.lane_optimum:.2f} m"
            )
        else:
            pair.kind = "lane-level-none"  # e.g. solid lines, which sumolib ignores
        return pair
    assert len(routes) == 1
    route = pair.route = routes[0]
    distance, _gaps, stubs, pair.our_edges, problems = _route_breakdown(rn, route)
    pair.problems += problems
    kept = [e for e in pair.our_edges if not _degenerate_edge(net.getEdge(e))]
    if _our_edges(m, route) != kept:
        pair.problems.append(f"route segments' edges {_our_edges(m, route)} != driven {kept}")
    # The route's cost (w1 = 1, w2 = 0) is its distance measured on sumolib's lanes.
    if route.cost != pytest.approx(distance, abs=EPS * max(distance, 1.0)):
        pair.problems.append(f"cost {route.cost:.4f} != sumolib lane metres {distance:.4f}")
    # Lane-level optimality against the independent lane graph: ours counts no stubs, so it
    # lies between the lane optimum minus our route's stubs and the lane optimum.
    if not pair.lane_optimum - stubs - EPS <= route.cost <= pair.lane_optimum + EPS:
        pair.problems.append(
            f"cost {route.cost:.2f} not lane-level optimal: independent {pair.lane_optimum:.2f}"
            f" (stubs {stubs:.2f})"
        )
    ours_cost = _edge_cost(net, pair.our_edges)
    if ours_cost is None:
        pair.problems.append(f"our edges are not a sumolib path: {pair.our_edges}")
        return pair
    if ours_cost < cost - EPS:
        pair.problems.append(f"our edges cost {ours_cost:.2f} < sumolib's optimum {cost:.2f}")
    if pair.our_edges == sumo_edges:
        pair.kind = "exact"
    elif ours_cost <= cost + TIE:
        pair.kind = "tie"
    else:
        pair.kind = "lane-level"
        # sumolib's shorter edge sequence, driven lane by lane (its lanes and the internal
        # lanes between them), must not beat our route: it needs extra lane changes.
        on_path = set()
        for e in path:
            on_path.update(lane.getID() for lane in e.getLanes())
        for e1, e2 in itertools.pairwise(path):
            for c in e1.getAllowedOutgoing(VCLASS).get(e2, []):
                via = c.getViaLaneID()
                while via:
                    on_path.add(via)
                    via = net.getLane(via).getOutgoing()[0].getViaLaneID()
        realised = pair.realised = _lane_distance(rn.lane_graph, net, la, lb, on_path)
        if realised < route.cost - stubs - EPS:
            pair.problems.append(
                f"edges {pair.our_edges} ({ours_cost:.2f} m) instead of sumolib's {sumo_edges} "
                f"({cost:.2f} m), which drives lane by lane in {realised:.2f} m < ours "
                f"{route.cost:.2f} m"
            )
    return pair


@cache
def compared(name: str) -> tuple[Pair, ...]:
    rn = real_net(name)
    rng = random.Random(SEED)
    return tuple(_compare(rn, *rng.sample(rn.start_edges, 2)) for _ in range(PAIRS))


def _report(pairs) -> str:
    return "\n".join(f"  {p} [{p.kind}]: " + "; ".join(p.problems) for p in pairs if p.problems)


# ---------------------------------------------------------------------------------------------
# Tests


@pytest.mark.slow
@pytest.mark.parametrize("name", NETS)
def test_best_route_is_sumolibs_shortest_route(name):
    """Same edges as sumolib, an equal-cost tie, or a lane-level difference that sumolib's
    lane-blind cost cannot see; lane-level optimal on sumolib's own lanes; reachability agrees."""
    pairs = compared(name)
    kinds = {k: sum(p.kind == k for p in pairs) for k in dict.fromkeys(p.kind for p in pairs)}
    print(f"{name}: {len(pairs)} pairs {kinds}")
    for p in pairs:
        if p.kind == "lane-level":
            print(
                f"  lane-level {p.start.segment} -> {p.target.segment}: ours {p.route.cost:.2f} m"
                f" over {len(p.our_edges)} edges; sumolib {p.sumo_cost:.2f} m over "
                f"{len(p.sumo_edges)} edges, {p.realised:.2f} m lane by lane"
            )
    bad = [p for p in pairs if p.problems]
    assert not bad, f"{name}: {len(bad)} of {len(pairs)} pairs disagree:\n{_report(bad)}"
    routed = [p for p in pairs if p.route is not None]
    assert routed, f"{name}: no pair with a route among {len(pairs)}"
    exact = sum(p.kind == "exact" for p in routed)
    assert exact >= 0.8 * len(routed), f"{name}: only {exact} of {len(routed)} exact: {kinds}"


@pytest.mark.slow
@pytest.mark.parametrize("name", NETS)
def test_route_distance_cost_is_sumolibs_cost(name):
    """Where the edges match, the distance cost is sumolib's cost up to what the lane level
    adds: distance_cost - sumolib = gaps of our lane changes + metres our internal lanes
    exceed sumolib's shortest internal chain - dropped stubs (each bound computed from
    sumolib)."""
    rn = real_net(name)
    bad = []
    for p in compared(name):
        if p.kind != "exact":
            continue
        _, gaps, stubs, _, _ = _route_breakdown(rn, p.route)
        spread = _internal_spread(rn, p.route)
        diff = p.route.distance_cost - p.sumo_cost
        if not -stubs - EPS <= diff <= gaps + spread + EPS:
            bad.append(
                f"  {p}: distance_cost {p.route.distance_cost:.2f}, sumolib {p.sumo_cost:.2f}"
                f" (gaps {gaps:.2f}, internal spread {spread:.2f}, stubs {stubs:.2f})"
            )
        assert p.route.preference_cost == 0.0  # w2 = 0
    assert not bad, f"{name}:\n" + "\n".join(bad)


@pytest.mark.slow
@pytest.mark.parametrize("name", NETS)
def test_route_distance_m_is_sumolibs_length(name):
    """``distance_m`` = metres driven along the road: sumolib's cost up to the same
    lane-level terms (a lane change moves sideways by its gap and no metres along the road,
    so counting it or not lies within the gaps)."""
    rn = real_net(name)
    bad = []
    for p in compared(name):
        if p.kind != "exact":
            continue
        _, gaps, stubs, _, _ = _route_breakdown(rn, p.route)
        spread = _internal_spread(rn, p.route)
        diff = p.route.distance_m - p.sumo_cost
        if not -stubs - 0.01 <= diff <= gaps + spread + 0.01:  # distance_m: 2 decimals
            changes = sum(
                rn.lane_graph.has_edge(u, v) and rn.lane_graph[u][v]["move"] == "lateral"
                for u, v in itertools.pairwise(p.route.nodes)
            )
            bad.append(
                f"  {p} ({p.start.segment} -> {p.target.segment}): distance_m "
                f"{p.route.distance_m:.2f}, sumolib {p.sumo_cost:.2f}, distance_cost "
                f"{p.route.distance_cost:.2f}, {changes} lane changes"
            )
    assert not bad, f"{name}: {len(bad)} routes:\n" + "\n".join(bad)


# ---------------------------------------------------------------------------------------------
# Positions on the first and the last lane, through the window (find_routes' default)


@dataclass
class Positioned:
    pair: Pair
    start: Location
    target: Location
    sumo_edges: list[str]  # sumolib's path with fromPos/toPos, internal edges included
    sumo_cost: float
    route: Route
    lateral_start: bool  # our route leaves the start lane sideways


def _positioned(rn: RealNet, p: Pair, rng: random.Random) -> Positioned:
    net, la, lb = rn.net, p.start.segment, p.target.segment
    s = round(rng.uniform(0.0, net.getLane(la).getLength()), 2)
    t = round(rng.uniform(0.0, net.getLane(lb).getLength()), 2)
    path, cost = net.getShortestPath(
        net.getEdge(p.a), net.getEdge(p.b), vClass=VCLASS, withInternal=True, fromPos=s, toPos=t
    )
    start, target = Location(la, s), Location(lb, t)
    route = find_routes(rn.area, start, target, k=1)[0]
    g = rn.lane_graph
    u, v = route.nodes[:2]
    lateral = g.has_edge(u, v) and g[u][v]["move"] == "lateral"
    return Positioned(p, start, target, [e.getID() for e in path], cost, route, lateral)


@cache
def positioned(name: str) -> tuple[Positioned, ...]:
    rn = real_net(name)
    rng = random.Random(SEED + 1)
    return tuple(_positioned(rn, p, rng) for p in compared(name) if p.kind == "exact")


@pytest.mark.slow
@pytest.mark.parametrize("name", NETS)
def test_positions_on_the_end_lanes_match_sumolibs_positioned_route(name):
    """Random positions on the first and last lane of the pairs whose full-lane routes match:
    the route is the reference graph's cheapest (``tests/cost_graph_oracle.py``); its cost is
    the lane metres from the start position to the target position (the start lane counted
    from the position when the route leaves it straight on, the target lane up to the
    position); and where it drives sumolib's normal edges (``getShortestPath`` with
    ``withInternal``, ``fromPos``, ``toPos``), the cost differs from sumolib's by no more than
    the lane-level terms (lateral gaps, metres its internal lanes exceed sumolib's shortest
    chain, dropped stubs)."""
    rn = real_net(name)
    items = positioned(name)
    assert items, f"{name}: no exact pair to place positions on"
    bad, same_edges, same_internal = [], 0, 0
    ref = oracle(rn.area)
    for x in items:
        g = ref.started(x.start)
        (best,) = ref.k_shortest(x.start, x.target, 1)
        if ref.edge_cost(g, x.route.nodes) != pytest.approx(best, rel=1e-12, abs=1e-9):
            bad.append(f"  {x.pair}: {ref.edge_cost(g, x.route.nodes):.3f} != reference {best:.3f}")
        if x.route.cost != pytest.approx(ref.route_cost(g, x.route), abs=ref.cost_tolerance()):
            bad.append(f"  {x.pair}: cost {x.route.cost:.3f} is not the reference's")
        distance, gaps, stubs, edges, problems = _route_breakdown(rn, x.route)
        bad += [f"  {x.pair}: {p}" for p in problems]
        expected = distance - (0.0 if x.lateral_start else x.start.pos)
        expected -= rn.net.getLane(x.target.segment).getLength() - x.target.pos
        if x.route.cost != pytest.approx(expected, abs=1e-6):
            bad.append(f"  {x.pair}: cost {x.route.cost:.3f} != lane metres {expected:.3f}")
        normal = [e for e in x.sumo_edges if not e.startswith(":")]
        if x.lateral_start or edges != normal:
            continue
        same_edges += 1
        diff = x.route.cost - x.sumo_cost
        spread = _internal_spread(rn, x.route)
        ours_internal = [rn.segment_map[n].edge for n in x.route.nodes if n.startswith(":")]
        internal = [e for e in x.sumo_edges if e.startswith(":")]
        same_internal += list(dict.fromkeys(ours_internal)) == internal
        if not -stubs - 1e-6 <= diff <= gaps + spread + 1e-6:
            bad.append(
                f"  {x.pair} from {x.start.pos} to {x.target.pos}: ours {x.route.cost:.2f}, "
                f"sumolib {x.sumo_cost:.2f} (gaps {gaps:.2f}, spread {spread:.2f}, stubs "
                f"{stubs:.2f})"
            )
    print(f"{name}: {len(items)} positioned, {same_edges} on sumolib's edges, "
          f"{same_internal} also on its internal edges")  # fmt: skip
    assert not bad, f"{name}:\n" + "\n".join(bad)
    assert same_edges >= 0.7 * len(items)
