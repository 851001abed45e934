"""The oncoming lane, one definition (pure: shapely and numpy).

A vehicle heading ``yaw`` is in an oncoming lane where a driving lane that is not a junction's
runs against it: the lane's direction at that point differs from ``yaw`` by more than
:data:`ONCOMING_ANGLE`. Junction lanes never are (inside a junction lanes cross and overlap,
and a turning lane's direction says nothing about who comes towards the vehicle). Driving there
is the O+ parameter ``opposite_lane``: the candidates' metres, the vehicle's speed cap and gap
acceptance, the trajectory's labels and the pictures all ask :func:`is_oncoming`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable

import numpy as np
import shapely

from dcpp_sumo.network.geometry import metres_per_shape, shape_per_metre, steps
from dcpp_sumo.network.segments import Segment, SegmentMap

ONCOMING_ANGLE = math.radians(120.0)
"""A lane whose direction differs from the vehicle's heading by more than this is oncoming."""


def heading_at(seg: Segment, pos: float) -> float:
    """Direction [rad] of the segment's centre line at ``pos`` [m along it]."""
    line = seg.centerline
    d = min(max(pos * shape_per_metre(seg.length, line.length), 0.0), line.length)
    a, b = line.interpolate(max(d - 0.5, 0.0)), line.interpolate(min(d + 0.5, line.length))
    return math.atan2(b.y - a.y, b.x - a.x)


def turn(a: float, b: float) -> float:
    """|b − a| wrapped to [0, π] [rad]."""
    return abs(math.remainder(b - a, 2.0 * math.pi))


def may_be_oncoming(seg: Segment) -> bool:
    """``seg`` is a lane that is oncoming for a vehicle heading against it: a driving lane,
    not a junction's."""
    return seg.kind == "lane" and "driving" in seg.attributes and "junction" not in seg.attributes


def is_oncoming(seg: Segment, pos: float, yaw: float) -> bool:
    """``seg`` is an oncoming lane for a vehicle heading ``yaw`` [rad] at ``pos`` [m along
    it]: :func:`may_be_oncoming`, and its direction there is more than ONCOMING_ANGLE off."""
    return may_be_oncoming(seg) and turn(heading_at(seg, pos), yaw) > ONCOMING_ANGLE


def lane_test(segment_map: SegmentMap) -> Callable[[str, float, float], bool]:
    """:func:`is_oncoming` by lane id (``lane``, ``pos`` [m], ``yaw`` [rad]; False off the
    map), for every step of a trajectory: a straight lane's direction is computed once."""
    straight: dict[str, float | None] = {}

    def test(lane: str, pos: float, yaw: float) -> bool:
        seg = segment_map.segments.get(lane)
        if seg is None or not may_be_oncoming(seg):
            return False
        if lane not in straight:
            straight[lane] = _straight_heading(seg)
        heading = straight[lane]
        return turn(heading_at(seg, pos) if heading is None else heading, yaw) > ONCOMING_ANGLE

    return test


def _straight_heading(seg: Segment) -> float | None:
    """The direction [rad] of a straight centre line (None: it bends)."""
    xy = np.asarray(seg.centerline.coords)[:, :2]
    d = np.diff(xy, axis=0)
    d = d[np.hypot(d[:, 0], d[:, 1]) > 1e-9]
    if not len(d):
        return None
    angles = np.arctan2(d[:, 1], d[:, 0])
    if np.abs(np.angle(np.exp(1j * (angles - angles[0])))).max() > 1e-6:
        return None
    (x0, y0), (x1, y1) = xy[0], xy[-1]
    return math.atan2(y1 - y0, x1 - x0)


def position_along(seg: Segment, points: np.ndarray) -> np.ndarray:
    """Positions [m along ``seg``, its length's scale] of shapely ``points`` projected onto
    its centre line."""
    line = seg.centerline
    scale = metres_per_shape(seg.length, line.length)
    return line.project(points) * scale


def oncoming_poses(segment_map: SegmentMap, poses: np.ndarray,
                   segments: Iterable[Segment] | None = None) -> dict[str, np.ndarray]:  # fmt: skip
    """Lane → the poses (rows x [m], y [m], yaw [rad], ...) whose centre is on it while it is
    oncoming for them (:func:`is_oncoming`), for the lanes where some are. ``segments``: the
    segments to look at (default: those of ``segment_map`` around the poses)."""
    points = shapely.points(poses[:, :2])
    if segments is None:
        segments = segment_map.query(shapely.union_all(points).envelope.buffer(1.0))
    out = {}
    for seg in segments:
        if not may_be_oncoming(seg):
            continue
        inside = np.flatnonzero(shapely.contains(seg.polygon, points))
        if not len(inside):
            continue
        pos = position_along(seg, points[inside])
        against = [is_oncoming(seg, p, y) for p, y in zip(pos, poses[inside, 2], strict=True)]
        if any(against):
            mask = np.zeros(len(poses), dtype=bool)
            mask[inside[np.asarray(against)]] = True
            out[seg.id] = mask
    return out


def oncoming_metres(segment_map: SegmentMap, poses: np.ndarray,
                    segments: Iterable[Segment] | None = None
                    ) -> tuple[float, int, np.ndarray]:  # fmt: skip
    """(metres [m], entries, per-pose mask) of the path ``poses`` with its centre in an
    oncoming lane (the metres of the steps that start there; entries: the times it goes in)."""
    masks = oncoming_poses(segment_map, poses, segments)
    if not masks:
        return 0.0, 0, np.zeros(len(poses), dtype=bool)
    on = np.logical_or.reduce(list(masks.values()))
    ds = np.append(steps(poses), 0.0)
    entries = int(np.count_nonzero(on[1:] & ~on[:-1]) + on[0])
    return float(ds[on].sum()), entries, on
