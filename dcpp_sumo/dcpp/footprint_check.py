"""The exact footprint check of the lane-aligned bypass: the vehicle's rectangle against the
allowed area, the blockers with a margin, and SUMO's view of the lanes obstacles stand on
(:class:`LaneRule`), with shapely (no grid rounding)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
import shapely.errors
import shapely.ops
from shapely.geometry import LineString
from shapely.geometry.base import BaseGeometry

from dcpp_sumo.dcpp.planning import Vehicle, footprints

GAP_CLOSING = 0.3
"""Gaps narrower than twice this [m] between the segments of a corridor are closed (the
lanes of two opposite edges of an OSM import rarely touch exactly)."""
CORNERS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
"""The footprint's corners in units of half its length and half its width."""
ZONE_WIDTH = 10.0
"""Half the width of the band around a lane's centre line within which its lane rule is
checked [m] (wider than any lane)."""
LANE_GAP = 1.0
"""Longitudinal room [m] kept between the ego and an obstacle on the lane SUMO maps the
ego's front to (one simulation step at manoeuvre speed, and some)."""


@dataclass(frozen=True, eq=False)
class LaneRule:
    """SUMO's view of a lane with an obstacle on it: a vehicle is on the lane its front centre
    is on, and occupies ``[front - length, front]`` along it; SUMO reports a collision when that
    overlaps the obstacle's ``[s0, s1]`` [m along ``centerline``], however far apart the bodies
    are sideways."""

    polygon: BaseGeometry
    centerline: LineString
    s0: float
    s1: float


def _clipped(geometry: BaseGeometry, rectangle: BaseGeometry) -> BaseGeometry:
    """``geometry`` inside the axis-aligned ``rectangle``: GEOS's fast rectangle clip, or the
    exact intersection where that clip rejects a valid input (it can build a ring of three
    points from a thin wedge)."""
    try:
        return shapely.clip_by_rect(geometry, *rectangle.bounds)
    except shapely.errors.GEOSException:
        return geometry.intersection(rectangle)


def _zone(rule: LaneRule, length: float) -> BaseGeometry:
    """The part of the rule's lane where a front centre can conflict (prepared)."""
    a, b = rule.s0 - LANE_GAP - 1.0, rule.s1 + LANE_GAP + length + 1.0
    piece = shapely.ops.substring(rule.centerline, max(a, 0.0), b)
    zone = rule.polygon.intersection(piece.buffer(ZONE_WIDTH, cap_style="flat"))
    shapely.prepare(zone)
    return zone


class ExactChecker:
    """The footprint rectangle against exact geometry: inside ``allowed`` by ``edge_margin``,
    ``margin`` [m] clear of ``blockers``, and never where a :class:`LaneRule` would see an
    overlap (with :data:`LANE_GAP` to spare)."""

    def __init__(self, allowed: BaseGeometry, blockers: BaseGeometry, vehicle: Vehicle,
                 margin: float, edge_margin: float, window: BaseGeometry,
                 lane_rules: tuple[LaneRule, ...] = ()) -> None:  # fmt: skip
        """``window``: where the footprints will be (the geometry is clipped to it)."""
        self.length = vehicle.length
        zones = [_zone(rule, vehicle.length) for rule in lane_rules]
        self.lane_rules = tuple((r, z, z.bounds) for r, z in zip(lane_rules, zones, strict=True))
        outer = window.buffer(GAP_CLOSING + edge_margin + 1.0, join_style="mitre")
        inner = _clipped(allowed, outer)
        inner = inner.buffer(GAP_CLOSING, join_style="mitre")
        inner = inner.buffer(-GAP_CLOSING - edge_margin, join_style="mitre")
        blockers = blockers.intersection(window)
        self.blockers = blockers.buffer(margin) if not blockers.is_empty else blockers
        free = inner.difference(self.blockers) if not self.blockers.is_empty else inner
        self.forbidden = window.buffer(50.0, join_style="mitre").difference(free)
        """Where no part of a footprint may be: one prepared geometry (every test of a
        batch of poses is one call)."""
        shapely.prepare(self.forbidden)
        if not self.blockers.is_empty:
            shapely.prepare(self.blockers)
        self.vehicle = vehicle

    def valid(self, poses: np.ndarray) -> np.ndarray:
        """Per pose: the footprint is allowed. A corner in a forbidden area decides at once
        (point tests are cheap); the rest get the exact rectangle test."""
        bad = self._lane_overlap(poses) if self.lane_rules else np.zeros(len(poses), bool)
        c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
        hl, hw = self.vehicle.length / 2.0, self.vehicle.width / 2.0
        x = poses[:, 0:1] + c * (hl * CORNERS[:, 0]) - s * (hw * CORNERS[:, 1])
        y = poses[:, 1:2] + s * (hl * CORNERS[:, 0]) + c * (hw * CORNERS[:, 1])
        bad |= shapely.contains_xy(self.forbidden, x, y).any(axis=1)
        rest = np.flatnonzero(~bad)
        if len(rest):
            bad[rest] = shapely.intersects(footprints(poses[rest], self.vehicle), self.forbidden)
        return ~bad

    def _lane_overlap(self, poses: np.ndarray) -> np.ndarray:
        half = self.length / 2.0
        front = poses[:, :2] + half * np.column_stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])])
        bad = np.zeros(len(poses), dtype=bool)
        for rule, zone, (x0, y0, x1, y1) in self.lane_rules:
            x, y = front[:, 0], front[:, 1]
            near = np.flatnonzero((x >= x0) & (x <= x1) & (y >= y0) & (y <= y1))
            if not len(near):
                continue
            points = shapely.points(front[near])
            inside = shapely.contains(zone, points)
            if not inside.any():
                continue
            s = shapely.line_locate_point(rule.centerline, points[inside])
            bad[near[inside]] |= (s > rule.s0 - LANE_GAP) & (s - self.length < rule.s1 + LANE_GAP)
        return bad

    def all_valid(self, poses: np.ndarray) -> bool:
        """Every pose valid; every third is checked first (most layouts tried fail)."""
        if len(poses) == 0:
            return True
        sparse = np.zeros(len(poses), dtype=bool)
        sparse[::3] = True
        sparse[-1] = True
        return bool(self.valid(poses[sparse]).all() and self.valid(poses[~sparse]).all())
