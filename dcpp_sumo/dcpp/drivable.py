"""The paper's updateMap and calculateDrivableArea, as an overlay on a read-only SegmentMap.

Obstacles never change the :class:`~dcpp_sumo.network.segments.SegmentMap`: they live in a
:class:`MapOverlay` (obstacle polygons, and per segment the blocked interval along it) that is
dropped when assistance ends. :func:`calculate_drivable_area` sees the map through the overlay
and an :class:`~dcpp_sumo.dcpp.odd.OddProfile`: every usable segment with the O+ parameters present
on it (the paper's ``h_k(i)``) and its preference ``p(i)``.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry

from dcpp_sumo.dcpp.odd import AREA_PARAMETERS, NOMINAL_CLASS, OddProfile, Zone, classify
from dcpp_sumo.errors import InputError
from dcpp_sumo.network.geometry import metres_per_shape, shape_per_metre
from dcpp_sumo.network.segments import SegmentMap

OBSTACLE_BUFFER = 2.0
"""Free length kept in front of and behind an obstacle along a lane [m]."""


@dataclass(frozen=True, eq=False)
class Obstacle:
    """An obstacle footprint in net XY [m]; ``kind`` as in scenario files."""

    polygon: Polygon
    kind: str = "obstacle"
    id: str = ""


def box_obstacle(
    x: float,
    y: float,
    yaw: float,
    length: float,
    width: float,
    kind: str = "obstacle",
    id: str = "",
) -> Obstacle:
    """A rectangle centred at (x, y) [m] with heading ``yaw`` [rad, CCW from +x]."""
    d = np.array([math.cos(yaw), math.sin(yaw)]) * length / 2.0
    n = np.array([-math.sin(yaw), math.cos(yaw)]) * width / 2.0
    c = np.array([x, y])
    return Obstacle(Polygon([c + d + n, c - d + n, c - d - n, c + d - n]), kind, id)


def default_width(lane_width: float) -> float:
    """Width [m] of an obstacle whose width is not given: the lane's less 0.4 m, at most 2 m."""
    return min(lane_width - 0.4, 2.0)


def lane_obstacle(
    segment_map: SegmentMap,
    lane: str,
    pos: float,
    length: float,
    width: float | None = None,
    kind: str = "obstacle",
) -> Obstacle:
    """A box on ``lane`` whose front is at ``pos`` [m] (SUMO's stop ``endPos`` convention)."""
    if lane not in segment_map.segments:
        raise InputError(f"obstacle lane {lane!r}: not a segment of {segment_map.source}")
    seg = segment_map[lane]
    if not 0.0 < pos <= seg.length + 1e-6:
        raise InputError(
            f"obstacle on {lane}: pos {pos:g} m outside the lane (0..{seg.length:g} m)"
        )
    scale = shape_per_metre(seg.length, seg.centerline.length)
    centre_s = max(pos - length / 2.0, 0.0) * scale
    p0 = seg.centerline.interpolate(max(centre_s - 0.5, 0.0))
    p1 = seg.centerline.interpolate(min(centre_s + 0.5, seg.centerline.length))
    c = seg.centerline.interpolate(centre_s)
    yaw = math.atan2(p1.y - p0.y, p1.x - p0.x)
    return box_obstacle(
        c.x, c.y, yaw, length, width or default_width(seg.width), kind, f"{lane}@{pos:g}"
    )


@dataclass(frozen=True, eq=False)
class MapOverlay:
    """Obstacles and what they block; ``blocked[id]`` = (s0, s1) [m along the segment]."""

    obstacles: tuple[Obstacle, ...]
    blocked: Mapping[str, tuple[float, float]]


def update_map(
    segment_map: SegmentMap, obstacles: Iterable[Obstacle], buffer: float = OBSTACLE_BUFFER
) -> MapOverlay:
    """The paper's updateMap: the interval each obstacle blocks on every segment it touches.

    Intervals are widened by ``buffer`` [m] and merged per segment. Area segments (parking,
    off-road, ...) are blocked along their host-lane range the same way.
    """
    obstacles = tuple(obstacles)
    blocked: dict[str, tuple[float, float]] = {}
    for obstacle in obstacles:
        for seg in segment_map.query(obstacle.polygon):
            if seg.polygon.intersection(obstacle.polygon).area < 1e-3:
                continue
            s0, s1 = _interval(seg.centerline, seg.length, obstacle.polygon)
            s0, s1 = max(s0 - buffer, 0.0), min(s1 + buffer, seg.length)
            if seg.id in blocked:
                b0, b1 = blocked[seg.id]
                s0, s1 = min(s0, b0), max(s1, b1)
            blocked[seg.id] = (s0, s1)
    return MapOverlay(obstacles, MappingProxyType(blocked))


def _interval(centerline, length: float, polygon: BaseGeometry) -> tuple[float, float]:
    """Extent [m, SUMO length scale] of ``polygon`` projected onto ``centerline``."""
    scale = metres_per_shape(length, centerline.length)
    s = [centerline.project(Point(p)) * scale for p in polygon.exterior.coords]
    return min(s), max(s)


@dataclass(frozen=True, eq=False)
class DrivableArea:
    """The map seen through an overlay and a profile.

    ``params[id]``: the O+ area parameters present on a usable segment (``h_k(i) = 1``), with
    zone names prefixed ``zone:``; ``preference[id]``: ``p(i)`` (nominal segments: the profile's
    nominal preference; others: the sum of their parameters' preferences, preferred zones added).
    """

    segment_map: SegmentMap
    overlay: MapOverlay
    profile: OddProfile
    params: Mapping[str, frozenset[str]]
    preference: Mapping[str, float]
    nominal: frozenset[str] = field(default_factory=frozenset)

    def usable(self, segment_id: str) -> bool:
        """True when the segment is in D (it may still be blocked over part of its length)."""
        return segment_id in self.preference


def zone_polygons(profile: OddProfile, segment_map: SegmentMap) -> list[tuple[Zone, Polygon]]:
    """Zones in net XY; lon/lat zones need a projected net. Zones off the network are errors."""
    out = []
    bounds = Polygon.from_bounds(*segment_map.bounds)
    for zone in profile.zones:
        polygon = zone.polygon
        if zone.crs == "lonlat":
            if segment_map.projection is None:
                raise InputError(
                    f"{profile.source}: zones {zone.name}: lon/lat zone but "
                    f"{segment_map.source} has no projection"
                )
            polygon = Polygon(
                segment_map.projection.from_lonlat(np.asarray(polygon.exterior.coords))
            )
        if not polygon.intersects(bounds):
            raise InputError(
                f"{profile.source}: zones {zone.name}: polygon lies outside the network"
            )
        out.append((zone, polygon))
    return out


def calculate_drivable_area(
    segment_map: SegmentMap, overlay: MapOverlay, profile: OddProfile
) -> DrivableArea:
    """The paper's calculateDrivableArea: usable segments, their ``h_k(i)`` and ``p(i)``.

    What the profile makes of the map does not depend on the obstacles: it is computed once
    per map and profile (an assistance request on a city map then costs only its overlay).
    """
    params, preference, nominal = profile_view(segment_map, profile)
    return DrivableArea(segment_map, overlay, profile, params, preference, nominal)


_AREAS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""SegmentMap → id(profile) → (profile, params, preference, nominal)."""

View = tuple[Mapping[str, frozenset[str]], Mapping[str, float], frozenset[str]]
"""What a profile makes of a map: ``params``, ``preference`` and ``nominal`` of
:class:`DrivableArea`."""


def profile_view(segment_map: SegmentMap, profile: OddProfile) -> View:
    """The usable segments of ``segment_map`` under ``profile`` (``params``, ``preference``,
    ``nominal``), computed once per map and profile object."""
    per_map = _AREAS.setdefault(segment_map, {})
    cached = per_map.get(id(profile))
    if cached is None or cached[0] is not profile:
        cached = (profile, *_usable(segment_map, profile))
        per_map[id(profile)] = cached
    return cached[1:]


def adopt_view(segment_map: SegmentMap, profile: OddProfile, view: View) -> None:
    """Use ``view`` (made by :func:`profile_view` for an equal map and profile, read back from
    a disk cache) as the view of ``segment_map`` under ``profile`` from now on."""
    params, preference, nominal = view
    _AREAS.setdefault(segment_map, {})[id(profile)] = (
        profile, MappingProxyType(dict(params)), MappingProxyType(dict(preference)),
        frozenset(nominal),
    )  # fmt: skip


def _usable(segment_map: SegmentMap, profile: OddProfile):
    classes = classify(segment_map, profile)
    zones = zone_polygons(profile, segment_map)
    params: dict[str, frozenset[str]] = {}
    preference: dict[str, float] = {}
    nominal = set()
    for seg in segment_map:
        cls = classes[seg.id]
        if cls not in (NOMINAL_CLASS, "extended"):
            continue
        present = {a for a in seg.attributes if a in AREA_PARAMETERS and profile.allows(a)}
        in_zones = [z for z, poly in zones if poly.intersects(seg.polygon)]
        if any(z.forbidden for z in in_zones):
            continue
        if cls == NOMINAL_CLASS:
            nominal.add(seg.id)
            p = profile.nominal_preference
        else:
            p = sum(profile.preference(a) for a in present)
        p += sum(z.preference or 0.0 for z in in_zones)
        params[seg.id] = frozenset(present | {f"zone:{z.name}" for z in in_zones})
        preference[seg.id] = p
    return MappingProxyType(params), MappingProxyType(preference), frozenset(nominal)
