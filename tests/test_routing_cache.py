"""The fast Phase I path against the networkx reference, on the bundled networks.

``find_routes`` searches a cost graph kept per segment map and profile (plain dicts), with the
request's obstacles and start position applied to copies of the few entries they change. If
that went wrong the routes would still look plausible, so this checks it against what does
not depend on it:

- the graph a request searches is, node by node and move by move, the graph
  ``build_cost_graph`` builds from scratch as a networkx graph for the same drivable area
  (random obstacles, every profile), before and after searches on it;
- the routes equal those searched on that networkx graph (``search_routes``), and without
  the distinct filter their costs are networkx's own Yen (``nx.shortest_simple_paths``) on it;
- the cache is built once per map and profile, an obstacle request builds only a few
  segments, and searches from several threads give the sequential answers.
"""

from __future__ import annotations

import contextlib
import itertools
import threading

import networkx as nx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dcpp_sumo.dcpp import routing
from dcpp_sumo.dcpp.drivable import calculate_drivable_area, lane_obstacle, update_map
from dcpp_sumo.dcpp.routing import Location, NoRoute, build_cost_graph, find_routes, search_routes
from dcpp_sumo.errors import InputError
from dcpp_sumo.network.segments import load_segment_map
from tests.conftest import NETWORKS
from tests.conftest import bundled_map as segment_map
from tests.conftest import bundled_profile as profile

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
    """The searched graph (cached, with the overlay applied) is build_cost_graph's."""
    fast = routing._drivable_graph(area)
    ref = build_cost_graph(area)
    g = ref.graph
    assert set(fast.node) == set(g.nodes)
    for n, attrs in g.nodes(data=True):
        assert fast.node[n] == attrs, n
        assert fast.segment[n] == attrs["segment"]
        assert fast.spans[n] == (round(attrs["s0"], 3), round(attrs["s1"], 3))
        assert (n in fast.special) == (n != attrs["segment"])
        assert fast.params_at.get(n, frozenset()) == attrs["params"]
    ref_edges = {(u, v): d for u, v, d in g.edges(data=True)}
    fast_edges = {(u, v): d for u, nbrs in fast.data.items() for v, d in nbrs.items()}
    assert fast_edges == ref_edges
    assert {(u, v): w for u, nbrs in fast.succ.items() for v, w in nbrs.items()} == {
        e: d["weight"] for e, d in ref_edges.items()
    }
    assert {(u, v): w for v, nbrs in fast.pred.items() for u, w in nbrs.items()} == {
        e: d["weight"] for e, d in ref_edges.items()
    }
    assert {(u, v): t for u, m in fast.transitions.items() for v, t in m.items()} == {
        e: d["transition"] for e, d in ref_edges.items() if d["transition"]
    }
    assert {k: tuple(v) for k, v in fast.pieces.items()} == ref.pieces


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
    ref = build_cost_graph(area)
    try:
        expected = search_routes(ref, start, target)
    except (NoRoute, InputError) as exc:
        with pytest.raises(type(exc)):
            find_routes(area, start, target)
        _assert_same_graph(area)  # nothing left re-weighted
        return
    assert find_routes(area, start, target) == expected
    search = routing.route_search(area, start, target)
    assert list(search.routes) == expected
    _assert_same_graph(area)  # the start's moves are restored in the cached graph
    # the graph the search saw (start node re-weighted) gives the same routes again
    assert search_routes(search.graph, start, target) == expected
    # pure k shortest: networkx's Yen on the reference graph (re-weighted by search_routes)
    pure = find_routes(area, start, target, k=YEN_K, distinct=False)
    source, sink = ref.node_at(start), ref.node_at(target)
    if source == sink:
        assert [r.nodes for r in pure] == [(source,)]
        return
    best = nx.dijkstra_path_length(ref.graph, source, sink)
    yen = []
    for path in itertools.islice(
        nx.shortest_simple_paths(ref.graph, source, sink, "weight"), YEN_K
    ):
        cost = sum(ref.graph[u][v]["weight"] for u, v in itertools.pairwise(path))
        if cost > routing.MAX_COST_RATIO * best + 1e-9:
            break
        yen.append(cost)
    ours = [sum(ref.graph[u][v]["weight"] for u, v in itertools.pairwise(r.nodes)) for r in pure]
    # (routes are ranked by their own cost, which adds the metres into the target node)
    assert sorted(ours) == pytest.approx(yen, rel=1e-12, abs=1e-9)


def test_the_cache_is_built_once_per_map_and_profile(monkeypatch):
    m = load_segment_map(NETWORKS / "grid_town" / "net.net.xml")  # a map of its own
    built: list[int] = []
    parts = routing._parts
    monkeypatch.setattr(routing, "_parts", lambda area, usable: built.append(len(usable)) or
                        parts(area, usable))  # fmt: skip
    prof = profile("urban")
    free = calculate_drivable_area(m, update_map(m, []), prof)
    lanes = _lanes("grid_town")
    find_routes(free, Location(lanes[0], 1.0), Location(lanes[-1], 1.0))
    find_routes(free, Location(lanes[1], 1.0), Location(lanes[-2], 1.0))
    assert len(built) == 1 and built[0] == len(free.preference)  # the whole drivable area
    lane = next(s for s in lanes if m[s].has("driving") and m[s].length > 40.0)
    area = calculate_drivable_area(m, update_map(m, [lane_obstacle(m, lane, 30.0, 5.0)]), prof)
    with contextlib.suppress(NoRoute):
        find_routes(area, Location(lane, 10.0), Location(lanes[-1], 1.0))
    assert len(built) == 2 and built[1] < 30  # the blocked lane and what touches it
    other = calculate_drivable_area(m, update_map(m, []), profile("paper"))
    find_routes(other, Location(lanes[0], 1.0), Location(lanes[-1], 1.0))
    assert len(built) == 3  # another profile: another graph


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
    """What routes are read from is cached per node on the graph (``_Graph.rows``), but never a
    search's start, whose moves are re-weighted for it: starting where an earlier route passed,
    and starting again on a start node at another position, give the reference's routes."""
    net, prof = "grid_town", "urban"
    area = _area(net, prof)
    lanes = _lanes(net)
    m = segment_map(net)
    g = routing._drivable_graph(area)

    def reference(start, target):
        return search_routes(build_cost_graph(area), start, target)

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
    assert routes == reference(start, target)
    assert middle in g.rows  # cached as a middle node
    inside = Location(middle, m[middle].length / 3)
    assert find_routes(area, inside, target) == reference(inside, target)
    again = Location(start.segment, m[start.segment].length / 4)  # the start, elsewhere on it
    assert find_routes(area, again, target) == reference(again, target)
