"""The bundled networks in networks/: up to date with their sources, with the promised features."""

from __future__ import annotations

import importlib.util
import itertools
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from functools import cache
from pathlib import Path

import networkx as nx
import pytest
import sumolib

from dcpp_sumo.network.netconvert import sumo_binary

NETWORKS_DIR = Path(__file__).resolve().parent.parent / "networks"
NAMES = ["urban_street", "two_way_single", "grid_town"]


def _load_build_module():
    spec = importlib.util.spec_from_file_location("networks_build", NETWORKS_DIR / "build.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


build = _load_build_module()


def net_path(name: str) -> Path:
    return NETWORKS_DIR / name / "net.net.xml"


def add_path(name: str) -> Path:
    return NETWORKS_DIR / name / f"{name}.add.xml"


@cache
def net_root(name: str) -> ET.Element:
    return ET.parse(net_path(name)).getroot()


@cache
def sumolib_net(name: str) -> sumolib.net.Net:
    return sumolib.net.readNet(str(net_path(name)), withInternal=True)


def lanes_by_id(name: str) -> dict[str, ET.Element]:
    """Non-internal lanes of the net (edges without a ``function``)."""
    return {
        lane.get("id"): lane
        for edge in net_root(name).iter("edge")
        if edge.get("function") is None
        for lane in edge.iter("lane")
    }


def allows(element: ET.Element, vclass: str) -> bool:
    """Whether a lane / connection element permits ``vclass`` (SUMO allow/disallow semantics)."""
    allow, disallow = element.get("allow"), element.get("disallow")
    if allow is not None:
        return vclass in allow.split() or "all" in allow.split()
    if disallow is not None:
        return vclass not in disallow.split() and "all" not in disallow.split()
    return True


def may_change(lane: ET.Element, direction: str, vclass: str) -> bool:
    """Whether ``vclass`` may change from ``lane`` to the ``direction`` ('Left'/'Right')."""
    value = lane.get(f"change{direction}")
    return value is None or vclass in value.split() or "all" in value.split()


def lane_graph(name: str, vclass: str = "passenger") -> nx.DiGraph:
    """Lanes usable by ``vclass``, linked by connections and by permitted lane changes."""
    graph = nx.DiGraph()
    root = net_root(name)
    for edge in root.iter("edge"):
        if edge.get("function") is not None:
            continue
        lanes = sorted(edge.iter("lane"), key=lambda ln: int(ln.get("index")))
        for lane in lanes:
            if allows(lane, vclass):
                graph.add_node(lane.get("id"))
        for right, left in itertools.pairwise(lanes):
            if allows(right, vclass) and allows(left, vclass):
                if may_change(right, "Left", vclass):
                    graph.add_edge(right.get("id"), left.get("id"))
                if may_change(left, "Right", vclass):
                    graph.add_edge(left.get("id"), right.get("id"))
    lanes = lanes_by_id(name)
    for con in root.iter("connection"):
        if con.get("from").startswith(":") or con.get("to").startswith(":"):
            continue
        src = f"{con.get('from')}_{con.get('fromLane')}"
        dst = f"{con.get('to')}_{con.get('toLane')}"
        if allows(lanes[src], vclass) and allows(lanes[dst], vclass) and allows(con, vclass):
            graph.add_edge(src, dst)
    return graph


def driving_lane_ids(name: str) -> list[str]:
    return [lid for lid, lane in lanes_by_id(name).items() if allows(lane, "passenger")]


# --- build script -------------------------------------------------------------------------------


def test_committed_nets_are_up_to_date():
    assert build.check_networks() == []


def test_build_script_covers_the_bundled_networks():
    assert sorted(build.network_names()) == sorted(NAMES)
    for name in NAMES:
        opts = build.NETWORK_OPTIONS[name]
        assert opts["--sidewalks.guess"] == "false"
        assert opts["--opposites.guess"] == "true"
        assert opts["--default.lanewidth"] == "3.2"


def test_build_is_reproducible_and_check_detects_stale(tmp_path, monkeypatch):
    # a private copy of the networks folder, so the committed files stay untouched
    copy = tmp_path / "networks"
    for name in NAMES:
        shutil.copytree(NETWORKS_DIR / name, copy / name)
    monkeypatch.setattr(build, "NETWORKS_DIR", copy)
    first = build.build_network("two_way_single", tmp_path / "a").read_bytes()
    second = build.build_network("two_way_single", tmp_path / "b").read_bytes()
    assert first == second
    assert b"generated on" not in first  # the timestamp is removed
    assert build.check_networks(["two_way_single"]) == []
    types = copy / "two_way_single" / "two_way_single.typ.xml"
    types.write_text(types.read_text().replace('speed="13.89"', 'speed="12.00"'))
    assert build.check_networks(["two_way_single"]) == ["two_way_single"]
    (copy / "urban_street" / "net.net.xml").unlink()
    assert build.check_networks(["urban_street"]) == ["urban_street"]


# --- every network ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_net_loads_and_additionals_fit(name):
    net = sumolib_net(name)
    assert net.getEdges(), f"{name}: no edges"
    stops = ET.parse(add_path(name)).getroot()
    elements = [el for el in stops if el.tag in ("busStop", "parkingArea")]
    assert {el.tag for el in elements} == {"busStop", "parkingArea"}
    for el in elements:
        lane = net.getLane(el.get("lane"))  # raises if the lane does not exist
        start, end = float(el.get("startPos")), float(el.get("endPos"))
        assert 0 <= start < end <= lane.getLength(), f"{el.get('id')} outside {lane.getID()}"
        if el.tag == "busStop":
            assert lane.allows("bus"), el.get("id")
        else:
            assert lane.allows("passenger"), el.get("id")


@pytest.mark.parametrize("name", NAMES)
def test_sumo_loads_net_with_additionals(name):
    proc = subprocess.run(
        [
            str(sumo_binary("sumo")),
            "-n",
            str(net_path(name)),
            "-a",
            str(add_path(name)),
            "--end",
            "10",
            "--no-step-log",
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Error" not in proc.stderr and "Warning" not in proc.stderr, proc.stderr


@pytest.mark.parametrize("name", NAMES)
def test_sidewalks_are_pedestrian_only_and_driving_lanes_car_only(name):
    for edge in net_root(name).iter("edge"):
        if edge.get("function") is not None:
            continue
        lanes = {int(ln.get("index")): ln for ln in edge.iter("lane")}
        assert lanes[0].get("allow") == "pedestrian", edge.get("id")
        assert float(lanes[0].get("width")) == pytest.approx(2.0)
        for index, lane in lanes.items():
            if index > 0:
                assert not allows(lane, "pedestrian"), lane.get("id")
                assert float(lane.get("width")) == pytest.approx(3.2), lane.get("id")


@pytest.mark.parametrize("name", NAMES)
def test_every_driving_lane_reachable_for_passenger_cars(name):
    """Lanes a passenger car can use form one strongly connected lane graph."""
    graph = lane_graph(name)
    if name == "grid_town":
        assert nx.is_strongly_connected(graph)
        return
    # the street networks end in dead ends at the stubs: check through-routes instead
    for src, dst in [("Wstub_1", "Estub_1"), ("-Estub_1", "-Wstub_1")]:
        assert nx.has_path(graph, src, dst), f"{src} -> {dst}"
    # every driving lane lies on a route from an entry (edge out of a dead end) to an exit
    net = sumolib_net(name)
    entries, exits = set(), set()
    for edge in net.getEdges(withInternal=False):
        lane_ids = {ln.getID() for ln in edge.getLanes() if ln.allows("passenger")}
        if edge.getFromNode().getType() == "dead_end":
            entries |= lane_ids
        if edge.getToNode().getType() == "dead_end":
            exits |= lane_ids
    assert len(entries) >= 6 and len(exits) >= 6
    for lane in driving_lane_ids(name):
        assert any(nx.has_path(graph, src, lane) for src in entries), f"{lane}: unreachable"
        assert any(nx.has_path(graph, lane, dst) for dst in exits), f"{lane}: no way out"


# --- urban_street -------------------------------------------------------------------------------


def test_urban_street_solid_line_on_E0_dashed_on_E2():
    lanes = lanes_by_id("urban_street")
    assert lanes["E0_1"].get("changeLeft") == "authority"
    assert lanes["E0_2"].get("changeRight") == "authority"
    assert not may_change(lanes["E0_1"], "Left", "passenger")
    assert not may_change(lanes["E0_2"], "Right", "passenger")
    assert may_change(lanes["E0_1"], "Left", "authority")
    restricted = [
        lid
        for lid, lane in lanes.items()
        if not may_change(lane, "Left", "passenger") or not may_change(lane, "Right", "passenger")
    ]
    assert sorted(restricted) == ["E0_1", "E0_2"]
    graph = lane_graph("urban_street")
    assert not graph.has_edge("E0_1", "E0_2") and not graph.has_edge("E0_2", "E0_1")
    assert graph.has_edge("E2_1", "E2_2") and graph.has_edge("E2_2", "E2_1")
    # behind the solid line, both lanes still lead through J1 onto E1
    assert graph.has_edge("E0_1", "E1_2") and graph.has_edge("E0_2", "E1_3")


def test_urban_street_lane_layout():
    net = sumolib_net("urban_street")
    assert [ln.getPermissions() for ln in net.getEdge("E1").getLanes()][:2] == [
        {"pedestrian"},
        {"bus"},
    ]
    bus_only = [
        lid for lid, lane in lanes_by_id("urban_street").items() if lane.get("allow") == "bus"
    ]
    assert bus_only == ["E1_1"]
    for eid, n_lanes in {"E0": 3, "E1": 4, "E2": 3, "-E0": 2, "-E1": 2, "-E2": 2}.items():
        edge = net.getEdge(eid)
        assert edge.getLaneNumber() == n_lanes, eid
        assert edge.getLane(0).getPermissions() == {"pedestrian"}, eid  # sidewalks both sides
    # eastbound sidewalk south of the street, westbound sidewalk north of it
    assert net.getLane("E0_0").getShape()[0][1] < 0 < net.getLane("-E0_0").getShape()[0][1]
    # main street spans x = 0 .. 400 along y = 0
    assert net.getNode("W").getCoord() == pytest.approx((0.0, 0.0))
    assert net.getNode("E").getCoord() == pytest.approx((400.0, 0.0))


def test_urban_street_stops():
    stops = {el.get("id"): el for el in ET.parse(add_path("urban_street")).getroot()}
    assert stops["bs_E1"].tag == "busStop" and stops["bs_E1"].get("lane") == "E1_1"
    assert stops["pa_E2"].tag == "parkingArea" and stops["pa_E2"].get("lane") == "E2_1"
    assert stops["pa_E2"].get("onRoad") == "false"


def test_urban_street_passenger_route():
    net = sumolib_net("urban_street")
    for src, dst, via in [("Wstub", "Estub", "E1"), ("-Estub", "-Wstub", "-E1")]:
        path, _cost = net.getShortestPath(net.getEdge(src), net.getEdge(dst), vClass="passenger")
        assert path is not None, f"{src} -> {dst}"
        assert via in [e.getID() for e in path]


# --- neighbours (opposite lanes) ----------------------------------------------------------------


def neigh_pairs(name: str) -> dict[str, str]:
    return {
        lane.get("id"): neigh.get("lane")
        for lane in lanes_by_id(name).values()
        for neigh in lane.iter("neigh")
    }


@pytest.mark.parametrize("name", ["two_way_single", "grid_town", "urban_street"])
def test_leftmost_driving_lanes_have_opposite_neighbours(name):
    net = sumolib_net(name)
    pairs = neigh_pairs(name)
    for edge in net.getEdges(withInternal=False):
        leftmost = edge.getLanes()[-1]
        assert leftmost.getID() in pairs, f"{name}: no <neigh> for {leftmost.getID()}"
        opposite = net.getLane(pairs[leftmost.getID()])
        assert opposite.getEdge().getFromNode() == edge.getToNode()
        assert opposite.getEdge().getToNode() == edge.getFromNode()
        assert pairs[opposite.getID()] == leftmost.getID()


def test_grid_town_pairs_no_junction_lanes_as_opposites():
    # SUMO's drivers would overtake through junctions and change back inside them (collisions)
    internal = [
        lane.get("id")
        for edge in net_root("grid_town").iter("edge")
        if edge.get("function") == "internal"
        for lane in edge.iter("lane")
        if lane.find("neigh") is not None
    ]
    assert not internal, f"internal lanes with <neigh>: {internal[:5]}"


def test_two_way_single_main_street():
    net = sumolib_net("two_way_single")
    assert neigh_pairs("two_way_single")["E0_1"] == "-E0_1"
    for eid in ("E0", "-E0"):
        lanes = net.getEdge(eid).getLanes()
        assert [ln.getPermissions() == {"pedestrian"} for ln in lanes] == [True, False]
        assert lanes[1].getWidth() == pytest.approx(3.2)
    assert net.getEdge("E0").getLength() > 250


# --- grid_town ----------------------------------------------------------------------------------


def test_grid_town_shortest_paths_between_all_pairs():
    net = sumolib_net("grid_town")
    edges = sorted(
        (e for e in net.getEdges(withInternal=False) if e.allows("passenger")),
        key=lambda e: e.getID(),
    )
    assert len(edges) == 48
    missing = [
        (a.getID(), b.getID())
        for a, b in itertools.permutations(edges, 2)
        if net.getShortestPath(a, b, vClass="passenger")[0] is None
    ]
    assert missing == []


def test_grid_town_traffic_lights_and_bus_lanes():
    root = net_root("grid_town")
    tls = {tl.get("id") for tl in root.iter("tlLogic")}
    assert tls == {"B1", "B2", "C1", "C2"}
    types = {j.get("id"): j.get("type") for j in root.iter("junction")}
    assert all(types[t] == "traffic_light" for t in tls)
    bus_lanes = sorted(
        lid for lid, lane in lanes_by_id("grid_town").items() if lane.get("allow") == "bus"
    )
    assert len(bus_lanes) == 12  # row 1 and column C, both directions
    assert "A1B1_1" in bus_lanes and "C0C1_1" in bus_lanes
    net = sumolib_net("grid_town")
    for lid in bus_lanes:  # next to every bus lane a lane for everybody else
        assert net.getLane(lid[:-1] + "2").allows("passenger")
