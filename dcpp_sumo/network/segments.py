"""The lanelet-like segment map built from a SUMO network.

A :class:`Segment` is a piece of space a vehicle could in principle occupy: a lane (internal,
crossing and walking-area lanes included), a ``parkingArea``, a bus stop, an off-road strip
along a road, or a parking polygon. Each carries attributes from :data:`ATTRIBUTES`; the
:class:`SegmentMap` holds the relations (successors, left/right neighbours with the
lane-change flag, opposite lanes). ``build_segment_map`` is pure; ``load_segment_map`` is the
thin shell that reads the files; given a cache folder, it keeps each map built there, by the
content of the net and additional files, the options and the code that builds it, and loads it
from there the next time (a 3,000-lane net: ~50 ms instead of ~0.6 s).

Attributes of a lane (several may hold; "the ego" is :data:`EGO_CLASS`, the passenger car;
"ordinary motor traffic" is every motor-vehicle class but the privileged services
:data:`SERVICE_CLASSES` — emergency, authority, army, vip):

- ``junction``: the lane is on an internal, crossing or walking-area edge.
- OpenDRIVE-style lane ``type`` (lane attribute, or the edge ``type`` split by ``|``):
  sidewalk/walking → ``sidewalk``, parking → ``parking``, biking → ``bike_lane``,
  shoulder/border/stop/curb/restricted/median → ``shoulder``, rail/tram → ``rail``.
- permissions: rail classes and no ordinary motor traffic (a track of its own) → ``rail``;
  pedestrians and no ordinary motor traffic → ``sidewalk``; bicycles and no ordinary motor
  traffic → ``bike_lane``; the ego may use it and it is not typed as another kind →
  ``driving``.
- ``bus_lane``: reserved for public transport: the ego may not use it, bus or coach may, and
  no ordinary motor traffic besides bus, coach and taxi (services, bicycles, trams may).
- ``restricted_road`` (untyped lanes only): the ego may not use it but other motor traffic
  may and it is not a bus lane — OSM service roads and driveways (``delivery``), tracks
  (``motorcycle moped``), private or truck-only access; and lanes only the services may use
  that lie beside no lane of the ego (an emergency access road).
- ``shoulder`` from permissions (untyped lanes only): nobody but the services may use it and
  it lies beside (index ± 1 on its edge) a lane the ego may use — ``disallow="all"`` and
  emergency lanes along a road.
- anything else (``disallow="all"`` away from every road, exotic classes) has no attribute
  but ``junction``: it is outside every ODD.
"""

from __future__ import annotations

import itertools
import logging
import math
import sys
from collections import defaultdict
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, fields
from functools import cached_property
from pathlib import Path
from types import MappingProxyType

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from dcpp_sumo import cache
from dcpp_sumo.errors import InputError, NetworkFileError, located
from dcpp_sumo.network import geo, sumo_reader
from dcpp_sumo.network import geometry as geom
from dcpp_sumo.network.geo import NetProjection, projection_of
from dcpp_sumo.network.sumo_reader import (
    ALL_CLASSES,
    DEFAULT_PARKING_WIDTH,
    AdditionalRecord,
    LaneRecord,
    Location,
    NetRecord,
    ParkingSpace,
    StoppingPlaceRecord,
    read_additional,
    read_net,
)

log = logging.getLogger(__name__)

ATTRIBUTES = (
    "driving",
    "sidewalk",
    "bus_lane",
    "bus_stop",
    "bike_lane",
    "parking",
    "shoulder",
    "restricted_road",
    "off_road",
    "junction",
    "rail",
)
KINDS = ("lane", "parking_area", "bus_stop", "off_road", "parking_poly")
MIN_LANE_LENGTH = 0.5
"""Lanes shorter than this [m] are degenerate (SUMO internal stubs) and skipped."""
MIN_AREA = 0.25
"""Walking areas and off-road pieces smaller than this [m²] are dropped."""
DEFAULT_OFF_ROAD_WIDTH = 2.0
"""Width of the off-road strips along road edges [m]."""
EGO_CLASS = "passenger"

RAIL_CLASSES = frozenset(
    {
        "tram",
        "rail_urban",
        "rail",
        "rail_electric",
        "rail_fast",
        "rail_slow",
        "cityrail",
        "lightrail",
        "subway",
    }
)
SERVICE_CLASSES = frozenset(
    {
        "emergency",
        "authority",
        "army",
        "vip",
        "public_emergency",  # SUMO's deprecated aliases
        "public_authority",
        "public_army",
    }
)
"""Privileged motor vehicles that may use lanes closed to everybody else (not "ordinary")."""
BUS_CLASSES = frozenset({"bus", "coach", "public_transport"})
PUBLIC_TRANSPORT_CLASSES = BUS_CLASSES | {"taxi"}
"""The ordinary motor traffic a bus lane may allow (a bus class among it)."""
MOTOR_CLASSES = frozenset(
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
        "custom1",
        "custom2",
        "transport",  # deprecated alias of truck
        "public_transport",  # deprecated alias of bus
    }
    | SERVICE_CLASSES
)
TYPE_ATTRIBUTE = {
    "sidewalk": "sidewalk",
    "walking": "sidewalk",
    "parking": "parking",
    "biking": "bike_lane",
    "shoulder": "shoulder",
    "border": "shoulder",
    "stop": "shoulder",
    "curb": "shoulder",
    "restricted": "shoulder",
    "median": "shoulder",
    "rail": "rail",
    "tram": "rail",
}


@dataclass(frozen=True, eq=False)
class Segment:
    """A lanelet-like piece of space. Geometry in net XY [m], speed [m/s].

    ``left``/``right`` are the bounds seen in the driving direction of ``centerline``;
    ``host_lane`` and ``host_range`` [m along it] tie area segments (parking, bus stop,
    off-road) to the lane beside or under them.
    """

    id: str
    kind: str
    source: str
    edge: str | None
    index: int | None
    attributes: frozenset[str]
    allowed: frozenset[str]
    length: float
    width: float
    speed: float
    centerline: LineString
    left: LineString
    right: LineString
    polygon: Polygon | MultiPolygon
    lane_type: str | None = None
    host_lane: str | None = None
    host_range: tuple[float, float] | None = None

    def has(self, attribute: str) -> bool:
        """True when the segment carries ``attribute``."""
        return attribute in self.attributes


@dataclass(frozen=True)
class Neighbour:
    """A lateral neighbour; ``can_change``: a passenger car may change onto it (dashed line)."""

    segment: str
    can_change: bool


@dataclass(frozen=True, eq=False)
class SegmentMap:
    """Segments and their relations; read-only mappings keyed by segment id."""

    source: str
    segments: Mapping[str, Segment]
    successors: Mapping[str, tuple[str, ...]]
    left: Mapping[str, Neighbour]
    right: Mapping[str, Neighbour]
    opposite: Mapping[str, str]
    skipped: tuple[str, ...]
    location: Location

    def __len__(self) -> int:
        return len(self.segments)

    def __iter__(self) -> Iterator[Segment]:
        return iter(self.segments.values())

    def __getitem__(self, segment_id: str) -> Segment:
        return self.segments[segment_id]

    def with_attribute(self, attribute: str) -> list[Segment]:
        """Segments carrying ``attribute``."""
        return [s for s in self.segments.values() if attribute in s.attributes]

    def count_by_attribute(self) -> dict[str, int]:
        """Number of segments per attribute (every attribute of :data:`ATTRIBUTES`)."""
        counts = dict.fromkeys(ATTRIBUTES, 0)
        for seg in self.segments.values():
            for attribute in seg.attributes:
                counts[attribute] += 1
        return counts

    def count_by_kind(self) -> dict[str, int]:
        """Number of segments per kind (:data:`KINDS`)."""
        counts = dict.fromkeys(KINDS, 0)
        for seg in self.segments.values():
            counts[seg.kind] += 1
        return counts

    @property
    def solid_line_sides(self) -> int:
        """Lane sides with a neighbour that a passenger car may not change onto."""
        return sum(not n.can_change for side in (self.left, self.right) for n in side.values())

    @cached_property
    def predecessors(self) -> Mapping[str, tuple[str, ...]]:
        """Inverse of :attr:`successors`."""
        pred: dict[str, list[str]] = defaultdict(list)
        for src, dsts in self.successors.items():
            for dst in dsts:
                pred[dst].append(src)
        return MappingProxyType({k: tuple(v) for k, v in pred.items()})

    @cached_property
    def _tree(self) -> tuple[shapely.STRtree, tuple[str, ...]]:
        ids = tuple(self.segments)
        return shapely.STRtree([self.segments[i].polygon for i in ids]), ids

    def query(self, geometry: BaseGeometry, predicate: str = "intersects") -> list[Segment]:
        """Segments whose polygon satisfies ``predicate`` with ``geometry`` (STRtree)."""
        tree, ids = self._tree
        return [self.segments[ids[i]] for i in tree.query(geometry, predicate=predicate)]

    @cached_property
    def projection(self) -> NetProjection | None:
        """The net's projection, or None for nets in plain XY."""
        return projection_of(self.location, self.source)

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of all segments [m]."""
        polys = [s.polygon for s in self.segments.values()]
        return tuple(shapely.total_bounds(polys))  # type: ignore[return-value]


def lane_attributes(lane: LaneRecord, beside_driving: bool = False) -> frozenset[str]:
    """The attributes of a SUMO lane (rules in the module docstring).

    ``beside_driving``: a lane next to it on its edge (index ± 1) allows :data:`EGO_CLASS`.
    """
    attrs: set[str] = set()
    if lane.function != "normal":
        attrs.add("junction")
    typed = TYPE_ATTRIBUTE.get((lane.lane_type or "").lower())
    if typed:
        attrs.add(typed)
    allowed = lane.allowed
    ordinary = allowed & MOTOR_CLASSES - SERVICE_CLASSES
    if allowed & RAIL_CLASSES and not ordinary:
        attrs.add("rail")
    if "pedestrian" in allowed and not ordinary:
        attrs.add("sidewalk")
    if "bicycle" in allowed and not ordinary:
        attrs.add("bike_lane")
    if EGO_CLASS in allowed:
        if typed is None:
            attrs.add("driving")
        return frozenset(attrs)
    if ordinary & BUS_CLASSES and ordinary <= PUBLIC_TRANSPORT_CLASSES:
        attrs.add("bus_lane")
    elif typed is None:
        unused = not attrs - {"junction"}  # no pedestrian, bicycle or rail use either
        if ordinary or (unused and allowed & SERVICE_CLASSES and not beside_driving):
            attrs.add("restricted_road")
        elif unused and beside_driving:
            attrs.add("shoulder")
    return frozenset(attrs)


def _beside_driving(net: NetRecord) -> frozenset[str]:
    """Lanes with a neighbour on their edge (index ± 1) that :data:`EGO_CLASS` may use."""
    out = set()
    for edge in net.edges.values():
        for lo, hi in itertools.pairwise(edge.lanes):
            if EGO_CLASS in net.lanes[hi].allowed:
                out.add(lo)
            if EGO_CLASS in net.lanes[lo].allowed:
                out.add(hi)
    return frozenset(out)


def _line(points: np.ndarray) -> LineString:
    return LineString(points)


def polygonal(shape: BaseGeometry) -> Polygon | MultiPolygon:
    """The valid polygonal part of ``shape`` (``make_valid`` may return lines too)."""
    if isinstance(shape, Polygon | MultiPolygon) and shape.is_valid:
        return shape
    fixed = shapely.make_valid(shape)
    parts = [g for g in getattr(fixed, "geoms", [fixed]) if isinstance(g, Polygon | MultiPolygon)]
    if not parts:
        return Polygon()
    return parts[0] if len(parts) == 1 else shapely.union_all(parts)


def _strip_polygon(left: np.ndarray, right: np.ndarray) -> Polygon | MultiPolygon:
    return polygonal(Polygon(np.vstack([left, right[::-1]])))


def _lane_segment(lane: LaneRecord, shape: np.ndarray, beside_driving: bool) -> Segment:
    half = lane.width / 2.0
    if lane.function == "walkingarea":
        return _area_segment(lane, shape)
    left = geom.offset_polyline(shape, half)
    right = geom.offset_polyline(shape, -half)
    return Segment(
        id=lane.id,
        kind="lane",
        source=lane.id,
        edge=lane.edge,
        index=lane.index,
        attributes=lane_attributes(lane, beside_driving),
        allowed=lane.allowed,
        length=lane.length,
        width=lane.width,
        speed=lane.speed,
        centerline=_line(shape),
        left=_line(left),
        right=_line(right),
        polygon=_strip_polygon(left, right),
        lane_type=lane.lane_type,
    )


def _rectangle_bounds(polygon: BaseGeometry) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Right and left bounds (long sides of the minimum rotated rectangle), length, width [m]."""
    rect = np.asarray(polygon.minimum_rotated_rectangle.exterior.coords)[:4]
    sides = np.linalg.norm(np.roll(rect, -1, axis=0) - rect, axis=1)
    a = int(np.argmax(sides[:2]))  # the longer pair of sides: a→a+1 and a+2→a+3
    right = rect[[a, (a + 1) % 4]]
    left = rect[[(a + 3) % 4, (a + 2) % 4]]
    return right, left, float(sides[a]), float(sides[(a + 1) % 4])


def _area_segment(lane: LaneRecord, shape: np.ndarray) -> Segment:
    """A walking area: its outline as polygon, bounds from the minimum rotated rectangle."""
    polygon = polygonal(Polygon(shape))
    right, left, length, width = _rectangle_bounds(polygon)
    return Segment(
        id=lane.id,
        kind="lane",
        source=lane.id,
        edge=lane.edge,
        index=lane.index,
        attributes=lane_attributes(lane),
        allowed=lane.allowed,
        length=length,
        width=width,
        speed=lane.speed,
        centerline=_line((left + right) / 2.0),
        left=_line(left),
        right=_line(right),
        polygon=polygon,
        lane_type=lane.lane_type,
    )


def _lane_shape(lane: LaneRecord) -> np.ndarray | None:
    """Cleaned shape, or None when the lane is degenerate."""
    if lane.function == "walkingarea":
        ok = len(lane.shape) >= 3 and polygonal(Polygon(lane.shape)).area >= MIN_AREA
        return lane.shape if ok else None
    shape = geom.dedupe(lane.shape)
    if len(shape) < 2 or lane.length < MIN_LANE_LENGTH:
        return None
    return shape


def _successors(net: NetRecord, kept: set[str]) -> dict[str, tuple[str, ...]]:
    """Lane successors from connections, splicing over skipped (degenerate) lanes."""
    raw: dict[str, list[str]] = defaultdict(list)
    for c in net.connections:
        nxt = c.via or c.to_lane
        if nxt not in raw[c.from_lane]:
            raw[c.from_lane].append(nxt)

    def resolve(lane: str, seen: frozenset[str]) -> list[str]:
        out: list[str] = []
        for nxt in raw.get(lane, ()):
            if nxt in kept:
                out.append(nxt)
            elif nxt not in seen and nxt in net.lanes:
                out.extend(resolve(nxt, seen | {nxt}))
        return out

    result = {}
    for lane in kept:
        succ = tuple(dict.fromkeys(resolve(lane, frozenset({lane}))))
        if succ:
            result[lane] = succ
    return result


def _neighbours(
    net: NetRecord, kept: set[str]
) -> tuple[dict[str, Neighbour], dict[str, Neighbour]]:
    left: dict[str, Neighbour] = {}
    right: dict[str, Neighbour] = {}
    for edge in net.edges.values():
        if edge.function == "walkingarea":
            continue
        for lo_id, hi_id in zip(edge.lanes, edge.lanes[1:], strict=False):
            if lo_id not in kept or hi_id not in kept:
                continue
            lo, hi = net.lanes[lo_id], net.lanes[hi_id]
            left[lo_id] = Neighbour(hi_id, lo.change_left is None or EGO_CLASS in lo.change_left)
            right[hi_id] = Neighbour(lo_id, hi.change_right is None or EGO_CLASS in hi.change_right)
    return left, right


def _opposites(net: NetRecord, kept: set[str]) -> dict[str, str]:
    """Opposite lanes from ``<neigh>``; where a net has none, from reverse-edge geometry."""
    opposite = {
        lane.id: lane.opposite
        for lane in net.lanes.values()
        if lane.opposite in kept and lane.id in kept
    }
    by_nodes = {(e.from_node, e.to_node): e for e in net.edges.values() if e.function == "normal"}
    for edge in by_nodes.values():
        rev = by_nodes.get((edge.to_node, edge.from_node))
        if rev is None or not edge.lanes or not rev.lanes:
            continue
        a, b = net.lanes[edge.lanes[-1]], net.lanes[rev.lanes[-1]]
        if a.id in opposite or b.id in opposite or a.id not in kept or b.id not in kept:
            continue
        if _adjacent_antiparallel(a, b):
            opposite[a.id] = b.id
            opposite[b.id] = a.id
    return opposite


def _adjacent_antiparallel(a: LaneRecord, b: LaneRecord) -> bool:
    """Lanes side by side (centre distance ≈ half widths) in opposite directions."""
    gap = LineString(a.shape).distance(shapely.Point(*b.shape[len(b.shape) // 2]))
    da = a.shape[-1] - a.shape[0]
    db = b.shape[-1] - b.shape[0]
    antiparallel = float(np.dot(da, db)) < -0.7 * np.linalg.norm(da) * np.linalg.norm(db)
    return antiparallel and gap <= (a.width + b.width) / 2.0 + 0.5


def _place_segment(place: StoppingPlaceRecord, host: Segment) -> Segment:
    """A parkingArea (beside the lane unless on-road) or bus stop (on the lane)."""
    line = np.asarray(host.centerline.coords)
    scale = host.centerline.length / host.length if host.length > 0 else 1.0
    piece = geom.substring(line, place.start * scale, place.end * scale)
    if place.kind == "busStop":
        width, offset, kind, attrs = host.width, 0.0, "bus_stop", {"bus_stop"}
    else:
        width = place.width or DEFAULT_PARKING_WIDTH
        offset = 0.0 if place.on_road else -(host.width + width) / 2.0
        kind, attrs = "parking_area", {"parking"}
    center = geom.offset_polyline(piece, offset)
    left = geom.offset_polyline(center, width / 2.0)
    right = geom.offset_polyline(center, -width / 2.0)
    polygon = _strip_polygon(left, right)
    if place.spaces:
        polygon = shapely.union_all([polygon, *(_space_box(s) for s in place.spaces)])
    return Segment(
        id=f"{place.kind}:{place.id}",
        kind=kind,
        source=place.id,
        edge=host.edge,
        index=None,
        attributes=frozenset(attrs),
        allowed=host.allowed,
        length=place.end - place.start,
        width=width,
        speed=host.speed,
        centerline=_line(center),
        left=_line(left),
        right=_line(right),
        polygon=polygon,
        host_lane=host.id,
        host_range=(place.start, place.end),
    )


def _space_box(space: ParkingSpace) -> Polygon:
    """Box of an explicit parking space; SUMO's angle is degrees clockwise from north."""
    heading = math.radians(90.0 - space.angle)
    d = np.array([math.cos(heading), math.sin(heading)])
    n = np.array([-d[1], d[0]])
    c = np.array([space.x, space.y])
    hw, ln = space.width / 2.0, space.length
    return Polygon([c - n * hw, c + n * hw, c + n * hw - d * ln, c - n * hw - d * ln])


def _off_road_segments(
    net: NetRecord,
    lanes: Mapping[str, Segment],
    opposite: Mapping[str, str],
    obstacles: list[BaseGeometry],
    width: float,
) -> list[Segment]:
    """Strips of ``width`` [m] beyond the outer lanes of every road edge, minus what lies there."""
    strips: list[tuple[str, Segment, float]] = []
    for edge in net.edges.values():
        members = [lanes[i] for i in edge.lanes if i in lanes]
        if edge.function != "normal" or not any(s.has("driving") for s in members):
            continue
        strips.append(("right", members[0], -1.0))
        if members[-1].id not in opposite:
            strips.append(("left", members[-1], 1.0))
    if not strips:
        return []
    raw = []
    for _side, seg, sign in strips:
        line = np.asarray(seg.centerline.coords)
        inner = geom.offset_polyline(line, sign * seg.width / 2.0)
        outer = geom.offset_polyline(line, sign * (seg.width / 2.0 + width))
        raw.append(
            (
                inner,
                outer,
                _strip_polygon(inner, outer) if sign < 0 else _strip_polygon(outer, inner),
            )
        )
    blockers = [s.polygon for s in lanes.values()] + obstacles
    tree = shapely.STRtree(blockers)
    polys = np.array([r[2] for r in raw], dtype=object)
    src, dst = tree.query(polys, predicate="intersects")
    hits: dict[int, list[int]] = defaultdict(list)
    for i, j in zip(src.tolist(), dst.tolist(), strict=True):
        hits[i].append(j)
    out = []
    for i, ((side, seg, sign), (inner, outer, poly)) in enumerate(zip(strips, raw, strict=True)):
        if hits.get(i):
            cut = shapely.union_all([blockers[j] for j in hits[i]])
            poly = polygonal(poly.difference(cut, grid_size=0.01))
        if poly.is_empty or poly.area < 4 * MIN_AREA:
            continue
        center = (inner + outer) / 2.0
        left, right = (inner, outer) if sign < 0 else (outer, inner)
        out.append(
            Segment(
                id=f"off_road:{seg.edge}:{side}",
                kind="off_road",
                source=seg.edge or "",
                edge=seg.edge,
                index=None,
                attributes=frozenset({"off_road"}),
                allowed=frozenset(),
                length=seg.length,
                width=width,
                speed=seg.speed,
                centerline=_line(center),
                left=_line(left),
                right=_line(right),
                polygon=poly,
                host_lane=seg.id,
                host_range=(0.0, seg.length),
            )
        )
    return out


def _polygon_geometries(
    additional: AdditionalRecord, projection: NetProjection | None, source: str
) -> tuple[list[Polygon], list[tuple[str, Polygon]]]:
    """Buildings (to cut from off-road strips) and parking polygons from additional files."""
    buildings, parking = [], []
    for poly in additional.polygons:
        shape = poly.shape
        if poly.geo:
            if projection is None:
                raise NetworkFileError(
                    located(poly.file, f"poly {poly.id}", f"geo=1 but {source} has no projection")
                )
            shape = projection.from_lonlat(shape)
        polygon = polygonal(Polygon(shape))
        kind = poly.type.lower()
        if "building" in kind:
            buildings.append(polygon)
        elif "parking" in kind:
            parking.append((poly.id, polygon))
    return buildings, parking


def _parking_poly_segment(poly_id: str, polygon: Polygon) -> Segment:
    right, left, length, width = _rectangle_bounds(polygon)
    return Segment(
        id=f"poly:{poly_id}",
        kind="parking_poly",
        source=poly_id,
        edge=None,
        index=None,
        attributes=frozenset({"parking"}),
        allowed=frozenset(),
        length=length,
        width=width,
        speed=2.8,
        centerline=_line((left + right) / 2.0),
        left=_line(left),
        right=_line(right),
        polygon=polygon,
    )


def build_segment_map(
    net: NetRecord,
    additional: AdditionalRecord | None = None,
    off_road_width: float = DEFAULT_OFF_ROAD_WIDTH,
) -> SegmentMap:
    """Build the segment map from parsed records (pure: no file access)."""
    additional = additional or AdditionalRecord()
    lanes: dict[str, Segment] = {}
    skipped: list[str] = []
    beside = _beside_driving(net)
    for lane in net.lanes.values():
        shape = _lane_shape(lane)
        if shape is None:
            skipped.append(lane.id)
            continue
        lanes[lane.id] = _lane_segment(lane, shape, lane.id in beside)
    kept = set(lanes)
    opposite = _opposites(net, kept)
    left, right = _neighbours(net, kept)
    projection = projection_of(net.location, net.path)
    buildings, parking_polys = _polygon_geometries(additional, projection, net.path)
    junctions = [polygonal(Polygon(j.shape)) for j in net.junctions.values() if len(j.shape) >= 3]
    segments = dict(lanes)
    for place in additional.stopping_places:
        if place.lane not in lanes:
            skipped.append(f"{place.kind}:{place.id}")
            continue
        seg = _place_segment(place, lanes[place.lane])
        segments[seg.id] = seg
    for poly_id, polygon in parking_polys:
        seg = _parking_poly_segment(poly_id, polygon)
        segments[seg.id] = seg
    if off_road_width > 0:
        for seg in _off_road_segments(net, lanes, opposite, buildings + junctions, off_road_width):
            segments[seg.id] = seg
    log.debug("%s: %d segments, %d skipped", net.path, len(segments), len(skipped))
    return SegmentMap(
        source=net.path,
        segments=MappingProxyType(segments),
        successors=MappingProxyType(_successors(net, kept)),
        left=MappingProxyType(left),
        right=MappingProxyType(right),
        opposite=MappingProxyType(opposite),
        skipped=tuple(skipped),
        location=net.location,
    )


def load_segment_map(
    net_path: str | Path,
    additional: Iterable[str | Path] = (),
    off_road_width: float = DEFAULT_OFF_ROAD_WIDTH,
    cache: str | Path | None = None,
) -> SegmentMap:
    """Read a SUMO net (``.net.xml[.gz]``) and additional files into a :class:`SegmentMap`.

    Parameters
    ----------
    net_path
        The network file.
    additional
        Additional files with ``parkingArea``, ``busStop`` and ``poly`` elements
        (``type`` containing ``building`` cuts off-road strips; ``parking`` adds a segment).
    off_road_width
        Width of the off-road strips [m]; 0 disables them.
    cache
        A folder for built maps (None: build every time). A map is kept there under the hash
        of the net's and the additional files' content, ``off_road_width`` and the code that
        builds it (:func:`cache_key`), and loaded from there while they are unchanged; a
        cache file that cannot be read is rebuilt.

    Raises
    ------
    NetworkFileError
        A missing, malformed or inconsistent file (the message names file and problem).
    """
    if cache is not None:
        return _cached_segment_map(Path(net_path), [Path(p) for p in additional],
                                   off_road_width, Path(cache))  # fmt: skip
    net = read_net(net_path)
    extra = read_additional(additional, net)
    return build_segment_map(net, extra, off_road_width)


# --- the cache of built maps ---------------------------------------------------------------

CACHE_FORMAT = 1
"""Version of the cache files' layout (part of the key)."""
CACHE_MAGIC = b"dcpp_sumo segment map\n"
MAX_CACHED_BYTES = 256 * 1024 * 1024
"""A cached map larger than this [bytes] is neither written nor read (docs/guarantees.md)."""
_GEOMETRY_FIELDS = ("centerline", "left", "right", "polygon")
_SEGMENT_FIELDS = tuple(f.name for f in fields(Segment))
_code: bytes | None = None


def _code_digest() -> bytes:
    """Hash of what a map is made by: the source of the modules that build it, the vehicle
    classes sumolib knows and the geometry library's versions (GEOS decides buffers and
    repairs)."""
    global _code
    if _code is None:
        extra = " ".join(sorted(ALL_CLASSES))
        extra += f"{shapely.__version__} {shapely.geos_version_string}"
        _code = cache.code_digest((sys.modules[__name__], sumo_reader, geom, geo, cache), extra)
    return _code


def cache_key(net_path: Path, additional: Iterable[Path], off_road_width: float) -> str:
    """The key a map is cached under: the content of the net and of each additional file (in
    order), ``off_road_width`` and :func:`_code_digest` (hex). InputError when a file cannot
    be read."""
    return cache.content_key((net_path, *additional), _code_digest(),
                             f"{CACHE_FORMAT} {off_road_width!r}",
                             sumo_reader.MAX_XML_BYTES)  # fmt: skip


def _cached_segment_map(net_path: Path, additional: list[Path], off_road_width: float,
                        folder: Path) -> SegmentMap:  # fmt: skip
    """The map from ``folder`` when an entry there has its key; else built and stored there
    (:meth:`dcpp_sumo.cache.Cache.cached`)."""
    try:
        key = cache_key(net_path, additional, off_road_width)
    except InputError:  # the reader names the file and the problem
        return load_segment_map(net_path, additional, off_road_width)
    return cache.Cache(folder, "segment-map", MAX_CACHED_BYTES, log).cached(
        cache.entry_name(net_path.name.split(".")[0], key, ".segments"), key,
        lambda: load_segment_map(net_path, additional, off_road_width),
        lambda segment_map: encode_segment_map(segment_map, key),
        lambda data: decode_segment_map(data, key, str(net_path)),
    )  # fmt: skip


def encode_segment_map(segment_map: SegmentMap, key: str) -> bytes:
    """The cache file of ``segment_map`` under ``key``: :data:`CACHE_MAGIC`, the key, a
    SHA-256 of the payload, and the payload: the map as plain data (tuples, dicts, strings,
    numbers, frozensets; every geometry as WKB), pickled."""
    shared: dict[frozenset, frozenset] = {}  # equal sets stored once
    rows, shapes = [], []
    for seg in segment_map.segments.values():
        row = []
        for name in _SEGMENT_FIELDS:
            value = getattr(seg, name)
            if name in _GEOMETRY_FIELDS:
                shapes.append(value)
                value = None
            elif isinstance(value, frozenset):
                value = shared.setdefault(value, value)
            row.append(value)
        rows.append(tuple(row))
    loc = segment_map.location
    state = {
        "fields": _SEGMENT_FIELDS,
        "segments": rows,
        "wkb": list(shapely.to_wkb(np.array(shapes, dtype=object))),
        "successors": dict(segment_map.successors),
        "left": {k: (n.segment, n.can_change) for k, n in segment_map.left.items()},
        "right": {k: (n.segment, n.can_change) for k, n in segment_map.right.items()},
        "opposite": dict(segment_map.opposite),
        "skipped": segment_map.skipped,
        "location": (loc.net_offset, loc.conv_boundary, loc.proj),
    }
    return cache.encode(CACHE_MAGIC, key, state)


def decode_segment_map(data: bytes, key: str, source: str) -> SegmentMap:
    """The map of a cache file made by :func:`encode_segment_map` under ``key`` (its net now
    read from ``source``). ValueError (or another exception of the decoder) when the file is
    not that: another key, a damaged payload, another layout."""
    state = cache.decode(CACHE_MAGIC, data, key)
    if tuple(state["fields"]) != _SEGMENT_FIELDS:
        raise ValueError("another layout")
    shapes = shapely.from_wkb(state["wkb"])
    at = {name: i for i, name in enumerate(_SEGMENT_FIELDS)}
    n_geom = len(_GEOMETRY_FIELDS)
    segments: dict[str, Segment] = {}
    for i, row in enumerate(state["segments"]):
        values = dict(zip(_SEGMENT_FIELDS, row, strict=True))
        for j, name in enumerate(_GEOMETRY_FIELDS):
            values[name] = shapes[i * n_geom + j]
        segments[row[at["id"]]] = Segment(**values)
    offset, boundary, proj = state["location"]
    return SegmentMap(
        source=source,
        segments=MappingProxyType(segments),
        successors=MappingProxyType(state["successors"]),
        left=MappingProxyType({k: Neighbour(*v) for k, v in state["left"].items()}),
        right=MappingProxyType({k: Neighbour(*v) for k, v in state["right"].items()}),
        opposite=MappingProxyType(state["opposite"]),
        skipped=tuple(state["skipped"]),
        location=Location(tuple(offset), tuple(boundary), proj),
    )
