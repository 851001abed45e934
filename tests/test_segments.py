"""Known answers on the hand-written tests/data/tiny.net.xml."""

from __future__ import annotations

import numpy as np
import pytest
from shapely.geometry import Point

from dcpp_sumo.errors import InputError, NetworkFileError
from dcpp_sumo.network.segments import ATTRIBUTES, Neighbour, load_segment_map
from dcpp_sumo.network.sumo_reader import LaneRecord, read_net


@pytest.fixture
def tiny(tiny_net, tiny_add):
    return load_segment_map(tiny_net, [tiny_add])


def test_one_segment_per_lane_and_degenerate_lanes_skipped(tiny):
    lanes = {s.id for s in tiny if s.kind == "lane"}
    assert lanes == {"E0_0", "E0_1", "E0_2", "E1_0", "E1_1", "-E0_0", "-E1_0", ":n1_1_0"}
    assert tiny.skipped == (":n1_0_0",)


@pytest.mark.parametrize(
    ("segment", "attributes"),
    [
        ("E0_0", {"sidewalk"}),
        ("E0_1", {"driving"}),
        ("E1_0", {"bus_lane"}),
        (":n1_1_0", {"driving", "junction"}),
        ("busStop:bs0", {"bus_stop"}),
        ("parkingArea:pa0", {"parking"}),
        ("poly:lot", {"parking"}),
        ("off_road:E0:right", {"off_road"}),
    ],
)
def test_attributes(tiny, segment, attributes):
    assert tiny[segment].attributes == attributes


def test_successors_follow_connections_and_splice_over_skipped_lanes(tiny):
    assert tiny.successors["E0_2"] == ("E1_1",)  # via the 0.1 m internal lane
    assert tiny.successors["E0_1"] == (":n1_1_0",)
    assert tiny.successors[":n1_1_0"] == ("E1_0",)
    assert tiny.successors["-E1_0"] == ("-E0_0",)
    assert "E0_0" not in tiny.successors
    assert tiny.predecessors["E1_0"] == (":n1_1_0",)


def test_neighbours_carry_the_lane_change_flag(tiny):
    assert tiny.left["E0_1"] == Neighbour("E0_2", can_change=False)  # changeLeft="authority"
    assert tiny.right["E0_2"] == Neighbour("E0_1", can_change=True)
    assert tiny.left["E0_0"] == Neighbour("E0_1", can_change=True)
    assert "E0_2" not in tiny.left  # the leftmost lane: its other side is the opposite lane
    assert tiny.solid_line_sides == 1


def test_opposites_from_neigh_and_from_geometry(tiny):
    assert tiny.opposite["E0_2"] == "-E0_0"  # <neigh>
    assert tiny.opposite["E1_1"] == "-E1_0"  # no <neigh>: reverse edge side by side
    assert tiny.opposite["-E1_0"] == "E1_1"
    assert "E0_1" not in tiny.opposite


def test_lane_geometry(tiny):
    seg = tiny["E0_1"]
    assert seg.length == pytest.approx(98.0)
    assert seg.width == pytest.approx(3.2)
    assert seg.speed == pytest.approx(13.89)
    assert seg.polygon.bounds == pytest.approx((0.0, -6.4, 98.0, -3.2))
    assert np.allclose(np.asarray(seg.left.coords)[:, 1], -3.2)  # left of eastbound = +y
    assert np.allclose(np.asarray(seg.right.coords)[:, 1], -6.4)
    assert tiny["E0_0"].width == pytest.approx(2.0)
    assert "passenger" in seg.allowed and "pedestrian" not in seg.allowed


def test_stopping_places(tiny):
    bus = tiny["busStop:bs0"]
    assert bus.host_lane == "E1_0" and bus.host_range == (10.0, 30.0)
    assert bus.polygon.bounds == pytest.approx((112.0, -6.4, 132.0, -3.2))
    parking = tiny["parkingArea:pa0"]  # beside E0_1, 2.5 m wide
    assert parking.polygon.bounds == pytest.approx((20.0, -8.9, 40.0, -6.4))


def test_off_road_strips_beyond_the_outer_lanes_minus_buildings(tiny):
    strips = {s.id: s for s in tiny.with_attribute("off_road")}
    assert set(strips) == {
        "off_road:E0:right",
        "off_road:E1:right",
        "off_road:-E0:right",
        "off_road:-E1:right",
    }
    assert strips["off_road:E0:right"].polygon.bounds == pytest.approx((0.0, -10.4, 98.0, -8.4))
    assert strips["off_road:E1:right"].polygon.area == pytest.approx(98 * 2 - 60 * 2)  # house
    lanes = [s.polygon for s in tiny if s.kind == "lane"]
    for strip in strips.values():
        assert all(strip.polygon.intersection(lane).area < 1e-6 for lane in lanes)


def test_off_road_width_is_configurable(tiny_net):
    wide = load_segment_map(tiny_net, off_road_width=3.0)
    assert wide["off_road:E0:right"].polygon.area == pytest.approx(98 * 3)
    assert not load_segment_map(tiny_net, off_road_width=0).with_attribute("off_road")


def test_counts_and_spatial_query(tiny):
    counts = tiny.count_by_attribute()
    assert set(counts) == set(ATTRIBUTES)
    assert counts["driving"] == 6 and counts["sidewalk"] == 1 and counts["bus_lane"] == 1
    assert counts["parking"] == 2 and counts["bus_stop"] == 1 and counts["off_road"] == 4
    hit = {s.id for s in tiny.query(Point(50.0, -4.0))}
    assert hit == {"E0_1"}


def test_segment_map_is_read_only(tiny):
    with pytest.raises(TypeError):
        tiny.segments["x"] = tiny["E0_1"]  # type: ignore[index]
    with pytest.raises(AttributeError):
        tiny.source = "other"  # type: ignore[misc]


def test_no_projection_means_net_xy(tiny):
    assert tiny.projection is None


def test_projected_net_gives_lonlat(tmp_path, tiny_net):
    import pyproj

    proj = "+proj=utm +zone=32 +ellps=WGS84 +datum=WGS84 +units=m +no_defs"
    text = tiny_net.read_text().replace(
        'netOffset="0.00,0.00"', 'netOffset="-683542.41,-4928877.56"'
    )
    net = tmp_path / "geo.net.xml"
    net.write_text(text.replace('projParameter="!"', f'projParameter="{proj}"'))
    m = load_segment_map(net)
    lonlat = m.projection.to_lonlat(np.array([[10.0, 20.0]]))
    expected = pyproj.Transformer.from_crs(proj, "EPSG:4326", always_xy=True).transform(
        683552.41, 4928897.56
    )
    assert lonlat[0] == pytest.approx(expected, abs=1e-9)
    assert m.projection.from_lonlat(lonlat) == pytest.approx(np.array([[10.0, 20.0]]), abs=1e-6)


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (None, "file not found"),
        ("<net><edge id='a'>", "malformed XML"),
        ("<additional/>", "not a SUMO net file"),
        ("<net/>", "the net has no lanes"),
        (
            "<net><edge id='a'><lane id='a_0' index='0' length='x' shape='0,0 1,0'/></edge></net>",
            "not a number",
        ),
    ],
)
def test_bad_net_files_raise_network_file_error(tmp_path, content, reason):
    path = tmp_path / "bad.net.xml"
    if content is not None:
        path.write_text(content)
    with pytest.raises(NetworkFileError, match=reason) as info:
        read_net(path)
    assert str(path) in str(info.value)
    assert isinstance(info.value, InputError) and isinstance(info.value, ValueError)


def test_truncated_gzip_net(tmp_path, tiny_net):
    import gzip

    data = gzip.compress(tiny_net.read_bytes())
    path = tmp_path / "cut.net.xml.gz"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(NetworkFileError, match=r"cut\.net\.xml\.gz"):
        read_net(path)


def test_additional_on_unknown_lane(tiny_net):
    bad = tiny_net.parent / "bad_lane.add.xml"
    with pytest.raises(NetworkFileError, match=r"bad_lane.add.xml: busStop bsX: lane 'NOPE_0'"):
        load_segment_map(tiny_net, [bad])


def test_additional_position_beyond_lane(tmp_path, tiny_net):
    add = tmp_path / "far.add.xml"
    add.write_text(
        '<additional><busStop id="b" lane="E1_0" startPos="90" endPos="150"/></additional>'
    )
    with pytest.raises(NetworkFileError, match="outside lane E1_0"):
        load_segment_map(tiny_net, [add])


def _lane(**kw) -> LaneRecord:
    base = dict(
        id="l",
        edge="e",
        index=0,
        function="normal",
        shape=np.zeros((2, 2)),
        length=1.0,
        width=3.2,
        speed=10.0,
        allowed=frozenset(),
        change_left=None,
        change_right=None,
        lane_type=None,
        opposite=None,
        outline=None,
    )
    base.update(kw)
    return LaneRecord(**base)


BUILTIN_SERVICE = "bicycle delivery pedestrian"  # netconvert's highway.service
BUILTIN_SERVICE_PSV = "bicycle bus delivery pedestrian"  # highway.service + psv=yes
BUILTIN_TRACK = "bicycle moped motorcycle pedestrian"  # highway.track


@pytest.mark.parametrize(
    ("allowed", "lane_type", "beside", "expected"),
    [
        ("pedestrian", None, False, {"sidewalk"}),
        ("pedestrian bicycle", None, False, {"sidewalk", "bike_lane"}),
        ("pedestrian emergency", None, True, {"sidewalk"}),  # services do not make a road
        ("bicycle", None, False, {"bike_lane"}),
        ("tram", None, False, {"rail"}),
        ("tram emergency", None, True, {"rail"}),
        ("passenger tram bus", None, False, {"driving"}),
        ("passenger", "parking", False, {"parking"}),
        ("passenger", "driving", False, {"driving"}),
        # bus lanes: public transport (and services, bicycles, trams), never the ego or delivery
        ("bus", None, False, {"bus_lane"}),
        ("bus taxi", None, False, {"bus_lane"}),
        ("bus coach taxi emergency authority bicycle", None, True, {"bus_lane"}),
        ("authority bus emergency", None, False, {"bus_lane"}),  # OSM access=no + bus=yes
        ("bus tram", None, False, {"bus_lane"}),
        ("coach", None, False, {"bus_lane"}),
        # restricted roads: closed to the ego, open to other motor traffic
        (BUILTIN_SERVICE, None, False, {"restricted_road"}),
        (BUILTIN_SERVICE_PSV, None, False, {"restricted_road"}),
        (BUILTIN_TRACK, None, False, {"restricted_road"}),
        ("bicycle delivery", None, True, {"restricted_road"}),
        ("delivery", None, False, {"restricted_road"}),
        ("truck trailer", None, True, {"restricted_road"}),
        ("bus delivery", None, True, {"restricted_road"}),
        ("taxi", None, False, {"restricted_road"}),
        ("private", None, False, {"restricted_road"}),
        ("hov bus", None, False, {"restricted_road"}),
        ("emergency authority", None, False, {"restricted_road"}),  # a service road
        # shoulders: the lane type, or nobody but the services beside a lane of the ego
        ("", "shoulder", False, {"shoulder"}),
        ("emergency", "border", False, {"shoulder"}),
        ("", None, True, {"shoulder"}),
        ("emergency authority", None, True, {"shoulder"}),
        ("authority emergency", "parking", True, {"parking"}),
        # nobody may use it and it is beside no road: outside every ODD
        ("", None, False, set()),
        ("ship wheelchair", None, False, set()),
    ],
)
def test_lane_attribute_rules(allowed, lane_type, beside, expected):
    from dcpp_sumo.network.segments import lane_attributes

    lane = _lane(allowed=frozenset(allowed.split()), lane_type=lane_type)
    assert lane_attributes(lane, beside_driving=beside) == expected


def test_junction_lanes_take_the_same_rules():
    from dcpp_sumo.network.segments import lane_attributes

    lane = _lane(function="internal", allowed=frozenset(BUILTIN_SERVICE.split()))
    assert lane_attributes(lane) == {"junction", "restricted_road"}
    assert lane_attributes(_lane(function="internal")) == {"junction"}
    assert lane_attributes(_lane(function="internal"), beside_driving=True) == {
        "junction",
        "shoulder",
    }
