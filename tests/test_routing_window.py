"""Phase I is exact at any distance: the routes are the whole graph's.

Phase I once searched a window around start and target; it now searches the whole drivable
area's graph (cached per map and profile). These are the cases a window got wrong:

- a hand-made net (built with netconvert) where the first window around start and target cuts
  the only route (the old result: zero candidates) and hides a shorter route behind a lane
  whose SUMO length is far longer than its geometry;
- the shared real networks (slow): seeded random pairs near and far and DCPP-like requests,
  nominal and urban profiles: the same outcome, costs and nodes as a search of the whole graph
  built from scratch with networkx.
"""

from __future__ import annotations

import dataclasses

import pytest

from dcpp_sumo.dcpp import odd, routing
from dcpp_sumo.dcpp.drivable import calculate_drivable_area, lane_obstacle, update_map
from dcpp_sumo.dcpp.routing import (
    Location,
    NoRoute,
    build_cost_graph,
    find_routes,
    route_search,
    search_routes,
    window_around,
)
from dcpp_sumo.network.netconvert import run_netconvert
from dcpp_sumo.network.segments import load_segment_map
from tests import window_pairs
from tests.conftest import NETWORKS, SHARED_NETWORKS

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


def test_the_first_window_cuts_the_only_route(loop_map, nominal_area):
    start, target = Location("east_0", 10.0), Location("west_0", 690.0)
    first = build_cost_graph(nominal_area, window_around(nominal_area, start, target))
    assert "turn_0" not in first.graph
    with pytest.raises(NoRoute):  # what Phase I used to answer
        search_routes(first, start, target)
    search = route_search(nominal_area, start, target)
    assert "turn_0" in search.graph.graph
    (route,) = search.routes[:1]
    assert "turn_0" in route.segments
    # w1 = 1, w2 = 0: the metres from 10 m on east to 690 m on west, junction lanes included
    assert route.cost == pytest.approx(_lengths(loop_map, route) - 10.0 - 10.0, abs=1e-6)
    assert find_routes(nominal_area, start, target) == list(search.routes)


def test_a_long_lane_inside_the_window_does_not_hide_a_shorter_detour(loop_map, nominal_area):
    start, target = Location("in_0", 10.0), Location("out_0", 40.0)
    first = build_cost_graph(nominal_area, window_around(nominal_area, start, target))
    old = search_routes(first, start, target, k=1)[0]
    assert "slow_0" in old.segments and "across_0" not in first.graph
    best = find_routes(nominal_area, start, target, k=1)[0]
    assert "across_0" in best.segments and "slow_0" not in best.segments
    assert best.cost < old.cost - 1000.0
    whole = search_routes(build_cost_graph(nominal_area), start, target, k=2)
    assert find_routes(nominal_area, start, target, k=2) == whole
    assert [r.cost for r in whole] == pytest.approx(sorted(r.cost for r in whole))


def test_an_obstacle_request_builds_only_what_it_blocks(loop_map, nominal_area, monkeypatch):
    """The whole graph is cached: an obstacle on the one-lane road (no sidewalk, no off-road
    strips) builds the blocked lane and its neighbours only, and proves there is no bypass."""
    m = loop_map
    profile = odd.load_profile(PROFILES / "urban.toml")
    find_routes(  # the cached graph of the map and profile
        calculate_drivable_area(m, update_map(m, []), profile),
        Location("east_0", 10.0),
        Location("east_0", 100.0),
    )
    built = []
    parts = routing._parts
    monkeypatch.setattr(routing, "_parts", lambda *a: built.append(a[1]) or parts(*a))
    overlay = update_map(m, [lane_obstacle(m, "east_0", 300.0, 5.0)])
    area = calculate_drivable_area(m, overlay, profile)
    start = Location("east_0", overlay.blocked["east_0"][0] - 2.0)
    with pytest.raises(NoRoute):
        route_search(area, start, Location("east_0", 330.0))
    assert len(built) == 1 and "east_0" in built[0] and len(built[0]) <= 4


def test_w1_zero_is_the_whole_graphs(loop_map):
    """No weight on distance (what once left a window unsized): still the whole graph's."""
    profile = dataclasses.replace(odd.load_profile(PROFILES / "nominal.toml"), w1=0.0)
    area = calculate_drivable_area(loop_map, update_map(loop_map, []), profile)
    start, target = Location("in_0", 10.0), Location("out_0", 40.0)
    whole = search_routes(build_cost_graph(area), start, target)
    assert [r.cost for r in find_routes(area, start, target)] == pytest.approx(
        [r.cost for r in whole]
    )


# --- the shared real networks ---------------------------------------------------------------

PAIRS_PER_KIND = 12  # per net, profile and kind (benchmarks/bench_phase1_exact.py runs 200+)


@pytest.mark.slow
@pytest.mark.parametrize("profile_name", ["nominal", "urban"])
@pytest.mark.parametrize("name", list(window_pairs.NETS))
def test_windowed_routes_are_the_whole_graphs(name, profile_name):
    if not (SHARED_NETWORKS / window_pairs.NETS[name]).exists():
        pytest.skip(f"real network {window_pairs.NETS[name]} not found under {SHARED_NETWORKS}")
    problems, compared, kinds = [], 0, set()
    for kind in window_pairs.KINDS:
        for pair in window_pairs.pairs(name, profile_name, kind, PAIRS_PER_KIND, seed=7):
            result = window_pairs.compare(pair)
            if result is None:
                continue
            compared += 1
            kinds.add(kind)
            problems += [f"{pair.label}: {p}" for p in result.problems]
    assert compared >= 2 * PAIRS_PER_KIND and kinds == set(window_pairs.KINDS)
    assert not problems, f"{len(problems)} of {compared} pairs differ:\n" + "\n".join(problems)


@pytest.mark.slow
def test_cli_routes_far_along_the_road_on_a_real_city(capsys):
    """53 m apart in a straight line, 580 m by road on Doerpfeldstr: the single 150 m window
    answered "Zero candidates found"; now the route is SUMO's."""
    import json

    import sumolib

    from dcpp_sumo import cli

    path = SHARED_NETWORKS / window_pairs.NETS["doerpfeldstr"]
    if not path.exists():
        pytest.skip(f"real network {path.name} not found under {SHARED_NETWORKS}")
    start, target = Location("-23788323_1", 34.78), Location("178028204#1_2", 59.83)
    area = window_pairs.free_area("doerpfeldstr", "nominal")
    first = build_cost_graph(area, window_around(area, start, target))
    with pytest.raises(NoRoute):
        search_routes(first, start, target, k=1)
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
