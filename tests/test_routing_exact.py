"""Phase I is exact at any distance: the routes are the whole graph's.

Phase I once searched a window around start and target; it searches the whole drivable area's
graph (cached per map and profile). These are the cases a window got wrong, checked against
the tests' own reference graph (``tests/cost_graph_oracle.py``):

- a hand-made net (built with netconvert) where a window around start and target cuts the only
  route (the old result: zero candidates) and hides a shorter route behind a lane whose SUMO
  length is far longer than its geometry;
- the shared real networks (slow): seeded random pairs near and far and DCPP-like requests,
  nominal and urban profiles: the same outcome as networkx on the reference graph, the best
  route its Dijkstra's, every route costing what the reference says.
"""

from __future__ import annotations

import dataclasses

import pytest

from dcpp_sumo.dcpp import graph_cache, odd
from dcpp_sumo.dcpp.drivable import calculate_drivable_area, lane_obstacle, update_map
from dcpp_sumo.dcpp.routing import Location, NoRoute, find_routes, route_search
from dcpp_sumo.network.netconvert import run_netconvert
from dcpp_sumo.network.segments import load_segment_map
from tests import phase1_pairs
from tests.conftest import NETWORKS, SHARED_NETWORKS
from tests.cost_graph_oracle import oracle

PROFILES = NETWORKS.parent / "odd_profiles"

# A U-turn loop: "east" 700 m out, "turn" 40 m up, "west" 700 m back. Start near the start of
# east, target near the end of west: 40 m apart, 1,400 m by road. And a lane "slow" from P to
# Q, 40 m long on the map but 3,000 m for SUMO (length="3000"), beside a 1,240 m detour.
NODES = {
    "A": (0, 0), "B": (700, 0), "C": (700, 40), "D": (0, 40),
    "O": (-50, 400), "P": (0, 400), "Q": (0, 440), "T": (-50, 440), "R": (600, 400),
    "S": (600, 440),
}  # fmt: skip
EDGES = """<edges>
  <edge id="east" from="A" to="B" numLanes="1" speed="13.89"/>
  <edge id="turn" from="B" to="C" numLanes="1" speed="13.89"/>
  <edge id="west" from="C" to="D" numLanes="1" speed="13.89"/>
  <edge id="in" from="O" to="P" numLanes="1" speed="13.89"/>
  <edge id="slow" from="P" to="Q" numLanes="1" speed="13.89" length="3000"/>
  <edge id="out" from="Q" to="T" numLanes="1" speed="13.89"/>
  <edge id="away" from="P" to="R" numLanes="1" speed="13.89"/>
  <edge id="across" from="R" to="S" numLanes="1" speed="13.89"/>
  <edge id="back" from="S" to="Q" numLanes="1" speed="13.89"/>
</edges>
"""


@pytest.fixture(scope="module")
def loop_map(tmp_path_factory):
    directory = tmp_path_factory.mktemp("loop")
    rows = "".join(f'  <node id="{n}" x="{x}" y="{y}"/>\n' for n, (x, y) in NODES.items())
    (directory / "l.nod.xml").write_text(f"<nodes>\n{rows}</nodes>\n")
    (directory / "l.edg.xml").write_text(EDGES)
    args = ["--node-files", "l.nod.xml", "--edge-files", "l.edg.xml", "-o", "l.net.xml",
            "--no-turnarounds", "true", "--offset.disable-normalization", "true"]  # fmt: skip
    run_netconvert(args, cwd=directory)
    return load_segment_map(directory / "l.net.xml", off_road_width=0)


@pytest.fixture
def nominal_area(loop_map):
    profile = dataclasses.replace(odd.load_profile(PROFILES / "nominal.toml"), w2=0.0)
    return calculate_drivable_area(loop_map, update_map(loop_map, []), profile)


def _lengths(m, route) -> float:
    return sum(m[s].length for s in route.segments)


def _best(area, start, target) -> float:
    """The reference's cheapest route cost from ``start`` to ``target``."""
    ref = oracle(area)
    (edges,) = ref.k_shortest(start, target, 1)
    route = find_routes(area, start, target, k=1)[0]
    assert ref.edge_cost(ref.started(start), route.nodes) == pytest.approx(edges, rel=1e-12)
    return ref.route_cost(ref.started(start), route)


def test_the_only_route_goes_round_the_u_turn(loop_map, nominal_area):
    """40 m apart, 1,400 m by road: a window around the two (150 m) held no route."""
    start, target = Location("east_0", 10.0), Location("west_0", 690.0)
    search = route_search(nominal_area, start, target)
    assert "turn_0" in search.graph.node
    route = search.routes[0]
    assert "turn_0" in route.segments
    # w1 = 1, w2 = 0: the metres from 10 m on east to 690 m on west, junction lanes included
    assert route.cost == pytest.approx(_lengths(loop_map, route) - 10.0 - 10.0, abs=1e-6)
    assert route.cost == pytest.approx(_best(nominal_area, start, target), abs=2e-3)
    assert find_routes(nominal_area, start, target) == list(search.routes)


def test_a_long_lane_does_not_hide_a_shorter_detour(loop_map, nominal_area):
    """``slow`` is 40 m on the map and 3,000 m for SUMO: the 1,240 m detour is the best."""
    start, target = Location("in_0", 10.0), Location("out_0", 40.0)
    best = find_routes(nominal_area, start, target, k=1)[0]
    assert "across_0" in best.segments and "slow_0" not in best.segments
    assert best.cost == pytest.approx(_best(nominal_area, start, target), abs=2e-3)
    two = find_routes(nominal_area, start, target, k=2)
    assert [r.cost for r in two] == sorted(r.cost for r in two)
    assert "slow_0" in two[1].segments and two[1].cost > best.cost + 1000.0


def test_an_obstacle_request_builds_only_what_it_blocks(loop_map):
    """The whole graph is cached: an obstacle on the one-lane road (no sidewalk, no off-road
    strips) builds the blocked lane and its neighbours only, and proves there is no bypass."""
    m = loop_map
    profile = odd.load_profile(PROFILES / "urban.toml")
    free = calculate_drivable_area(m, update_map(m, []), profile)
    find_routes(free, Location("east_0", 10.0), Location("east_0", 100.0))
    overlay = update_map(m, [lane_obstacle(m, "east_0", 300.0, 5.0)])
    area = calculate_drivable_area(m, overlay, profile)
    start = Location("east_0", overlay.blocked["east_0"][0] - 2.0)
    with pytest.raises(NoRoute):
        route_search(area, start, Location("east_0", 330.0))
    assert graph_cache.free_graph(area) is graph_cache.free_graph(free)
    built = graph_cache.drivable_graph(area).built
    assert "east_0" in built and len(built) <= 4
    assert oracle(area).k_shortest(start, Location("east_0", 330.0), 1) is None


def test_w1_zero_is_the_whole_graphs(loop_map):
    """No weight on distance (what once left a window unsized): still the whole graph's."""
    profile = dataclasses.replace(odd.load_profile(PROFILES / "nominal.toml"), w1=0.0)
    area = calculate_drivable_area(loop_map, update_map(loop_map, []), profile)
    start, target = Location("in_0", 10.0), Location("out_0", 40.0)
    best = find_routes(area, start, target)[0]
    assert best.cost == pytest.approx(_best(area, start, target), abs=2e-3)


# --- the shared real networks ---------------------------------------------------------------

PAIRS_PER_KIND = 12  # per net, profile and kind (benchmarks/bench_phase1_exact.py runs 200+)


@pytest.mark.slow
@pytest.mark.parametrize("profile_name", ["nominal", "urban"])
@pytest.mark.parametrize("name", list(phase1_pairs.NETS))
def test_routes_are_the_whole_graphs(name, profile_name):
    if not (SHARED_NETWORKS / phase1_pairs.NETS[name]).exists():
        pytest.skip(f"real network {phase1_pairs.NETS[name]} not found under {SHARED_NETWORKS}")
    problems, compared, kinds = [], 0, set()
    for kind in phase1_pairs.KINDS:
        for pair in phase1_pairs.pairs(name, profile_name, kind, PAIRS_PER_KIND, seed=7):
            result = phase1_pairs.compare(pair)
            if result is None:
                continue
            compared += 1
            kinds.add(kind)
            problems += [f"{pair.label}: {p}" for p in result.problems]
    assert compared >= 2 * PAIRS_PER_KIND and kinds == set(phase1_pairs.KINDS)
    assert not problems, f"{len(problems)} of {compared} pairs differ:\n" + "\n".join(problems)


@pytest.mark.slow
def test_cli_routes_far_along_the_road_on_a_real_city(capsys):
    """53 m apart in a straight line, 580 m by road on Doerpfeldstr (a 150 m window around the
    two answered "Zero candidates found"): the route is SUMO's."""
    import json

    import sumolib

    from dcpp_sumo import cli

    path = SHARED_NETWORKS / phase1_pairs.NETS["doerpfeldstr"]
    if not path.exists():
        pytest.skip(f"real network {path.name} not found under {SHARED_NETWORKS}")
    start, target = Location("-23788323_1", 34.78), Location("178028204#1_2", 59.83)
    area = phase1_pairs.free_area("doerpfeldstr", "nominal")
    code = cli.main(
        ["routes", "--net", str(path), "--odd", str(PROFILES / "nominal.toml"), "--json",
         f"--from={start.segment}:{start.pos}", f"--to={target.segment}:{target.pos}"]
    )  # fmt: skip
    result = json.loads(capsys.readouterr().out)
    assert code == 0 and result["routes"]  # the route the first window cut off
    net = sumolib.net.readNet(str(path), withInternal=True)
    m = area.segment_map
    edges, length = net.getShortestPath(
        net.getEdge(m[start.segment].edge), net.getEdge(m[target.segment].edge),
        vClass="passenger", withInternal=True, fromPos=start.pos, toPos=target.pos,
    )  # fmt: skip
    best = result["routes"][0]
    assert best["distance_m"] == pytest.approx(length, abs=0.5)
    ours = [m[s].edge for s in best["segments"] if not s.startswith(":")]
    assert list(dict.fromkeys(ours)) == [e.getID() for e in edges if e.getFunction() == ""]
