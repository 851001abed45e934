"""The segment map on real SUMO networks from ``../shared/networks`` (integration, slow).

Every expected number here is counted independently of ``dcpp_sumo``: lane permissions and
connections from sumolib (``readNet`` with internal lanes and pedestrian connections), lane
``type``, ``changeLeft``/``changeRight`` and element counts straight from the XML with
ElementTree. The counts must match exactly.
"""

from __future__ import annotations

import gzip
import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import shapely
import sumolib
from shapely.geometry import Polygon

from dcpp_sumo import cli
from dcpp_sumo.network.segments import ATTRIBUTES, Segment, SegmentMap, load_segment_map

SHARED_NETWORKS = Path(__file__).resolve().parents[2] / "shared" / "networks"

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not SHARED_NETWORKS.is_dir(),
        reason=f"real networks not available: {SHARED_NETWORKS} is absent on this checkout",
    ),
]


@dataclass(frozen=True)
class RealNet:
    name: str
    net: str  # relative to SHARED_NETWORKS
    additional: tuple[str, ...] = ()
    lonlat: tuple[float, float] | None = None  # roughly where it is; None: not projected


REAL_NETS = {
    n.name: n
    for n in (
        RealNet("carla-town03", "carla-town03/Town03.net.xml"),
        RealNet(
            "bologna-acosta",
            "bologna/acosta/acosta_buslanes.net.xml",
            ("bologna/acosta/acosta_bus_stops.add.xml",),
            (11.3, 44.5),
        ),
        RealNet(
            "bologna-pasubio",
            "bologna/pasubio/pasubio_buslanes.net.xml",
            ("bologna/pasubio/pasubio_bus_stops.add.xml",),
            (11.3, 44.5),
        ),
        RealNet(
            "bologna-acosta-peds",
            "bologna/acosta_persontrips/acosta_peds.net.xml",
            (),
            (11.3, 44.5),
        ),
        RealNet(
            "doerpfeldstr",
            "Doerpfeldstr/net.net.xml.gz",
            ("Doerpfeldstr/stops.add.xml",),
            (13.53, 52.43),
        ),
        RealNet(
            "tavf-hamburg",
            "TAVF-Hamburg/network.net.xml.gz",
            ("TAVF-Hamburg/busStops.add.xml",),
            (10.0, 53.5),
        ),
    )
}
NAMES = list(REAL_NETS)
LONLAT_TOLERANCE = 0.3  # [deg]: every segment lies within this of the place named

# Independent of segments.py: the road motor-vehicle classes of SUMO (incl. deprecated aliases)
# and the OpenDRIVE lane types that are not a driving lane.
MOTOR = frozenset(
    {
        "passenger",
        "private",
        "taxi",
        "bus",
        "coach",
        "delivery",
        "truck",
        "trailer",
        "motorcycle",
        "moped",
        "evehicle",
        "hov",
        "emergency",
        "authority",
        "army",
        "vip",
        "custom1",
        "custom2",
        "transport",
        "public_transport",
        "public_emergency",
        "public_authority",
        "public_army",
    }
)
SIDEWALK_TYPES = frozenset({"sidewalk", "walking"})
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
STOP_PREFIXES = ("busStop:", "parkingArea:")
MIN_LENGTH = 0.5  # [m] SUMO length below which a lane is degenerate (segments module docstring)
MIN_WALKING_AREA = 0.25  # [m²]


def path_of(relative: str) -> Path:
    path = SHARED_NETWORKS / relative
    if not path.exists():
        pytest.skip(f"real network file {relative} not found in {SHARED_NETWORKS}")
    return path


def net_file(name: str) -> Path:
    return path_of(REAL_NETS[name].net)


def additional_files(name: str) -> list[Path]:
    return [path_of(a) for a in REAL_NETS[name].additional]


@cache
def segment_map(name: str) -> SegmentMap:
    return load_segment_map(net_file(name), additional_files(name))


@cache
def sumo_net(name: str) -> sumolib.net.Net:
    return sumolib.net.readNet(
        str(net_file(name)), withInternal=True, withPedestrianConnections=True
    )


def _xml_root(path: Path) -> ET.Element:
    raw = path.read_bytes()
    if raw[:2] == b"\x1f\x8b":
        raw = gzip.decompress(raw)
    return ET.fromstring(raw)


@cache
def net_root(name: str) -> ET.Element:
    return _xml_root(net_file(name))


@cache
def xml_lanes(name: str) -> dict[str, tuple[ET.Element, ET.Element]]:
    """Every ``<lane>`` of the net (internal, crossing, walking area included) → (lane, edge)."""
    return {
        lane.get("id"): (lane, edge)
        for edge in net_root(name).iter("edge")
        for lane in edge.iter("lane")
    }


@cache
def degenerate_lanes(name: str) -> frozenset[str]:
    """Lanes the map must skip, from the XML: shorter than 0.5 m or fewer than 2 distinct
    points; walking areas with fewer than 3 points or under 0.25 m²."""
    out = set()
    for lane_id, (lane, edge) in xml_lanes(name).items():
        points = [tuple(map(float, p.split(",")[:2])) for p in (lane.get("shape") or "").split()]
        if edge.get("function") == "walkingarea":
            if len(points) < 3 or shapely.make_valid(Polygon(points)).area < MIN_WALKING_AREA:
                out.add(lane_id)
        elif len(set(points)) < 2 or float(lane.get("length")) < MIN_LENGTH:
            out.add(lane_id)
    return frozenset(out)


def normal_sumo_lanes(name: str) -> list[sumolib.net.lane.Lane]:
    """Lanes of the normal (non-internal) edges, from sumolib."""
    return [
        lane for edge in sumo_net(name).getEdges(withInternal=False) for lane in edge.getLanes()
    ]


def lane_segments(name: str) -> dict[str, Segment]:
    return {s.id: s for s in segment_map(name) if s.kind == "lane"}


def normal_lane_segments(name: str) -> list[Segment]:
    return [s for s in segment_map(name) if s.kind == "lane" and not s.edge.startswith(":")]


def skipped_lanes(name: str) -> set[str]:
    return {s for s in segment_map(name).skipped if not s.startswith(STOP_PREFIXES)}


def expected_counts(name: str) -> dict[str, int]:
    """Sidewalk, bus and driving lanes among the non-degenerate normal lanes (sumolib + XML)."""
    xml = xml_lanes(name)
    degenerate = degenerate_lanes(name)
    counts = {"sidewalk": 0, "bus_lane": 0, "driving": 0}
    for lane in normal_sumo_lanes(name):
        if lane.getID() in degenerate:
            continue
        allowed = set(lane.getPermissions())
        motor = allowed & MOTOR
        lane_type = (xml[lane.getID()][0].get("type") or "").lower()
        if lane_type in SIDEWALK_TYPES or (lane.allows("pedestrian") and not motor):
            counts["sidewalk"] += 1
        if lane.allows("bus") and not lane.allows("passenger") and not lane.allows("delivery"):
            counts["bus_lane"] += 1
        if lane.allows("passenger") and lane_type not in NON_DRIVING_TYPES:
            counts["driving"] += 1
    return counts


def actual_counts(name: str) -> dict[str, int]:
    segs = normal_lane_segments(name)
    return {a: sum(a in s.attributes for s in segs) for a in ("sidewalk", "bus_lane", "driving")}


@pytest.mark.parametrize("name", NAMES)
def test_lane_attribute_counts_match_sumolib(name):
    assert actual_counts(name) == expected_counts(name)


@pytest.mark.parametrize("name", NAMES)
def test_lane_attributes_match_sumolib_lane_by_lane(name):
    """The same rules per lane, so a mismatch names the lane (id, expected, actual)."""
    xml = xml_lanes(name)
    kept = lane_segments(name)
    wrong = []
    for lane in normal_sumo_lanes(name):
        seg = kept.get(lane.getID())
        if seg is None:
            continue
        allowed = set(lane.getPermissions())
        lane_type = (xml[lane.getID()][0].get("type") or "").lower()
        expected = {
            "sidewalk": lane_type in SIDEWALK_TYPES
            or ("pedestrian" in allowed and not allowed & MOTOR),
            "bus_lane": "bus" in allowed and not allowed & {"passenger", "delivery"},
            "driving": "passenger" in allowed and lane_type not in NON_DRIVING_TYPES,
        }
        actual = {a: a in seg.attributes for a in expected}
        if actual != expected:
            wrong.append((lane.getID(), lane_type or None, sorted(allowed), expected, actual))
    assert not wrong, f"{len(wrong)} lanes differ, first: {wrong[:3]}"


@pytest.mark.parametrize("name", NAMES)
def test_every_lane_is_a_segment_or_skipped(name):
    lanes = set(xml_lanes(name))
    segs = set(lane_segments(name))
    skipped = skipped_lanes(name)
    assert len(segs) + len(skipped) == len(lanes)
    assert segs | skipped == lanes
    assert not segs & skipped


@pytest.mark.parametrize("name", NAMES)
def test_skipped_lanes_are_the_degenerate_ones(name):
    assert skipped_lanes(name) == degenerate_lanes(name)
    assert not [s for s in segment_map(name).skipped if s.startswith(STOP_PREFIXES)]


@pytest.mark.parametrize("name", NAMES)
def test_normal_lane_segments_agree_with_sumolib_lanes(name):
    normal = {lane.getID() for lane in normal_sumo_lanes(name)}
    segs = {s.id for s in normal_lane_segments(name)}
    assert segs == normal - degenerate_lanes(name)


@pytest.mark.parametrize("name", NAMES)
def test_successors_are_sumolib_connections(name):
    """Successors of a normal lane = targets (via lane, else to-lane) of its sumolib connections,
    continued through lanes the map skipped."""
    net = sumo_net(name)
    kept = set(lane_segments(name))
    successors = segment_map(name).successors

    def targets(lane, seen: frozenset[str]) -> set[str]:
        out: set[str] = set()
        for conn in lane.getOutgoing():
            nxt = conn.getViaLaneID() or conn.getToLane().getID()
            if nxt in kept:
                out.add(nxt)
            elif nxt not in seen:
                out |= targets(net.getLane(nxt), seen | {nxt})
        return out

    extra, missing = [], []
    for lane in normal_sumo_lanes(name):
        if lane.getID() not in kept:
            continue
        expected = targets(lane, frozenset({lane.getID()}))
        actual = set(successors.get(lane.getID(), ()))
        if actual - expected:
            extra.append((lane.getID(), sorted(actual - expected)))
        if expected - actual:
            missing.append((lane.getID(), sorted(expected - actual)))
    assert not extra, f"successors without a sumolib connection: {extra[:5]}"
    assert not missing, f"sumolib connections missing as successors: {missing[:5]}"


@pytest.mark.parametrize("name", NAMES)
def test_bus_stops_are_segments(name):
    expected = sum(1 for path in additional_files(name) for _ in _xml_root(path).iter("busStop"))
    bus_stops = [s for s in segment_map(name) if s.kind == "bus_stop"]
    assert len(bus_stops) == expected
    assert all(s.has("bus_stop") and s.host_lane in lane_segments(name) for s in bus_stops)


def expected_solid_line_sides(name: str) -> int:
    """``changeLeft``/``changeRight`` that exclude passenger cars, where that side has a lane."""
    count = 0
    for edge in net_root(name).iter("edge"):
        if edge.get("function") == "walkingarea":
            continue
        indices = {int(lane.get("index")) for lane in edge.iter("lane")}
        for lane in edge.iter("lane"):
            index = int(lane.get("index"))
            for key, side in (("changeLeft", index + 1), ("changeRight", index - 1)):
                value = lane.get(key)
                if value is None or side not in indices:
                    continue
                classes = value.split()
                if classes != ["all"] and "passenger" not in classes:
                    count += 1
    return count


@pytest.mark.parametrize("name", NAMES)
def test_solid_line_sides_from_lane_change_attributes(name):
    assert segment_map(name).solid_line_sides == expected_solid_line_sides(name)


def test_doerpfeldstr_has_solid_lines():
    """Doerpfeldstr is the one net with ``changeLeft``/``changeRight`` (5 attributes, 4 with a
    neighbour on that side)."""
    assert expected_solid_line_sides("doerpfeldstr") == 4
    assert segment_map("doerpfeldstr").solid_line_sides == 4


@pytest.mark.parametrize("name", NAMES)
def test_projection_places_the_net_and_round_trips(name):
    smap = segment_map(name)
    place = REAL_NETS[name].lonlat
    if place is None:
        assert smap.projection is None
        return
    assert smap.projection is not None
    xy = np.array([[s.polygon.centroid.x, s.polygon.centroid.y] for s in smap])
    lonlat = smap.projection.to_lonlat(xy)
    far = np.abs(lonlat - np.asarray(place)).max(axis=1) > LONLAT_TOLERANCE
    assert not far.any(), f"{far.sum()} segments away from {place}, e.g. {lonlat[far][:3]}"
    back = smap.projection.from_lonlat(lonlat)
    assert np.abs(back - xy).max() < 1e-3


@pytest.mark.parametrize("name", NAMES)
def test_segment_polygons_are_valid_and_not_empty(name):
    bad = [s.id for s in segment_map(name) if s.polygon.is_empty or not s.polygon.is_valid]
    assert not bad, f"{len(bad)} invalid or empty polygons: {bad[:5]}"
    assert all(s.polygon.area > 0 for s in segment_map(name))


@pytest.mark.parametrize("name", NAMES)
def test_lane_bounds_pair_with_centerline(name):
    xml = xml_lanes(name)
    bad = [
        (s.id, len(s.centerline.coords), len(s.left.coords), len(s.right.coords))
        for s in lane_segments(name).values()
        if xml[s.id][1].get("function") != "walkingarea"
        and not len(s.left.coords) == len(s.right.coords) == len(s.centerline.coords)
    ]
    assert not bad, f"{len(bad)} lanes whose bounds differ in points: {bad[:5]}"


@pytest.mark.parametrize("name", NAMES)
def test_cli_network_info_json(name, capsys):
    argv = ["network", "info", str(net_file(name)), "--json"]
    extra = additional_files(name)
    if extra:
        argv += ["--additional", *map(str, extra)]
    code = cli.main(argv)
    out = capsys.readouterr().out
    assert code == 0
    info = json.loads(out)
    assert isinstance(info, dict)
    smap = segment_map(name)
    assert info["segments"] == len(smap)
    assert set(info["by_attribute"]) == set(ATTRIBUTES)
    assert len(info["by_attribute"]) == 11
    assert info["by_attribute"] == smap.count_by_attribute()
    assert info["solid_line_sides"] == smap.solid_line_sides
    assert info["skipped"] == len(smap.skipped)
