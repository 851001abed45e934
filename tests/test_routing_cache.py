"""The fast Phase I path against an independent reference, on the bundled networks.

``find_routes`` searches a cost graph kept per segment map and profile (plain dicts), with the
request's obstacles and start position applied to copies of the few entries they change. If
that went wrong the routes would still look plausible, so this checks it against what does
not depend on it:

- the graph a request searches is, node by node and move by move, the graph the tests build
  themselves from the map, overlay and profile (``tests/cost_graph_oracle.py``, networkx),
  for random obstacles and every profile, before and after searches on it;
- the routes are paths of that graph costing what it says; the best costs its Dijkstra's, and
  without the distinct filter the costs are its Yen's (``nx.shortest_simple_paths``);
- the cache is built once per map and profile, an obstacle request builds only a few
  segments, and searches from several threads give the sequential answers.
"""

from __future__ import annotations

import contextlib
import itertools
import threading

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dcpp_sumo.dcpp import graph_cache, routing
from dcpp_sumo.dcpp.drivable import calculate_drivable_area, lane_obstacle, update_map
from dcpp_sumo.dcpp.routing import Location, NoRoute, find_routes
from dcpp_sumo.errors import InputError
from dcpp_sumo.network.segments import load_segment_map
from tests.conftest import NETWORKS
from tests.conftest import bundled_map as segment_map
from tests.conftest import bundled_profile as profile
from tests.cost_graph_oracle import oracle

NET_NAMES = ("urban_street", "grid_town", "two_way_single")
PROFILE_NAMES = ("nominal", "urban", "paper")
YEN_K = 5


def _area(net: str, prof: str, obstacles=()):
    m = segment_map(net)
    return calculate_drivable_area(m, update_map(m, obstacles), profile(prof))


def _lanes(net: str) -> list[str]:
    m = segment_map(net)
    return sorted(s.id for s in m if s.kind == "lane" and not s.has("junction") and s.length > 10.0)


def _assert_same_graph(area) -> None:
    """The searched graph (cached, with the overlay applied) is the reference's."""
    fast = graph_cache.drivable_graph(area)
    ref = oracle(area).graph
    assert set(fast.node) == set(ref.nodes)
    for n, attrs in ref.nodes(data=True):
        mine = fast.node[n]
        assert mine["segment"] == fast.segment[n] == attrs["segment"], n
        assert (mine["s0"], mine["s1"]) == pytest.approx((attrs["s0"], attrs["s1"]), abs=1e-9)
        assert fast.spans[n] == (round(mine["s0"], 3), round(mine["s1"], 3))
        assert (n in fast.special) == (n != attrs["segment"])
    fast_edges = {(u, v): e for u, v, e in fast.edges()}
    assert set(fast_edges) == set(ref.edges)
    for u, v, e in ref.edges(data=True):
        mine = fast_edges[u, v]
        assert mine["weight"] == pytest.approx(e["weight"], rel=1e-12, abs=1e-9), (u, v)
        assert mine["d"] == pytest.approx(e["d"], rel=1e-12, abs=1e-9), (u, v)
        assert mine["move"] == e["move"], (u, v)
        assert (mine["transition"] == "solid_line") == e["solid"], (u, v)
        assert fast.succ[u][v] == fast.pred[v][u] == mine["weight"]
        assert fast.transitions.get(u, {}).get(v) == mine["transition"]
    assert sum(map(len, fast.succ.values())) == sum(map(len, fast.pred.values())) == len(ref.edges)


@st.composite
def requests(draw, net: str):
    """(obstacles as (lane, front), start, target) on ``net``: none, one or two obstacles."""
    m = segment_map(net)
    lanes = _lanes(net)
    obstacles = []
    for lane in draw(st.lists(st.sampled_from(lanes), max_size=2, unique=True)):
        front = draw(st.floats(5.5, m[lane].length, allow_nan=False))
        obstacles.append((lane, front))
    a, b = draw(st.sampled_from(lanes)), draw(st.sampled_from(lanes))
    start = Location(a, round(draw(st.floats(0.0, m[a].length, allow_nan=False)), 2))
    target = Location(b, round(draw(st.floats(0.0, m[b].length, allow_nan=False)), 2))
    return obstacles, start, target


def _with_obstacles(net: str, prof: str, obstacles):
    m = segment_map(net)
    return _area(net, prof, [lane_obstacle(m, lane, front, 5.0) for lane, front in obstacles])


@pytest.mark.parametrize("prof", PROFILE_NAMES)
@pytest.mark.parametrize("net", NET_NAMES)
@settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(data=st.data())
def test_fast_path_equals_the_networkx_reference(net, prof, data):
    obstacles, start, target = data.draw(requests(net))
    area = _with_obstacles(net, prof, obstacles)
    _assert_same_graph(area)
    ref = oracle(area)
    if ref.node_at(start) is None or ref.node_at(target) is None:
        with pytest.raises(InputError):
            find_routes(area, start, target)
        return
    yen = ref.k_shortest(start, target, YEN_K)
    if yen is None:
        with pytest.raises(NoRoute):
            find_routes(area, start, target)
        _assert_same_graph(area)  # nothing left re-weighted
        return
    routes = find_routes(area, start, target)
    assert routing.route_search(area, start, target).routes == tuple(routes)
    _assert_same_graph(area)  # the start's moves are restored in the cached graph
    started = ref.started(start)
    for r in routes:  # paths of the reference graph, costing what it says
        assert r.cost == pytest.approx(ref.route_cost(started, r), abs=ref.cost_tolerance())
        entry, leave = r.intervals[-1]
        assert leave == pytest.approx(max(target.pos, entry), abs=1e-3)
    # pure k shortest: networkx's Yen on the reference graph (ranked by their own cost, which
    # adds the metres into the target node)
    pure = find_routes(area, start, target, k=YEN_K, distinct=False)
    ours = sorted(ref.edge_cost(started, r.nodes) for r in pure)
    assert ours == pytest.approx(yen, rel=1e-12, abs=1e-9)
    # the cheapest path is always offered (the first examined is distinct from nothing)
    assert min(ref.edge_cost(started, r.nodes) for r in routes) == pytest.approx(yen[0], rel=1e-12)


def test_the_cache_is_built_once_per_map_and_profile():
    m = load_segment_map(NETWORKS / "grid_town" / "net.net.xml")  # a map of its own
    prof = profile("urban")
    free = calculate_drivable_area(m, update_map(m, []), prof)
    lanes = _lanes("grid_town")
    find_routes(free, Location(lanes[0], 1.0), Location(lanes[-1], 1.0))
    graph = graph_cache.free_graph(free)
    find_routes(free, Location(lanes[1], 1.0), Location(lanes[-2], 1.0))
    assert graph_cache.free_graph(free) is graph  # built once
    assert graph_cache.drivable_graph(free) is graph  # no obstacle: the cached graph itself
    assert graph.built == frozenset(free.preference)  # the whole drivable area
    lane = next(s for s in lanes if m[s].has("driving") and m[s].length > 40.0)
    area = calculate_drivable_area(m, update_map(m, [lane_obstacle(m, lane, 30.0, 5.0)]), prof)
    with contextlib.suppress(NoRoute):
        find_routes(area, Location(lane, 10.0), Location(lanes[-1], 1.0))
    assert graph_cache.free_graph(area) is graph
    near = graph_cache.drivable_graph(area).built
    assert lane in near and len(near) < 30  # the blocked lane and what touches it
    other = calculate_drivable_area(m, update_map(m, []), profile("paper"))
    find_routes(other, Location(lanes[0], 1.0), Location(lanes[-1], 1.0))
    assert graph_cache.free_graph(other) is not graph  # another profile: another graph


def test_threads_share_the_cache_and_get_the_sequential_answers():
    net, prof = "grid_town", "urban"
    area = _area(net, prof)
    lanes = _lanes(net)
    pairs = [(Location(a, 2.0), Location(b, 5.0)) for a, b in itertools.pairwise(lanes)][:40]

    def answer(pair):
        try:
            return find_routes(area, *pair)
        except NoRoute:
            return None

    expected = [answer(p) for p in pairs]
    got: dict[int, list] = {}

    def work(i: int) -> None:
        got[i] = [answer(p) for p in pairs]

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(got[i] == expected for i in range(4))
    _assert_same_graph(area)


def test_route_data_cached_per_node_never_holds_a_start_weighting():
    """What routes are read from is cached per node on the graph (``CostGraph.rows``), but
    never a search's start, whose moves are re-weighted for it: starting where an earlier route
    passed, and starting again on a start node at another position, give the routes of a map
    loaded afresh (nothing cached) and the reference's costs."""
    net, prof = "grid_town", "urban"
    area = _area(net, prof)
    lanes = _lanes(net)
    m = segment_map(net)
    g = graph_cache.drivable_graph(area)
    ref = oracle(area)

    def afresh(start, target):
        fresh = load_segment_map(NETWORKS / net / "net.net.xml")
        routes = find_routes(calculate_drivable_area(fresh, update_map(fresh, []), area.profile),
                             start, target)  # fmt: skip
        best = min(ref.edge_cost(ref.started(start), r.nodes) for r in routes)
        assert best == pytest.approx(ref.k_shortest(start, target, 1)[0], rel=1e-12)
        return routes

    def successor_at(nodes):  # a middle node left by a successor move
        return next((u for u, v in itertools.pairwise(nodes[1:-1])
                     if g.data[u][v]["move"] == "successor"), None)  # fmt: skip

    for a, b in itertools.product(lanes[:8], lanes[-8:]):
        start, target = Location(a, m[a].length / 2), Location(b, m[b].length / 2)
        try:
            routes = find_routes(area, start, target)
        except NoRoute:
            continue
        middle = successor_at(routes[0].nodes)
        if middle is not None:
            break
    assert middle is not None
    assert routes == afresh(start, target)
    assert middle in g.rows  # cached as a middle node
    inside = Location(middle, m[middle].length / 3)
    assert find_routes(area, inside, target) == afresh(inside, target)
    again = Location(start.segment, m[start.segment].length / 4)  # the start, elsewhere on it
    assert find_routes(area, again, target) == afresh(again, target)
