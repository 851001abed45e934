"""Lane attributes from permissions: hand-made nets, an OSM import, the shared real networks.

The expected attributes of the two small nets are written out by hand; on the shared networks
every lane is checked against :func:`tests.attribute_nets.reference_attributes`, the rules
written again on sumolib's lanes (no code shared with ``dcpp_sumo.network.segments``).
"""

from __future__ import annotations

import pytest
import sumolib

from dcpp_sumo.dcpp import odd
from dcpp_sumo.network.segments import ATTRIBUTES, SegmentMap, load_segment_map
from tests import attribute_nets as nets
from tests.conftest import NETWORKS, shared_network

SHARED = {
    "carla-town03": "carla-town03/Town03.net.xml",
    "bologna-acosta": "bologna/acosta/acosta_buslanes.net.xml",
    "bologna-pasubio": "bologna/pasubio/pasubio_buslanes.net.xml",
    "bologna-acosta-peds": "bologna/acosta_persontrips/acosta_peds.net.xml",
    "doerpfeldstr": "Doerpfeldstr/net.net.xml.gz",
    "tavf-hamburg": "TAVF-Hamburg/network.net.xml.gz",
}


@pytest.fixture(scope="module")
def plain(tmp_path_factory) -> SegmentMap:
    return load_segment_map(nets.build_plain_net(tmp_path_factory.mktemp("plain")))


@pytest.fixture(scope="module")
def osm(tmp_path_factory):
    path = nets.build_osm_net(tmp_path_factory.mktemp("osm"))
    return path, load_segment_map(path)


def _normal_lanes(segment_map: SegmentMap) -> dict[str, frozenset[str]]:
    return {
        s.id: s.attributes for s in segment_map if s.kind == "lane" and not s.edge.startswith(":")
    }


def test_plain_net_known_answers(plain):
    assert _normal_lanes(plain) == nets.PLAIN_EXPECTED


def test_plain_net_junction_lanes_follow_their_permissions(plain):
    for seg in plain:
        if seg.kind != "lane" or not seg.edge.startswith(":"):
            continue
        assert "junction" in seg.attributes
        if "passenger" in seg.allowed:
            assert seg.attributes == {"junction", "driving"}
        elif "delivery" in seg.allowed:  # into or out of the service road
            assert "restricted_road" in seg.attributes and "bus_lane" not in seg.attributes


def test_osm_import_permissions_are_sumos(osm):
    path, _ = osm
    net = sumolib.net.readNet(str(path))
    for lane_id, classes in nets.OSM_PERMISSIONS.items():
        assert " ".join(sorted(net.getLane(lane_id).getPermissions())) == classes


def test_osm_import_known_answers(osm):
    _, segment_map = osm
    lanes = _normal_lanes(segment_map)
    for edge, expected in nets.OSM_EXPECTED.items():
        got = [set(lanes[f"{edge}_{i}"]) for i in range(len(expected))]
        assert got == expected, edge
        assert f"{edge}_{len(expected)}" not in lanes
    # no service road is a bus lane, no restricted road a shoulder
    assert not [s for s in segment_map if "delivery" in s.allowed and s.has("bus_lane")]
    assert not [s for s in segment_map if s.has("shoulder")]


def test_osm_import_and_plain_net_match_the_reference(osm, plain):
    path, segment_map = osm
    reference = nets.reference_net(path)
    assert {s.id: set(s.attributes) for s in segment_map if s.kind == "lane"} == {
        k: v for k, v in reference.items() if k in segment_map.segments
    }


def test_profiles_place_restricted_roads():
    profiles = NETWORKS.parent / "odd_profiles"
    assert "restricted_road" in ATTRIBUTES and "restricted_road" in odd.AREA_PARAMETERS
    assert not odd.load_profile(profiles / "paper.toml").allows("restricted_road")
    urban = odd.load_profile(profiles / "urban.toml")
    param = urban.parameters["restricted_road"]
    assert param.category == "operational_constraints"
    lowest_area = min(urban.preference(p) for p in urban.parameters if p in odd.AREA_PARAMETERS)
    assert param.preference == lowest_area
    assert odd.load_profile(profiles / "no_sidewalk.toml").allows("restricted_road")


def test_classification_of_a_restricted_road(plain):
    profiles = NETWORKS.parent / "odd_profiles"
    paper = odd.classify(plain, odd.load_profile(profiles / "paper.toml"))
    urban = odd.classify(plain, odd.load_profile(profiles / "urban.toml"))
    assert paper["service_0"] == "outside" and urban["service_0"] == "extended"
    assert paper["road_2"] == urban["road_2"] == "extended"  # the bus lane
    assert urban["closed_0"] == "outside" and urban["road_0"] == "extended"  # shoulder


# --- the shared real networks ---------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", SHARED)
def test_real_net_attributes_match_the_reference_lane_by_lane(name):
    path = shared_network(SHARED[name])
    segment_map = load_segment_map(path)
    reference = nets.reference_net(path)
    lanes = [s for s in segment_map if s.kind == "lane"]
    wrong = [
        (s.id, sorted(s.allowed)[:6], sorted(s.attributes), sorted(reference[s.id]))
        for s in lanes
        if set(s.attributes) != reference[s.id]
    ]
    assert not wrong, f"{len(wrong)} of {len(lanes)} lanes differ, first: {wrong[:3]}"
    ours = nets.count(s.attributes for s in lanes)
    theirs = nets.count(reference[s.id] for s in lanes)
    assert ours == theirs


@pytest.mark.slow
def test_doerpfeldstr_service_roads_are_restricted_roads_not_shoulders():
    """Counted straight from sumolib: the lanes closed to cars that delivery vans, mopeds or
    motorcycles may use (service roads and tracks) are restricted roads, and no lane is a
    shoulder (the net has no lane type and no lane closed to everybody)."""
    path = shared_network(SHARED["doerpfeldstr"])
    net = sumolib.net.readNet(str(path), withInternal=True)
    lanes = [lane for e in net.getEdges(withInternal=True) for lane in e.getLanes()]
    service = {
        lane.getID()
        for lane in lanes
        if not lane.allows("passenger")
        and any(lane.allows(c) for c in ("delivery", "moped", "motorcycle"))
    }
    segment_map = load_segment_map(path)
    restricted = {s.id for s in segment_map if s.has("restricted_road")}
    assert restricted == service & set(segment_map.segments)
    # 114 normal lanes in the net, 4 of them shorter than 0.5 m (skipped by the map)
    assert len([s for s in restricted if not s.startswith(":")]) == 110
    assert not segment_map.with_attribute("shoulder")
    bus = {s.id for s in segment_map if s.has("bus_lane")}
    assert all(not segment_map[s].allowed & {"delivery", "passenger"} for s in bus)
