"""Segment map ↔ CommonRoad lanelet network (commonroad-io).

Export: every lane-like segment of a region becomes a lanelet (walking areas, whose outline
is no strip, are left out). Its types come from the Lanelet2 subtype of the segment
(:func:`dcpp_sumo.network.lanelet2_export.lanelet_subtype`, the one mapping of our attributes
to lanelet kinds) through :data:`SUBTYPE_TYPES`, plus ``intersection`` on junction lanes and
``restricted`` on restricted roads. Area segments get :data:`AREA_TYPES`. Bounds facing a
neighbour (same direction: ``segment_map.left``; opposite direction: ``segment_map.opposite``)
are made one line (their mean), and a successor's first bound points are its predecessor's
last ones when they lie within :data:`SNAP` m, so that the network has no slits; no vertex is
moved otherwise and a bound point on another lanelet's bound is a point of both (the outline is
the segment's, docs/commonroad.md "Lanelet geometry"). Line markings:
dashed where a passenger car may change (and towards the oncoming lane), solid where it may
not, a curb between a sidewalk and a lane, none on junction lanes and area outlines.

Import: :func:`to_segment_map` maps the lanelet types back (:data:`TYPE_ATTRIBUTES`); a
lanelet of an area type that is nobody's lane and lies beside one becomes an area beside that
lane again (:mod:`~dcpp_sumo.commonroad.areas`: an off-road strip, parking area, bus stop).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import shapely
from commonroad.scenario.lanelet import Lanelet, LaneletNetwork, LaneletType, LineMarking
from shapely.geometry import LineString, Polygon

from dcpp_sumo.commonroad import areas
from dcpp_sumo.network import lanelet2_export
from dcpp_sumo.network.segments import Neighbour, Segment, SegmentMap, polygonal
from dcpp_sumo.network.sumo_reader import GeoReference

SUBTYPE_TYPES = {
    "road": {LaneletType.URBAN},
    "crosswalk": {LaneletType.CROSSWALK},
    "walkway": {LaneletType.SIDEWALK},
    "shared_walkway": {LaneletType.SIDEWALK, LaneletType.BICYCLE_LANE},
    "bus_lane": {LaneletType.BUS_LANE},
    "bicycle_lane": {LaneletType.BICYCLE_LANE},
    "rail": {LaneletType.RESTRICTED},
    "parking": {LaneletType.PARKING},
    "emergency_lane": {LaneletType.SHOULDER},
    "road_shoulder": {LaneletType.SHOULDER},
}
"""Lanelet2 subtype of a lane segment → CommonRoad lanelet types."""
AREA_TYPES = {
    "parking_area": {LaneletType.PARKING},
    "parking_poly": {LaneletType.PARKING},
    "bus_stop": {LaneletType.BUS_STOP},
    "off_road": {LaneletType.BORDER},
}
"""Area segment kind → CommonRoad lanelet types."""
TYPE_ATTRIBUTES = {
    LaneletType.SIDEWALK: "sidewalk",
    LaneletType.CROSSWALK: "sidewalk",
    LaneletType.BUS_LANE: "bus_lane",
    LaneletType.BUS_STOP: "bus_stop",
    LaneletType.BICYCLE_LANE: "bike_lane",
    LaneletType.PARKING: "parking",
    LaneletType.SHOULDER: "shoulder",
    LaneletType.RESTRICTED: "restricted_road",
    LaneletType.BORDER: "off_road",
    LaneletType.INTERSECTION: "junction",
}
"""CommonRoad lanelet type → our attribute (import); any other type is ``driving``."""
NON_NOMINAL = frozenset(TYPE_ATTRIBUTES) - {LaneletType.INTERSECTION}
"""Lanelet types outside the nominal ODD (every type of an O+ area parameter)."""
PARAMETER_TYPES = {
    "sidewalk": {LaneletType.SIDEWALK, LaneletType.CROSSWALK},
    "bus_lane": {LaneletType.BUS_LANE},
    "bus_stop": {LaneletType.BUS_STOP},
    "bike_lane": {LaneletType.BICYCLE_LANE},
    "parking": {LaneletType.PARKING},
    "shoulder": {LaneletType.SHOULDER},
    "restricted_road": {LaneletType.RESTRICTED},
    "off_road": {LaneletType.BORDER},
}
"""O+ area parameter → the lanelet types it opens."""
ATTRIBUTE_CLASSES = {
    "driving": frozenset({"passenger", "private", "taxi", "bus", "truck", "delivery"}),
    "sidewalk": frozenset({"pedestrian"}),
    "bus_lane": frozenset({"bus", "coach", "taxi"}),
    "bike_lane": frozenset({"bicycle"}),
    "restricted_road": frozenset({"delivery"}),
}
"""Who may use an imported lanelet, by attribute (none: nobody, e.g. parking, shoulder)."""
SNAP = 0.6
"""Successor bound ends within this [m] of their predecessor's are joined (our corridor closes
gaps under 0.6 m too)."""
POINT_STEP = 2.0
"""Vertices of a bound are at most this [m] apart (points added on longer pieces)."""
ON_LINE = 1e-6
"""A vertex this close [m] to the line of a neighbouring lanelet's bound lies on it."""
DEFAULT_SPEED = 13.89
"""Speed [m/s] of imported lanelets (CommonRoad keeps speed limits in traffic signs)."""


@dataclass(frozen=True)
class ExportedNetwork:
    """The lanelet network and the ids: segment id ↔ lanelet id."""

    network: LaneletNetwork
    lanelet_ids: Mapping[str, int]

    @property
    def segment_ids(self) -> dict[int, str]:
        return {v: k for k, v in self.lanelet_ids.items()}


def lanelet_types(segment: Segment) -> set[LaneletType]:
    """The CommonRoad types of a segment (module docstring)."""
    if segment.kind != "lane":
        return set(AREA_TYPES[segment.kind])
    types = set(SUBTYPE_TYPES[lanelet2_export.lanelet_subtype(segment)])
    if segment.has("junction"):
        types.add(LaneletType.INTERSECTION)
    if segment.has("restricted_road"):
        types = {LaneletType.RESTRICTED} | (types & {LaneletType.INTERSECTION})
    return types


def exportable(segment: Segment) -> bool:
    """Lane-like segments (walking areas and unknown kinds are left out)."""
    if segment.kind == "lane":
        return not lanelet2_export.is_walking_area(segment)
    return segment.kind in AREA_TYPES


def _params(points: np.ndarray) -> np.ndarray:
    """Normalised arc length (0 … 1) at each point of a polyline."""
    run = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    return run / run[-1] if run[-1] > 0 else np.linspace(0.0, 1.0, len(points))


def _at(points: np.ndarray, params: np.ndarray) -> np.ndarray:
    """The polyline's points at normalised arc lengths ``params``."""
    line = LineString(points)
    return shapely.get_coordinates(shapely.line_interpolate_point(line, params, normalized=True))


def _densified(points: np.ndarray) -> np.ndarray:
    """Points added on every piece longer than :data:`POINT_STEP`, each from its own two ends
    only (a line two lanelets share gets the same points in both)."""
    out = [points[:1]]
    for a, b in itertools.pairwise(points):
        k = int(np.ceil(np.linalg.norm(b - a) / POINT_STEP))
        t = np.arange(1, k + 1)[:, None] / max(k, 1)
        out.append(a + (b - a) * t)
    return np.vstack(out)


def _paired(left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both bounds with one count and every vertex kept: walking both by normalised arc length,
    a bound repeats its vertex while the other one catches up (no point moves, so the lanelet's
    outline is exactly the two lines)."""
    pl, pr = _params(left), _params(right)
    i = j = 0
    li, ri = [0], [0]
    while i < len(left) - 1 or j < len(right) - 1:
        ni = pl[i + 1] if i < len(left) - 1 else np.inf
        nj = pr[j + 1] if j < len(right) - 1 else np.inf
        if abs(ni - nj) < 1e-9:
            i, j = i + 1, j + 1
        elif ni < nj:
            i += 1
        else:
            j += 1
        li.append(i)
        ri.append(j)
    return left[li], right[ri]


def _with_points(line: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``line`` with those of ``points`` that lie on it (within :data:`ON_LINE`) and are no
    vertex of it yet added as vertices, in their order along it (exact coordinates)."""
    geometry = LineString(line)
    pts = shapely.points(points)
    on = points[shapely.distance(pts, geometry) < ON_LINE]
    if not len(on):
        return line
    at_old = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
    at_new = shapely.line_locate_point(geometry, shapely.points(on))
    gap = np.abs(at_new[:, None] - at_old[None, :]).min(axis=1)
    on, at_new = on[gap > 1e-9], at_new[gap > 1e-9]
    if not len(on):
        return line
    order = np.argsort(np.concatenate([at_old, at_new]), kind="stable")
    return np.vstack([line, on])[order]


def _share_vertices(bounds: dict[str, list[np.ndarray]]) -> None:
    """Every vertex of a bound that lies on another bound (within :data:`ON_LINE`) becomes a
    vertex of that one too, so that lanelets meeting along a line have the same points on it
    and their union no slit: an off-road strip's bound comes from its cut outline, whose
    corners on a lane's edge (its own lane's, another edge's) that lane's bound lacks."""
    keys = [(sid, k) for sid in bounds for k in (0, 1)]
    points = np.vstack([bounds[sid][k] for sid, k in keys])
    tree = shapely.STRtree(shapely.points(points))
    lines = [LineString(bounds[sid][k]) for sid, k in keys]
    line_of, point_of = tree.query(lines, predicate="dwithin", distance=ON_LINE)
    found: dict[int, list[int]] = {}
    for li, pi in zip(line_of.tolist(), point_of.tolist(), strict=True):
        found.setdefault(li, []).append(pi)
    bases: dict[int, tuple[np.ndarray, list[int]]] = {}  # a shared line stays one array
    for i, (sid, k) in enumerate(keys):
        b = bounds[sid][k]
        base = b.base if b.base is not None and b.strides[0] < 0 else b
        bases.setdefault(id(base), (base, []))[1].append(i)
    for base, users in bases.values():
        hits = [p for i in users for p in found.get(i, ())]
        if not hits:
            continue
        line = _with_points(base, points[hits])
        for i in users:
            sid, k = keys[i]
            bounds[sid][k] = line if bounds[sid][k].strides[0] > 0 else line[::-1]


def _facing(bounds: dict[str, list[np.ndarray]], strip: Segment) -> tuple[np.ndarray, ...]:
    """The bound of an off-road strip's lane that faces the strip, and the strip's."""
    mine, theirs = (0, 1) if strip.id.endswith(":right") else (1, 0)  # segment_build's ids
    return bounds[strip.host_lane][theirs], bounds[strip.id][mine]


def _join(segment_map: SegmentMap, bounds: dict[str, list[np.ndarray]], kept: set[str]) -> None:
    """Facing bounds of neighbours made one line: their mean, the same array in both."""
    for sid in sorted(kept):
        nb = segment_map.left.get(sid)
        if nb is not None and nb.segment in kept:  # my left = its right
            mine, other = bounds[sid][0], bounds[nb.segment][1]
            mean = (mine + _at(other, _params(mine))) / 2
            bounds[sid][0] = bounds[nb.segment][1] = mean
        opp = segment_map.opposite.get(sid)
        if opp is not None and opp in kept and sid < opp:  # my left = its left, reversed
            mine, other = bounds[sid][0], bounds[opp][0]
            mean = (mine + _at(other[::-1], _params(mine))) / 2
            bounds[sid][0], bounds[opp][0] = mean, mean[::-1]


def _snap(segment_map: SegmentMap, bounds: dict[str, list[np.ndarray]], kept: set[str]) -> None:
    """A successor's first bound points become its predecessor's last ones within :data:`SNAP`
    (in place: a shared line moves in every lanelet that has it)."""
    for sid in sorted(kept):
        for nxt in segment_map.successors.get(sid, ()):
            if nxt not in kept:
                continue
            for side in (0, 1):
                end, start = bounds[sid][side][-1], bounds[nxt][side][0]
                if np.linalg.norm(end - start) < SNAP:
                    bounds[nxt][side][0] = end


def _densify_all(bounds: dict[str, list[np.ndarray]]) -> None:
    """Every bound :func:`_densified`, a line two lanelets share (one array, or its reversed
    view for an opposite lane) once, so that it stays one line."""
    done: dict[int, np.ndarray] = {}

    def dense(b: np.ndarray) -> np.ndarray:
        if b.base is not None and b.strides[0] < 0:  # an opposite lane's view, reversed
            return dense(b.base)[::-1]
        if id(b) not in done:
            done[id(b)] = _densified(b)
        return done[id(b)]

    for pair in bounds.values():
        pair[:] = [dense(b) for b in pair]


def _bounds(segment_map: SegmentMap, ids: list[str]) -> dict[str, list[np.ndarray]]:
    """[left, right] of each segment: its own lines (an off-road strip's outline it exactly,
    see ``segment_build``), neighbours :func:`_join`-ed, :func:`_densify_all`, vertices on
    other bounds shared (:func:`_share_vertices`), successors :func:`_snap`-ped (a strip's corner on
    its lane's end follows; densified first, so a snap tilts ≤ :data:`POINT_STEP` of a bound),
    then :func:`_paired`."""
    bounds = {}
    for sid in ids:
        seg = segment_map[sid]
        bounds[sid] = [shapely.get_coordinates(seg.left), shapely.get_coordinates(seg.right)]
    kept = set(ids)
    _join(segment_map, bounds, kept)
    _densify_all(bounds)
    _share_vertices(bounds)
    shared = []
    for sid in ids:
        seg = segment_map[sid]
        if seg.kind == "off_road" and seg.host_lane in kept:
            lane, line = _facing(bounds, seg)
            shared.append((sid, lane, lane[[0, -1]].copy(), line))
    _snap(segment_map, bounds, kept)
    for sid, lane, ends, line in shared:
        for k in (0, -1):
            if np.array_equal(line[k], ends[k]) and not np.array_equal(line[k], lane[k]):
                old, line[k] = line[k].copy(), lane[k]
                if not Polygon(np.vstack([bounds[sid][0], bounds[sid][1][::-1]])).is_valid:
                    line[k] = old  # the strip's cut outline near the corner: it stays
    return {sid: list(_paired(*bounds[sid])) for sid in ids}


def _marking(segment_map: SegmentMap, seg: Segment, side: str, kept: set[str]) -> LineMarking:
    if seg.kind != "lane" or seg.has("junction"):
        return LineMarking.NO_MARKING
    nb = (segment_map.left if side == "left" else segment_map.right).get(seg.id)
    if nb is not None and nb.segment in kept:
        if seg.has("sidewalk") != segment_map[nb.segment].has("sidewalk"):
            return LineMarking.CURB
        return LineMarking.DASHED if nb.can_change else LineMarking.SOLID
    if side == "left" and segment_map.opposite.get(seg.id) in kept:
        return LineMarking.DASHED
    return LineMarking.SOLID


def to_lanelet_network(
    segment_map: SegmentMap, segment_ids: Iterable[str], first_id: int = 1000
) -> ExportedNetwork:
    """The lanelets of ``segment_ids`` (those :func:`exportable`), ids from ``first_id``."""
    ids = sorted(s for s in set(segment_ids) if exportable(segment_map[s]))
    kept = set(ids)
    lid = {sid: first_id + i for i, sid in enumerate(ids)}
    bounds = _bounds(segment_map, ids)
    network = LaneletNetwork()
    for sid in ids:
        seg = segment_map[sid]
        left, right = bounds[sid]
        nb_left, nb_right = segment_map.left.get(sid), segment_map.right.get(sid)
        opp = segment_map.opposite.get(sid)
        adj_left, same_left = None, None
        if nb_left is not None and nb_left.segment in kept:
            adj_left, same_left = lid[nb_left.segment], True
        elif opp in kept:
            adj_left, same_left = lid[opp], False
        adj_right = lid[nb_right.segment] if nb_right and nb_right.segment in kept else None
        network.add_lanelet(
            Lanelet(
                left_vertices=left,
                center_vertices=(left + right) / 2,
                right_vertices=right,
                lanelet_id=lid[sid],
                predecessor=[lid[p] for p in segment_map.predecessors.get(sid, ()) if p in kept],
                successor=[lid[s] for s in segment_map.successors.get(sid, ()) if s in kept],
                adjacent_left=adj_left,
                adjacent_left_same_direction=same_left,
                adjacent_right=adj_right,
                adjacent_right_same_direction=True if adj_right is not None else None,
                line_marking_left_vertices=_marking(segment_map, seg, "left", kept),
                line_marking_right_vertices=_marking(segment_map, seg, "right", kept),
                lanelet_type=lanelet_types(seg),
            )
        )
    return ExportedNetwork(network, MappingProxyType(lid))


# --- import ----------------------------------------------------------------------------------


def attributes_of(types: Iterable[LaneletType]) -> frozenset[str]:
    """Our attributes of a lanelet with ``types`` (:data:`TYPE_ATTRIBUTES`)."""
    attrs = {TYPE_ATTRIBUTES[t] for t in types if t in TYPE_ATTRIBUTES}
    if not attrs - {"junction"}:
        attrs.add("driving")
    return frozenset(attrs)


def _allowed(attrs: frozenset[str]) -> frozenset[str]:
    out: set[str] = set()
    for attribute in attrs:
        out |= ATTRIBUTE_CLASSES.get(attribute, frozenset())
    return frozenset(out)


def segment_id(lanelet_id: int) -> str:
    """Our segment id of an imported lanelet."""
    return f"lanelet{lanelet_id}"


def _segment(lanelet: Lanelet) -> Segment:
    attrs = attributes_of(lanelet.lanelet_type)
    left, right = np.asarray(lanelet.left_vertices), np.asarray(lanelet.right_vertices)
    centre = LineString(np.asarray(lanelet.center_vertices))
    polygon = polygonal(Polygon(np.vstack([left, right[::-1]])))
    width = polygon.area / centre.length if centre.length > 0 else 0.0  # pairs may be skewed
    return Segment(
        id=segment_id(lanelet.lanelet_id),
        kind="lane",
        source=segment_id(lanelet.lanelet_id),
        edge=None,
        index=None,
        attributes=attrs,
        allowed=_allowed(attrs),
        length=centre.length,
        width=width,
        speed=DEFAULT_SPEED,
        centerline=centre,
        left=LineString(left),
        right=LineString(right),
        polygon=polygon,
    )


def _can_change(marking: LineMarking) -> bool:
    return marking in (LineMarking.DASHED, LineMarking.BROAD_DASHED)


def to_segment_map(network: LaneletNetwork, source: str) -> SegmentMap:
    """A segment map of a CommonRoad lanelet network (ids ``lanelet<ID>``, plain XY); areas
    beside a lane (:func:`areas.hosted`) tied to it."""
    segments, successors, left, right, opposite = {}, {}, {}, {}, {}
    for ll in network.lanelets:
        sid = segment_id(ll.lanelet_id)
        segments[sid] = _segment(ll)
        if ll.successor:
            successors[sid] = tuple(segment_id(s) for s in ll.successor)
        if ll.adj_left is not None:
            if ll.adj_left_same_direction:
                left[sid] = Neighbour(
                    segment_id(ll.adj_left), _can_change(ll.line_marking_left_vertices)
                )
            else:
                opposite[sid] = segment_id(ll.adj_left)
        if ll.adj_right is not None and ll.adj_right_same_direction:
            right[sid] = Neighbour(
                segment_id(ll.adj_right), _can_change(ll.line_marking_right_vertices)
            )
    kinds = areas.area_candidates(network.lanelets)
    segments = areas.hosted(segments, {segment_id(k): v for k, v in kinds.items()})
    return SegmentMap(
        source=source,
        segments=MappingProxyType(segments),
        successors=MappingProxyType(successors),
        left=MappingProxyType(left),
        right=MappingProxyType(right),
        opposite=MappingProxyType(opposite),
        skipped=(),
        location=GeoReference(),
    )
