"""Lanelet2 export: round trips through the real lanelet2 (load, routing graph), no mocks."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon

lanelet2 = pytest.importorskip("lanelet2")
from lanelet2 import routing, traffic_rules  # noqa: E402

from dcpp_sumo.errors import InputError  # noqa: E402
from dcpp_sumo.network.lanelet2_export import DEFAULT_ORIGIN, Lanelet2Export, export_lanelet2  # noqa: E402
from dcpp_sumo.network.lanelet2_tags import (  # noqa: E402
    AREA_SUBTYPE,
    is_walking_area,
    lanelet_subtype,
    participant_tags,
)
from dcpp_sumo.network.netconvert import run_netconvert  # noqa: E402
from dcpp_sumo.network.segments import Segment, SegmentMap, load_segment_map  # noqa: E402
from tests import attribute_nets  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared" / "networks"
REAL_NETS = [
    "carla-town03/Town03.net.xml",
    "bologna/acosta/acosta_buslanes.net.xml",
    "bologna/acosta_persontrips/acosta_peds.net.xml",
    "Doerpfeldstr/net.net.xml.gz",
    "TAVF-Hamburg/network.net.xml.gz",
]

# Lane changes (lane 0 → 1 / lane 1 → 0): e0 no/yes, e1 yes/yes, e2 yes/no, e3 no/no.
# n1, n2 and n3 are kinks, so the junction lanes bend.
EDGES = """<edges>
  <edge id="e0" from="n0" to="n1" numLanes="2" speed="13.89">
    <lane index="0" changeLeft="authority"/>
  </edge>
  <edge id="e1" from="n1" to="n2" numLanes="2" speed="13.89"/>
  <edge id="e2" from="n2" to="n3" numLanes="2" speed="8.33">
    <lane index="1" changeRight="authority"/>
  </edge>
  <edge id="e3" from="n3" to="n4" numLanes="2" speed="8.33">
    <lane index="0" changeLeft="authority"/>
    <lane index="1" changeRight="authority"/>
  </edge>
</edges>
"""
LINE_SUBTYPE = {"e0": "dashed_solid", "e1": "dashed", "e2": "solid_dashed", "e3": "solid"}
NODES_XY = [(0, 0), (100, 0), (180, 60), (280, 60), (360, 0)]  # [m]
NODES_GEO = [(8.400, 49.0), (8.401, 49.0), (8.402, 49.0005), (8.403, 49.0005), (8.404, 49.0)]
ADDITIONAL = """<additional>
  <parkingArea id="pa0" lane="e1_0" startPos="10" endPos="40"/>
  <busStop id="bs0" lane="e2_1" startPos="20" endPos="45"/>
</additional>
"""


def _build_tiny(directory: Path, geo: bool) -> Path:
    """A four-edge, two-lane net; ``geo``: nodes in lon/lat, projected to UTM."""
    directory.mkdir(parents=True, exist_ok=True)
    nodes = NODES_GEO if geo else NODES_XY
    rows = "".join(f'  <node id="n{i}" x="{x}" y="{y}"/>\n' for i, (x, y) in enumerate(nodes))
    (directory / "t.nod.xml").write_text(f"<nodes>\n{rows}</nodes>\n")
    (directory / "t.edg.xml").write_text(EDGES)
    args = ["--node-files", "t.nod.xml", "--edge-files", "t.edg.xml", "-o", "t.net.xml",
            "--no-turnarounds", "true"]  # fmt: skip
    args += ["--proj.utm", "true"] if geo else ["--offset.disable-normalization", "true"]
    run_netconvert(args, cwd=directory)
    (directory / "t.add.xml").write_text(ADDITIONAL)
    return directory / "t.net.xml"


def _export_tiny(tmp_path_factory, geo: bool) -> tuple[SegmentMap, Lanelet2Export]:
    directory = tmp_path_factory.mktemp("geo" if geo else "plain")
    net = _build_tiny(directory, geo=geo)
    segment_map = load_segment_map(net, additional=[directory / "t.add.xml"])
    assert (segment_map.projection is not None) is geo
    return segment_map, export_lanelet2(segment_map, directory / "map.osm")


@pytest.fixture(scope="module")
def tiny_plain(tmp_path_factory) -> tuple[SegmentMap, Lanelet2Export]:
    """The tiny net in plain XY (no projection) and its export."""
    return _export_tiny(tmp_path_factory, geo=False)


@pytest.fixture(scope="module")
def tiny_geo(tmp_path_factory) -> tuple[SegmentMap, Lanelet2Export]:
    """The tiny net built from lon/lat nodes (UTM projection) and its export."""
    return _export_tiny(tmp_path_factory, geo=True)


@pytest.fixture(params=["tiny_plain", "tiny_geo"])
def tiny(request) -> tuple[SegmentMap, Lanelet2Export]:
    return request.getfixturevalue(request.param)


def _load(export: Lanelet2Export):
    """Load the written map; fail on any lanelet2 parser error or re-oriented bound."""
    lanelet_map, errors = lanelet2.io.loadRobust(str(export.path), export.projector())
    assert list(errors) == []
    flipped = {
        ll.attributes["sumo:id"]
        for ll in lanelet_map.laneletLayer
        if ll.leftBound.inverted() or ll.rightBound.inverted()
    }
    assert flipped == set(export.misaligned)
    return lanelet_map


def _vehicle_graph(lanelet_map):
    rules = traffic_rules.create(
        traffic_rules.Locations.Germany, traffic_rules.Participants.Vehicle
    )
    graph = routing.RoutingGraph(lanelet_map, rules)
    assert list(graph.checkValidity(False)) == []
    return graph


def _by_sumo_id(lanelet_map) -> dict[str, object]:
    return {ll.attributes["sumo:id"]: ll for ll in lanelet_map.laneletLayer}


def _exported_lanes(segment_map: SegmentMap) -> list[Segment]:
    return [s for s in segment_map if s.kind == "lane" and not is_walking_area(s)]


def _node_lonlat(path: Path) -> dict[int, tuple[float, float]]:
    root = ET.parse(path).getroot()
    return {int(n.get("id")): (float(n.get("lon")), float(n.get("lat"))) for n in root.iter("node")}


def _id(ll) -> int | None:
    return None if ll is None else ll.id


# --- tiny net: known answers -------------------------------------------------------------


def test_tiny_round_trip_counts_and_tags(tiny):
    segment_map, export = tiny
    lanelet_map = _load(export)
    lanes = _exported_lanes(segment_map)
    assert export.n_lanelets == len(lanes) == len(lanelet_map.laneletLayer) == 14
    assert export.unlinked == export.unshared == export.misaligned == ()
    by_id = _by_sumo_id(lanelet_map)
    assert set(by_id) == {s.id for s in lanes}
    for seg in lanes:
        ll = by_id[seg.id]
        assert ll.id == export.lanelet_ids[seg.id]
        assert ll.attributes["subtype"] == "road"
        assert ll.attributes["type"] == "lanelet"
        assert ll.attributes["one_way"] == "yes"
        assert ll.attributes["sumo:edge"] == seg.edge
    assert by_id["e0_0"].attributes["speed_limit"] == "50 km/h"
    assert by_id["e2_0"].attributes["speed_limit"] == "30 km/h"
    subtypes = {a.attributes["sumo:id"]: a.attributes["subtype"] for a in lanelet_map.areaLayer}
    assert subtypes["parkingArea:pa0"] == "parking"
    assert subtypes["busStop:bs0"] == "bus_stop"
    n_off_road = len(segment_map.with_attribute("off_road"))
    assert n_off_road > 0
    assert export.n_areas == len(lanelet_map.areaLayer) == 2 + n_off_road
    assert {a.id for a in lanelet_map.areaLayer} == set(export.area_ids.values())


def test_tiny_without_off_road(tiny_plain, tmp_path):
    export = export_lanelet2(tiny_plain[0], tmp_path / "map.osm", include_off_road=False)
    kinds = {a.attributes["sumo:kind"] for a in _load(export).areaLayer}
    assert kinds == {"parking_area", "bus_stop"}


def test_tiny_line_subtypes(tiny):
    _, export = tiny
    by_id = _by_sumo_id(_load(export))
    for edge, subtype in LINE_SUBTYPE.items():
        lo, hi = by_id[f"{edge}_0"], by_id[f"{edge}_1"]
        assert lo.leftBound.id == hi.rightBound.id  # one shared line
        assert lo.leftBound.attributes["subtype"] == subtype
        assert lo.rightBound.attributes["subtype"] == "solid"
    assert by_id[":n1_0_0"].rightBound.attributes["type"] == "virtual"


def test_tiny_lane_changes_follow_change_left_right(tiny):
    _, export = tiny
    lanelet_map = _load(export)
    graph = _vehicle_graph(lanelet_map)
    ll = _by_sumo_id(lanelet_map)
    # e0: lane 0 may not change left (changeLeft="authority"), lane 1 may change right
    assert graph.left(ll["e0_0"]) is None
    assert _id(graph.adjacentLeft(ll["e0_0"])) == ll["e0_1"].id
    assert _id(graph.right(ll["e0_1"])) == ll["e0_0"].id
    # e1: dashed
    assert _id(graph.left(ll["e1_0"])) == ll["e1_1"].id
    assert _id(graph.right(ll["e1_1"])) == ll["e1_0"].id
    # e2: lane 1 may not change right (changeRight="authority"), lane 0 may change left
    assert _id(graph.left(ll["e2_0"])) == ll["e2_1"].id
    assert graph.right(ll["e2_1"]) is None
    assert _id(graph.adjacentRight(ll["e2_1"])) == ll["e2_0"].id
    # e3: solid in both directions
    assert graph.left(ll["e3_0"]) is None and graph.right(ll["e3_1"]) is None
    assert _id(graph.adjacentLeft(ll["e3_0"])) == ll["e3_1"].id
    assert _id(graph.adjacentRight(ll["e3_1"])) == ll["e3_0"].id


def test_tiny_successors_through_junction(tiny):
    segment_map, export = tiny
    lanelet_map = _load(export)
    graph = _vehicle_graph(lanelet_map)
    ll = _by_sumo_id(lanelet_map)
    for lane in ("0", "1"):
        (junction,) = segment_map.successors[f"e0_{lane}"]
        assert junction.startswith(":n1_")
        assert [x.id for x in graph.following(ll[f"e0_{lane}"])] == [ll[junction].id]
        assert ll[f"e1_{lane}"].id in [x.id for x in graph.following(ll[junction])]
    assert graph.getRoute(ll["e0_0"], ll["e3_1"]) is not None


def test_tiny_plain_net_local_xy_is_net_xy(tiny_plain):
    segment_map, export = tiny_plain
    assert not export.projected
    assert export.origin == DEFAULT_ORIGIN
    nodes = _own_nodes(segment_map, _load(export))
    # 4 edges x 2 outer bounds x 2 points, less the inner corners at the kinks, where the
    # junction lanelet's inner bound may be one point shared by both edges
    assert 4 * 2 * 2 - 3 * 2 <= len(nodes) <= 4 * 2 * 2
    got = np.array([(p.x, p.y) for p, _ in nodes])
    np.testing.assert_allclose(got, np.array([xy for _, xy in nodes]), atol=1e-3)


def test_tiny_geo_net_nodes_carry_the_nets_lat_lon(tiny_geo):
    segment_map, export = tiny_geo
    assert export.projected
    lon, lat = segment_map.projection.to_lonlat(
        [np.mean(np.reshape(segment_map.bounds, (2, 2)), 0)]
    )[0]
    np.testing.assert_allclose(export.origin, (lat, lon))
    _assert_lat_lon(segment_map, export)


# --- pure parts ----------------------------------------------------------------------------


def _segment(
    attributes: set[str], edge: str = "e", allowed: frozenset[str] = frozenset()
) -> Segment:
    line = LineString([(0, 0), (10, 0)])
    return Segment(
        id=f"{edge}_0", kind="lane", source=f"{edge}_0", edge=edge, index=0,
        attributes=frozenset(attributes), allowed=allowed, length=10.0, width=3.0, speed=10.0,
        centerline=line, left=line, right=line, polygon=Polygon([(0, 0), (10, 0), (10, 3)]),
    )  # fmt: skip


@pytest.mark.parametrize(
    ("attributes", "edge", "allowed", "subtype"),
    [
        ({"driving"}, "e", frozenset(), "road"),
        ({"driving", "junction"}, ":J_0", frozenset(), "road"),
        ({"junction", "sidewalk"}, ":J_c0", frozenset(), "crosswalk"),
        ({"junction", "sidewalk", "bike_lane"}, ":J_c1", frozenset(), "crosswalk"),
        ({"junction", "sidewalk"}, ":J_3", frozenset(), "walkway"),
        ({"sidewalk"}, "e", frozenset(), "walkway"),
        ({"sidewalk", "bike_lane"}, "e", frozenset(), "shared_walkway"),
        ({"bus_lane"}, "e", frozenset(), "bus_lane"),
        ({"bike_lane"}, "e", frozenset(), "bicycle_lane"),
        ({"rail"}, "e", frozenset(), "rail"),
        ({"parking"}, "e", frozenset(), "parking"),
        ({"shoulder"}, "e", frozenset({"emergency"}), "emergency_lane"),
        ({"shoulder"}, "e", frozenset(), "road_shoulder"),
        ({"restricted_road"}, "e", frozenset({"delivery", "bicycle"}), "road"),
        ({"junction", "restricted_road"}, ":J_0", frozenset({"delivery"}), "road"),
        (set(), "e", frozenset(), "road"),  # closed: participant:vehicle=no
    ],
)
def test_lanelet_subtype(attributes, edge, allowed, subtype):
    assert lanelet_subtype(_segment(attributes, edge, allowed)) == subtype


@pytest.mark.parametrize(
    ("attributes", "allowed", "tags"),
    [
        ({"driving"}, {"passenger", "delivery"}, {}),
        ({"bus_lane"}, {"bus", "taxi"}, {}),
        (
            {"restricted_road"},
            {"bicycle", "delivery", "pedestrian"},
            {
                "participant:bicycle": "yes",
                "participant:pedestrian": "yes",
                "participant:vehicle:truck": "yes",
                "sumo:allow": "bicycle delivery pedestrian",
            },
        ),
        (
            {"restricted_road"},
            {"emergency", "authority"},
            {"participant:vehicle:emergency": "yes", "sumo:allow": "authority emergency"},
        ),
        ({"restricted_road"}, {"private"}, {"participant:vehicle": "no", "sumo:allow": "private"}),
        (set(), set(), {"participant:vehicle": "no"}),
        ({"junction"}, set(), {"participant:vehicle": "no"}),
    ],
)
def test_participant_tags(attributes, allowed, tags):
    assert participant_tags(_segment(attributes, "e", frozenset(allowed))) == tags


@pytest.fixture(scope="module")
def permission_maps(tmp_path_factory):
    """The hand-made permission net and the OSM import, exported and loaded by lanelet2."""
    out = {}
    for name, build in (
        ("plain", attribute_nets.build_plain_net),
        ("osm", attribute_nets.build_osm_net),
    ):
        directory = tmp_path_factory.mktemp(name)
        segment_map = load_segment_map(build(directory))
        export = export_lanelet2(segment_map, directory / "map.osm")
        out[name] = segment_map, _load(export)
    return out


PASSES = {
    # attribute: lanelet2 participants that must pass, and that must not
    "driving": ({"VehicleCar", "VehicleTruck", "VehicleBus"}, set()),
    "bus_lane": ({"VehicleBus"}, {"VehicleCar", "VehicleTruck"}),
    "restricted_road": (set(), {"Vehicle", "VehicleCar"}),
    "shoulder": (set(), {"Vehicle", "VehicleCar", "VehicleBus", "VehicleTruck"}),
    "closed": (set(), {"Vehicle", "VehicleCar", "VehicleBus", "VehicleTruck", "Bicycle"}),
}


@pytest.mark.parametrize("name", ["plain", "osm"])
def test_permission_nets_round_trip_with_participants(permission_maps, name):
    """Who may pass each lanelet, asked of lanelet2's own German traffic rules."""
    segment_map, lanelet_map = permission_maps[name]
    rules = {
        p: traffic_rules.create(
            traffic_rules.Locations.Germany, getattr(traffic_rules.Participants, p)
        )
        for p in (
            "Vehicle",
            "VehicleCar",
            "VehicleTruck",
            "VehicleBus",
            "Bicycle",
            "VehicleEmergency",
        )
    }
    seen = set()
    for ll in lanelet_map.laneletLayer:
        seg = segment_map[ll.attributes["sumo:id"]]
        assert ll.attributes["subtype"] == lanelet_subtype(seg)
        kind = next((a for a in PASSES if a in seg.attributes), None)
        if kind is None and not seg.attributes - {"junction"}:
            kind = "closed"
        if kind is None:
            continue
        seen.add(kind)
        must, must_not = PASSES[kind]
        assert all(rules[p].canPass(ll) for p in must), (seg.id, kind)
        assert not any(rules[p].canPass(ll) for p in must_not), (seg.id, kind)
        if kind == "restricted_road":
            assert ll.attributes["subtype"] == "road"
            assert rules["VehicleTruck"].canPass(ll) == bool(seg.allowed & {"delivery", "truck"})
            assert rules["VehicleEmergency"].canPass(ll) == ("emergency" in seg.allowed)
            assert rules["Bicycle"].canPass(ll) == ("bicycle" in seg.allowed)
    expected = {"driving", "bus_lane", "restricted_road"}
    expected |= {"shoulder", "closed"} if name == "plain" else set()
    assert expected <= seen


@pytest.mark.parametrize(
    ("edge", "expected"), [(":J_w0", True), (":a_w3_0", False), (":J_c0", False), ("x_w0", False)]
)
def test_is_walking_area(edge, expected):
    assert is_walking_area(_segment({"junction", "sidewalk"}, edge)) is expected


def test_rejects_other_suffix(tiny_plain, tmp_path):
    with pytest.raises(InputError, match=r"\.osm"):
        export_lanelet2(tiny_plain[0], tmp_path / "map.xml")


# --- real networks -------------------------------------------------------------------------


def _real(relative: str) -> SegmentMap:
    path = SHARED / relative
    if not path.exists():
        pytest.skip(f"real network {relative} not found under {SHARED} (shared networks absent)")
    return load_segment_map(path)


def _own_nodes(segment_map: SegmentMap, lanelet_map) -> list[tuple[object, np.ndarray]]:
    """(node, net XY [m]) for the nodes whose place the export keeps as the net has it.

    Those are the nodes of the outer (not shared) bounds of normal lanes that no other normal
    lane uses: shared bounds lie at the mean of two lanes' bounds, and merged end points of
    two normal lanes at the mean of both; junction lanelets are bent onto their neighbours.
    """
    normal = {}
    for ll in lanelet_map.laneletLayer:
        if not segment_map[ll.attributes["sumo:id"]].has("junction"):
            normal[ll.attributes["sumo:id"]] = ll
    users: dict[int, set[str]] = defaultdict(set)
    line_uses: Counter[int] = Counter()
    for ll in lanelet_map.laneletLayer:
        line_uses.update([ll.leftBound.id, ll.rightBound.id])
    for sid, ll in normal.items():
        for p in (*ll.leftBound, *ll.rightBound):
            users[p.id].add(sid)
    out = []
    for sid, ll in normal.items():
        seg = segment_map[sid]
        for bound, line in ((ll.leftBound, seg.left), (ll.rightBound, seg.right)):
            xy = np.asarray(line.coords)[:, :2]
            if line_uses[bound.id] > 1 or len(bound) != len(xy):
                continue
            out += [(p, xy[i]) for i, p in enumerate(bound) if users[p.id] == {sid}]
    return out


def _assert_lat_lon(segment_map: SegmentMap, export: Lanelet2Export, tol: float = 0.05) -> None:
    """The written lat/lon of a node is the net's geo-reference of its net XY."""
    lonlat = _node_lonlat(export.path)
    nodes = _own_nodes(segment_map, _load(export))
    assert len(nodes) >= 10
    back = segment_map.projection.from_lonlat([lonlat[p.id] for p, _ in nodes])
    err = np.linalg.norm(back - np.array([xy for _, xy in nodes]), axis=1)
    assert err.max() < tol, f"node off the net's geo-reference by {err.max():.3f} m"


@pytest.mark.slow
@pytest.mark.parametrize("relative", REAL_NETS)
def test_real_net_round_trip(relative, tmp_path):
    segment_map = _real(relative)
    export = export_lanelet2(segment_map, tmp_path / "map.osm")
    lanelet_map = _load(export)
    lanes = _exported_lanes(segment_map)
    assert export.n_lanelets == len(lanes) == len(lanelet_map.laneletLayer)
    assert export.n_areas == len(lanelet_map.areaLayer)
    for ll in lanelet_map.laneletLayer:
        assert ll.attributes["subtype"] == lanelet_subtype(segment_map[ll.attributes["sumo:id"]])
    for area in lanelet_map.areaLayer:
        kind = segment_map[area.attributes["sumo:id"]].kind
        assert area.attributes["subtype"] == AREA_SUBTYPE[kind]
    graph = _vehicle_graph(lanelet_map)
    assert any(len(graph.following(ll)) for ll in lanelet_map.laneletLayer)
    links = sum(b in export.lanelet_ids for a in export.lanelet_ids
                for b in segment_map.successors.get(a, ()))  # fmt: skip
    assert len(export.unlinked) <= 0.1 * links
    assert len(export.misaligned) <= 0.005 * export.n_lanelets
    assert export.seconds < 5.0


@pytest.mark.slow
@pytest.mark.parametrize(
    "relative", ["bologna/acosta/acosta_buslanes.net.xml", "Doerpfeldstr/net.net.xml.gz"]
)
def test_real_net_lat_lon(relative, tmp_path):
    segment_map = _real(relative)
    assert segment_map.projection is not None
    _assert_lat_lon(segment_map, export_lanelet2(segment_map, tmp_path / "map.osm"))


@pytest.mark.slow
def test_real_net_solid_lines_block_lane_changes(tmp_path):
    segment_map = _real("Doerpfeldstr/net.net.xml.gz")
    export = export_lanelet2(segment_map, tmp_path / "map.osm")
    lanelet_map = _load(export)
    graph = _vehicle_graph(lanelet_map)
    ll = _by_sumo_id(lanelet_map)
    roads = {s for s, x in ll.items() if x.attributes["subtype"] == "road"}
    pairs = [(lo, n) for lo, n in segment_map.left.items() if lo in roads and n.segment in roads]
    unshared = set(export.unshared)  # diverging junction lanes: no common line, no change
    assert not [(lo, n) for lo, n in unshared if not segment_map[lo].has("junction")]
    skip = set(export.misaligned)
    pairs = [(lo, n) for lo, n in pairs if (lo, n.segment) not in unshared and lo not in skip]
    assert any(not n.can_change for _, n in pairs), "Doerpfeldstr should have solid lines"
    for lo, neighbour in pairs:
        left, adjacent = _id(graph.left(ll[lo])), _id(graph.adjacentLeft(ll[lo]))
        if neighbour.can_change:
            assert left == ll[neighbour.segment].id
        else:
            assert left is None and adjacent == ll[neighbour.segment].id
