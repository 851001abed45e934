"""Properties of Phase I routes around random obstacles on the bundled networks (hypothesis).

An obstacle on a random driving lane at a random position, the ego a few metres behind it,
the target 30 m past it straight ahead (as the CLI places it). Whatever the routes are, they
must be loopless, sorted and ranked, the k shortest of the cost graph (checked with networkx's
Dijkstra and Yen) and the costs of the whole graph's routes, cost exactly what the paper's
formula gives — recomputed both from the graph's edge and node data and from the segment map,
overlay and profile alone — stay in the drivable area, and report exactly the O+ parameters
they use.
"""

from __future__ import annotations

import itertools
from functools import cache

import networkx as nx
import pytest
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st

from dcpp_sumo.dcpp import cost_graph, odd, routing
from dcpp_sumo.dcpp.drivable import (
    OBSTACLE_BUFFER,
    DrivableArea,
    MapOverlay,
    calculate_drivable_area,
    lane_obstacle,
    update_map,
)
from dcpp_sumo.dcpp.routing import Location, NoRoute, Route, find_routes
from dcpp_sumo.errors import Unfeasible
from dcpp_sumo.network.segments import SegmentMap
from tests.conftest import bundled_map as segment_map
from tests.conftest import bundled_profile as profile
from tests.cost_graph_oracle import oracle

NET_NAMES = ("urban_street", "grid_town")
PROFILE_NAMES = ("urban", "paper")
OBSTACLE_LENGTH = 5.0  # [m]
AHEAD = 30.0  # [m] target past the obstacle's front
PURE_K = 4  # routes compared with Yen's k shortest paths
OPPOSITE = "~opposite"
EXAMPLES = 150  # per (net, profile): the whole file runs in well under 20 s


@cache
def driving_lanes(name: str) -> tuple[str, ...]:
    m = segment_map(name)
    return tuple(
        sorted(
            s.id
            for s in m
            if s.kind == "lane" and s.has("driving") and not s.has("junction") and s.length > 10
        )
    )


# ---------------------------------------------------------------------------------------------
# Independent of routing.py: pieces, preferences, transitions from map, overlay and profile


def _base(node: str) -> str:
    """The segment of a node id."""
    for suffix in ("#before", "#after", OPPOSITE):
        node = node.removesuffix(suffix)
    return node


def _extent(m: SegmentMap, overlay: MapOverlay, node: str) -> tuple[float, float]:
    """(s0, s1) of a node [m along its segment], from the overlay's blocked interval."""
    sid = _base(node)
    length = m[sid].length
    if node.endswith("#before"):
        return 0.0, overlay.blocked[sid][0]
    if node.endswith("#after"):
        return overlay.blocked[sid][1], length
    return 0.0, length


def _free(m: SegmentMap, area: DrivableArea, loc: Location) -> bool:
    """``loc`` lies on a usable segment, outside its blocked interval and on a kept piece."""
    if not area.usable(loc.segment):
        return False
    if loc.segment not in area.overlay.blocked:
        return True
    b0, b1 = area.overlay.blocked[loc.segment]
    length = m[loc.segment].length
    before = loc.pos <= b0 and b0 >= cost_graph.MIN_PIECE
    after = loc.pos >= b1 and length - b1 >= cost_graph.MIN_PIECE
    return before or after


def _preference(area: DrivableArea, node: str) -> float:
    """p(i): the drivable area's preference; on an oncoming lane p_opposite_lane plus the
    preferences of that lane's own O+ area parameters."""
    prof = area.profile
    if node.endswith(OPPOSITE):
        own = area.params[_base(node)]
        return prof.preference("opposite_lane") + sum(
            prof.preference(p) for p in own if p in odd.AREA_PARAMETERS
        )
    return area.preference[_base(node)]


def _crosses_solid_line(m: SegmentMap, u: str, v: str) -> bool:
    a, b = _base(u), _base(v)
    if u.endswith(OPPOSITE) or v.endswith(OPPOSITE):
        return False
    return any(
        side.get(a) is not None and side[a].segment == b and not side[a].can_change
        for side in (m.left, m.right)
    )


def _node_params(area: DrivableArea, node: str) -> set[str]:
    params = set(area.params[_base(node)])
    if node.endswith(OPPOSITE):
        params.add("opposite_lane")
    return params


def _tail(g, route: Route, start: Location, target: Location) -> float:
    """Metres into the target node: from its start, or from the start position."""
    if len(route.nodes) == 1:
        return target.pos - start.pos
    return target.pos - g.nodes[route.nodes[-1]]["s0"]


# ---------------------------------------------------------------------------------------------
# The scenario


@st.composite
def scenarios(draw, net: str):
    m = segment_map(net)
    lane = draw(st.sampled_from(driving_lanes(net)))
    length = m[lane].length
    behind = draw(st.floats(min_value=0.5, max_value=10.0, allow_nan=False))
    # the blocked interval begins OBSTACLE_LENGTH + OBSTACLE_BUFFER behind the obstacle's front
    lowest = min(OBSTACLE_LENGTH + OBSTACLE_BUFFER + behind, length)
    pos = draw(st.floats(min_value=lowest, max_value=length, allow_nan=False))
    return lane, pos, behind


def _setup(net: str, prof_name: str, lane: str, pos: float, behind: float):
    m, prof = segment_map(net), profile(prof_name)
    overlay = update_map(m, [lane_obstacle(m, lane, pos, OBSTACLE_LENGTH)])
    area = calculate_drivable_area(m, overlay, prof)
    b0 = overlay.blocked[lane][0]
    start = Location(lane, b0 - behind)  # a few metres behind the blocked interval
    assume(start.pos >= 0.0)
    target = routing.target_past(m, routing.straight_ahead(m, lane, pos + 40.0), lane, pos, AHEAD)
    assume(_free(m, area, start) and _free(m, area, target))
    return m, area, start, target


def _graph_cost(g, nodes) -> float:
    return sum(g[u][v]["weight"] for u, v in itertools.pairwise(nodes))


def _check_routes(m, area, ref, g, routes, start, target) -> None:
    """(a), (b), (d), (e), (f), (g) for one list of routes (``ref``: the reference graph,
    ``g``: it with the start's moves counted from the start)."""
    prof = area.profile
    w1, w2 = prof.w1, prof.w2
    classes = odd.classify(m, prof)
    source = ref.node_at(start)
    # (b) sorted by cost, ranked 1..n
    assert [r.rank for r in routes] == list(range(1, len(routes) + 1))
    assert [r.cost for r in routes] == sorted(r.cost for r in routes)
    for r in routes:
        # (a) loopless, from the start node to the target node, along graph edges
        assert len(set(r.nodes)) == len(r.nodes), r.nodes
        assert r.nodes[0] == source and r.nodes[-1] == ref.node_at(target)
        assert all(g.has_edge(u, v) for u, v in itertools.pairwise(r.nodes))
        assert r.segments == tuple(dict.fromkeys(g.nodes[n]["segment"] for n in r.nodes))
        # (d) the cost from the graph's edge and node data alone
        from_graph = w1 * _tail(g, r, start, target)
        for u, v in itertools.pairwise(r.nodes):
            e = g.edges[u, v]
            from_graph += w1 * e["d"] + w2 / ref.preference(u)
            if e["solid"]:
                from_graph += w2 / prof.preference("solid_line")
        assert r.cost == pytest.approx(from_graph, rel=1e-12, abs=1e-9)
        # (d) ... and from the map, overlay and profile, independently of the graph's data
        independent = 0.0
        for u, v in itertools.pairwise(r.nodes):
            e = g.edges[u, v]
            s0, s1 = _extent(m, area.overlay, u)
            if e["move"] == "successor":  # from the end of u to the start of v
                assert s1 == pytest.approx(m[_base(u)].length), (u, v)
                assert _extent(m, area.overlay, v)[0] == 0.0, (u, v)
                d = s1 - (start.pos if u == source else s0)
            else:
                d = (m[_base(u)].width + m[_base(v)].width) / 2.0
            assert e["d"] == pytest.approx(d, abs=1e-9), (u, v)
            weight = w1 * d + w2 / _preference(area, u)
            if _crosses_solid_line(m, u, v):
                weight += w2 / prof.preference("solid_line")
            assert e["weight"] == pytest.approx(weight, rel=1e-12, abs=1e-9), (u, v, e)
            independent += weight
        last = r.nodes[-1]
        tail = target.pos - (start.pos if len(r.nodes) == 1 else _extent(m, area.overlay, last)[0])
        independent += w1 * tail
        assert r.cost == pytest.approx(independent, rel=1e-12, abs=1e-9)
        # (g) its parts
        assert r.distance_cost + r.preference_cost == pytest.approx(r.cost, rel=1e-12, abs=1e-9)
        # (e) in the drivable area, nominal or extended
        for sid in r.segments:
            assert area.usable(sid), sid
            assert classes[sid] in (odd.NOMINAL_CLASS, odd.EXTENDED_CLASS), (sid, classes[sid])
        # (f) exactly the O+ parameters on its nodes and of the transitions it makes
        expected = set().union(*(_node_params(area, n) for n in r.nodes))
        solid = sum(_crosses_solid_line(m, u, v) for u, v in itertools.pairwise(r.nodes))
        if solid:
            expected.add("solid_line")
        assert r.parameters == expected, (r.nodes, r.odd_modifications)
        mods = {mod.parameter: mod for mod in r.odd_modifications}
        if solid:
            assert mods["solid_line"].count == solid
        opposite_moves = sum(
            u.endswith(OPPOSITE) != v.endswith(OPPOSITE) for u, v in itertools.pairwise(r.nodes)
        )
        if "opposite_lane" in mods:
            assert 1 <= mods["opposite_lane"].count <= opposite_moves
        assert all(mod.length_m >= 0.0 for mod in r.odd_modifications)


@pytest.mark.parametrize("prof_name", PROFILE_NAMES)
@pytest.mark.parametrize("net", NET_NAMES)
@settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
)
@given(data=st.data())
def test_routes_around_a_random_obstacle(net, prof_name, data):
    lane, pos, behind = data.draw(scenarios(net))
    m, area, start, target = _setup(net, prof_name, lane, pos, behind)
    try:
        search = routing.route_search(area, start, target)
    except Unfeasible as exc:
        # Zero candidates is a legal outcome; it is a NoRoute (an Unfeasible) and really
        # means that the target cannot be reached in the whole drivable area.
        assert isinstance(exc, NoRoute)
        event("no route")
        ref = oracle(area)
        assert not nx.has_path(ref.graph, ref.node_at(start), ref.node_at(target))
        return
    routes = list(search.routes)
    assert find_routes(area, start, target) == routes
    assert 1 <= len(routes) <= area.profile.k
    event(f"{len(routes)} routes")
    for r in routes:
        for p in r.parameters:
            event(f"uses {p}")

    # Paths of the reference graph (the tests' own), costing what it says.
    ref = oracle(area)
    g = ref.started(start)
    _check_routes(m, area, ref, g, routes, start, target)

    # (c) distinct=False is plain k-shortest: Dijkstra for the first, Yen for the first k.
    pure = find_routes(area, start, target, k=PURE_K, distinct=False)
    _check_routes(m, area, ref, g, pure, start, target)
    source, sink = ref.node_at(start), ref.node_at(target)
    if source == sink:
        assert len(pure) == 1 and pure[0].nodes == (source,)
        return
    best = nx.dijkstra_path_length(g, source, sink, weight="weight")
    assert _graph_cost(g, pure[0].nodes) == pytest.approx(best, rel=1e-12, abs=1e-9)
    assert pure[0].cost == pytest.approx(best + area.profile.w1 * _tail(g, pure[0], start, target))
    yen = [
        _graph_cost(g, p)
        for p in itertools.islice(
            nx.shortest_simple_paths(g, source, sink, weight="weight"), PURE_K
        )
    ]
    # routes beyond MAX_COST_RATIO × the best are not offered
    yen = [c for c in yen if c <= routing.MAX_COST_RATIO * best + 1e-9]
    assert [_graph_cost(g, r.nodes) for r in pure] == pytest.approx(yen, rel=1e-12, abs=1e-9)
    # distinct routes are a cost-ordered selection of the loopless paths: never cheaper
    assert routes[0].cost == pytest.approx(pure[0].cost)
