"""What a path uses on the map, for driving it: its oncoming stretches (where its footprint
runs against a lane) and the speed cap at each of its poses (pure: numpy and shapely)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry import Polygon

from dcpp_sumo.cosim.gap import OncomingStretch
from dcpp_sumo.cosim.perception import footprints
from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.odd import OddProfile
from dcpp_sumo.dcpp.oncoming import is_oncoming, may_be_oncoming, position_along
from dcpp_sumo.network.geometry import cumulative_length
from dcpp_sumo.network.segments import SegmentMap

if TYPE_CHECKING:
    from dcpp_sumo.dcpp.planning import Vehicle

MANOEUVRE_MAX_SPEED = 8.3
"""An assisted manoeuvre never goes faster than this [m/s] (30 km/h) until the ego is back
on its lane past the obstacle; from there the lane's speed (capped by the ego's) applies."""


def oncoming_stretches(poses: np.ndarray, segment_map: SegmentMap, vehicle: Vehicle,
                       upstream: Callable[[str], dict[str, float]]
                       ) -> dict[str, OncomingStretch]:  # fmt: skip
    """The oncoming lanes the path's footprint uses: lanes that are oncoming
    (:func:`dcpp_sumo.dcpp.oncoming.is_oncoming`) for most of the poses whose footprint is on
    them (the body enters before the centre: gap acceptance needs the stretch from there).
    ``upstream(lane)``: the lanes leading into it (:class:`OncomingStretch`)."""
    along = cumulative_length(poses)
    prints = footprints(poses, vehicle)
    out = {}
    for seg in segment_map.query(shapely.union_all(prints).envelope):
        if not may_be_oncoming(seg):
            continue
        inside = np.flatnonzero(shapely.intersects(prints, seg.polygon.buffer(-0.05)))
        if not len(inside):
            continue
        pos = position_along(seg, shapely.points(poses[inside, :2]))
        against = [is_oncoming(seg, p, y) for p, y in zip(pos, poses[inside, 2], strict=True)]
        if sum(against) * 2 <= len(against):
            continue
        out[seg.id] = OncomingStretch(
            entry=float(pos.max()),
            exit=float(pos.min()),
            path_entry=float(along[inside.min()]),
            path_exit=float(along[inside.max()]),
            upstream=upstream(seg.id),
        )
    return out


def speed_caps(poses: np.ndarray, segment_map: SegmentMap, profile: OddProfile, *,
               classes: Mapping[str, str], stretches: Mapping[str, OncomingStretch],
               obstacles: Sequence[Polygon], vehicle: Vehicle, max_speed: float,
               zones: Sequence[tuple[Polygon, float]] = ()) -> np.ndarray:  # fmt: skip
    """Speed cap [m/s] per pose: the lowest cap of the O+ parameters whose areas it is in
    (``opposite_lane`` on the oncoming ``stretches``), MANOEUVRE_MAX_SPEED up to a vehicle
    length past the last of them and past where its footprint comes within a vehicle length
    of the ``obstacles``, the lane's speed (at most ``max_speed``, the ego's) after; wherever
    the centre is in one of the ``zones`` (polygon in net XY, its ``max_speed``), at most
    that. ``classes``: the profile's classification of the map (segment → ODD class)."""
    caps = np.full(len(poses), MANOEUVRE_MAX_SPEED)
    points = shapely.points(poses[:, :2])
    along = cumulative_length(poses)
    special = np.zeros(len(poses), dtype=bool)
    lane_speed = np.full(len(poses), np.nan)
    for seg in segment_map.query(shapely.union_all(points).envelope.buffer(2.0)):
        inside = shapely.contains(seg.polygon, points)
        limits = [p.max_speed for name, p in profile.parameters.items()
                  if name in seg.attributes and p.max_speed]  # fmt: skip
        if limits:
            caps[inside] = np.minimum(caps[inside], min(limits))
        if classes.get(seg.id) != odd.NOMINAL_CLASS:
            special |= inside
        elif seg.kind == "lane":
            lane_speed[inside] = np.fmin(lane_speed[inside], seg.speed)
    opposite = profile.parameters.get("opposite_lane")
    for st in stretches.values():
        span = (along >= st.path_entry) & (along <= st.path_exit)
        special |= span
        if opposite is not None and opposite.max_speed:
            caps[span] = np.minimum(caps[span], opposite.max_speed)
    special |= _near(poses, obstacles, vehicle)
    if special.any():
        free = along > along[np.flatnonzero(special).max()] + vehicle.length
        lanes = np.where(np.isnan(lane_speed), MANOEUVRE_MAX_SPEED, lane_speed)
        caps[free] = np.minimum(lanes[free], max_speed)
    for polygon, cap in zones:
        inside = shapely.contains(polygon, points)
        caps[inside] = np.minimum(caps[inside], cap)
    return caps


def _near(poses: np.ndarray, obstacles: Sequence[Polygon], vehicle: Vehicle) -> np.ndarray:
    """Poses whose footprint is within a vehicle length of an obstacle."""
    if not obstacles:
        return np.zeros(len(poses), dtype=bool)
    reach = shapely.union_all(obstacles).buffer(vehicle.length)
    return shapely.intersects(footprints(poses, vehicle), reach)
