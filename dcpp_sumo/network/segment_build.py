"""Building the segment map from parsed records (pure: no file access): lanes and walking
areas, parking areas and bus stops on their lanes, parking polygons, off-road strips beside
the outer lanes of road edges (minus buildings, junctions and lanes), and the relations
(successors over skipped lanes, neighbours, opposite lanes)."""

from __future__ import annotations

import logging
import math
from collections import defaultdict
from collections.abc import Mapping
from types import MappingProxyType

import numpy as np
import shapely
import shapely.ops
from shapely.geometry import LineString, MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from dcpp_sumo.errors import NetworkFileError, located
from dcpp_sumo.network import geometry as geom
from dcpp_sumo.network.geo import NetProjection, projection_of
from dcpp_sumo.network.lane_attributes import EGO_CLASS, beside_driving, lane_attributes
from dcpp_sumo.network.segment_map import Neighbour, Segment, SegmentMap
from dcpp_sumo.network.sumo_reader import (
    DEFAULT_PARKING_WIDTH,
    AdditionalRecord,
    LaneRecord,
    NetRecord,
    ParkingSpace,
    StoppingPlaceRecord,
)

log = logging.getLogger(__name__)

MIN_LANE_LENGTH = 0.5
"""Lanes shorter than this [m] are degenerate (SUMO internal stubs) and skipped."""
MIN_AREA = 0.25
"""Walking areas and off-road pieces smaller than this [m²] are dropped."""
DEFAULT_OFF_ROAD_WIDTH = 2.0
"""Width of the off-road strips along road edges [m]."""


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
            poly = _without_slivers(polygonal(poly.difference(cut)))
        if poly.is_empty or poly.area < 4 * MIN_AREA:
            continue
        center = (inner + outer) / 2.0
        left, right = _outline_bounds(poly, *((inner, outer) if sign < 0 else (outer, inner)))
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


def _without_slivers(poly: Polygon | MultiPolygon) -> Polygon | MultiPolygon:
    """``poly`` without the parts under :data:`MIN_AREA` (slivers an exact cut leaves)."""
    parts = [p for p in getattr(poly, "geoms", [poly]) if p.area >= MIN_AREA]
    if len(parts) == len(getattr(poly, "geoms", [poly])):
        return poly
    return parts[0] if len(parts) == 1 else MultiPolygon(parts)


def _ring_piece(ring: LineString, d0: float, d1: float) -> np.ndarray:
    """The closed ``ring`` from ``d0`` to ``d1`` [m along it], forward, wrapping at its start."""
    if d1 >= d0:
        return np.asarray(shapely.ops.substring(ring, d0, d1).coords)
    head = np.asarray(shapely.ops.substring(ring, d0, ring.length).coords)
    return np.vstack([head, np.asarray(shapely.ops.substring(ring, 0.0, d1).coords)[1:]])


def _ways(ring: LineString, a: float, b: float, raw: LineString) -> tuple[np.ndarray, ...]:
    """The two ways round ``ring`` from ``a`` to ``b`` [m along it], the one nearer to ``raw``
    first."""
    ways = (_ring_piece(ring, a, b), _ring_piece(ring, b, a)[::-1])
    near = [float(np.mean(shapely.distance(shapely.points(w), raw))) for w in ways]
    return ways if near[0] <= near[1] else ways[::-1]


def _outline_bounds(
    poly: Polygon | MultiPolygon, left: np.ndarray, right: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Left and right bounds whose outline (left, then right backwards) is exactly ``poly``:
    pieces of its exterior ring from the points nearest to the raw bounds' first points to those
    nearest to their last ones; where that outline is not ``poly`` (a cut end), the ring split at
    the ends of the raw centre line instead. The raw bounds for a strip in several parts or with
    holes (no pair of lines outlines it)."""
    if not isinstance(poly, Polygon) or poly.interiors:
        return left, right
    ring = LineString(poly.exterior.coords)
    at = [ring.project(shapely.Point(p)) for p in (left[0], left[-1], right[0], right[-1])]
    pair = (_ways(ring, *at[:2], LineString(left))[0], _ways(ring, *at[2:], LineString(right))[0])
    if all(len(p) >= 2 for p in pair):
        outline = polygonal(Polygon(np.vstack([pair[0], pair[1][::-1]])))
        if outline.symmetric_difference(poly).area < 1e-6:
            return pair
    a = ring.project(shapely.Point((left[0] + right[0]) / 2.0))
    b = ring.project(shapely.Point((left[-1] + right[-1]) / 2.0))
    if abs(a - b) < 1e-9:
        return left, right
    return _ways(ring, a, b, LineString(left))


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
    beside = beside_driving(net)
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
