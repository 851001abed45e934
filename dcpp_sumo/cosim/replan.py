"""Planning from the live state: FindPathCandidates from wherever the automated vehicle is
(behind the obstacle, half-way through a bypass, in the oncoming lane at an angle), and
isValid of the operator's choice against the state at that moment."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry import Polygon

from dcpp_sumo.cosim.assistance import RetryScale
from dcpp_sumo.cosim.perception import PERCEPTION_RADIUS, USER_MARGIN, Perception, footprints
from dcpp_sumo.cosim.session import VehicleState
from dcpp_sumo.dcpp.drivable import Obstacle, update_map
from dcpp_sumo.errors import InputError, NoCandidates
from dcpp_sumo.network.geometry import cumulative_length

if TYPE_CHECKING:  # imported where used: planning (scipy), routing (networkx), candidates
    from dcpp_sumo.dcpp import routing
    from dcpp_sumo.dcpp.candidates import Candidate, CandidateSet
    from dcpp_sumo.dcpp.planning import PlannerSettings, Pose, Vehicle


def find_candidates(seen: Perception, vehicle: Vehicle, seed: int, scale: RetryScale,
                    moved: bool) -> CandidateSet:  # fmt: skip
    """FindPathCandidates from the live state (obstacles and road users from libsumo) and
    the ego's real pose, to ``scale.target`` × the profile's target distance past the
    first obstacle ahead on its route, with ``scale.k`` × the profile's routes and
    ``scale.budget`` × the planner's iterations; after reversing ``scale.reverse`` m
    first where there is room behind and it has not ``moved`` (the candidates' paths then
    begin with it)."""
    from dcpp_sumo.dcpp import candidates, routing

    m, profile = seen.segment_map, seen.profile
    ego = seen.state()
    standing = seen.obstacles()
    obstacles = [Obstacle(o.footprint(), "stopped_vehicle", o.id) for o in standing]
    start, pose = _plan_start(seen, ego, obstacles)
    users = seen.road_users(ego)
    back = None
    if scale.reverse and not moved:
        back = _reverse_start(seen, vehicle, ego, start, scale.reverse, users)
    if back is not None:
        prefix, start, pose = back
    distance = profile.target_distance * scale.target
    lanes = routing.straight_ahead(
        m, start.segment, start.pos + PERCEPTION_RADIUS + distance, seen.route
    )
    lane, front = _first_ahead(seen, start, lanes, standing)
    try:
        target = routing.target_past(m, lanes, lane, front, distance)
        found = candidates.find_path_candidates(
            m, obstacles, profile, start, target, vehicle=vehicle,
            road_users=users, settings=_settings(scale.budget),
            k=profile.k * scale.k, seed=seed, start_pose=pose,
        )  # fmt: skip
    except InputError as exc:  # the start or target is not in the drivable area
        raise NoCandidates(f"Zero candidates found: {exc}") from exc
    return found if back is None else _prefixed(found, prefix)


def is_valid(seen: Perception, vehicle: Vehicle, candidate: Candidate) -> bool:
    """isValid: the ego is still where the path starts and no road user is on the path now."""
    ego = seen.state()
    cx, cy = ego.centre
    x0, y0 = candidate.path.poses[0, :2]
    if math.hypot(cx - x0, cy - y0) > 1.0:
        return False
    prints = footprints(candidate.path.poses, vehicle)
    users = [u.buffer(USER_MARGIN) for u in seen.road_users(ego)]
    return not users or not shapely.intersects(prints, shapely.union_all(users)).any()


def _plan_start(seen: Perception, ego: VehicleState, obstacles) -> tuple[routing.Location, Pose]:
    """The start of a plan: the ego's real pose, and its place on its route (the front's
    position on the route's lane beside it; inside a stretch the obstacles block, its
    start, so that the routes lead around them)."""
    from dcpp_sumo.dcpp import routing
    from dcpp_sumo.dcpp.planning import Pose

    pose = Pose(*ego.centre, ego.yaw)
    loc = seen.route_lane(ego) or routing.Location(ego.lane, ego.pos)
    s0, s1 = update_map(seen.segment_map, obstacles).blocked.get(loc.segment, (1.0, 0.0))
    if s0 - 0.5 < loc.pos < s1 + 0.5:
        loc = routing.Location(loc.segment, max(s0 - 0.5, 0.0))
    return loc, pose


def _reverse_start(seen: Perception, vehicle: Vehicle, ego: VehicleState,
                   start: routing.Location, distance: float, users: list[Polygon]):  # fmt: skip
    """(reverse poses, start location, start pose) ``distance`` m (or less) straight back
    in the ego's lane where nobody is; None when there is no room."""
    from dcpp_sumo.dcpp import routing
    from dcpp_sumo.dcpp.planning import Pose

    seg = seen.segment_map.segments.get(start.segment)
    if seg is None:
        return None
    blocked = shapely.union_all([u.buffer(USER_MARGIN) for u in users]) if users else None
    cx, cy = ego.centre
    c, s = math.cos(ego.yaw), math.sin(ego.yaw)
    for d in (distance, distance / 2.0):
        steps = np.linspace(0.0, d, max(int(d / 0.4), 1) + 1)
        yaws, back = np.full(len(steps), ego.yaw), -np.ones(len(steps))
        poses = np.column_stack([cx - c * steps, cy - s * steps, yaws, back])
        prints = footprints(poses, vehicle)
        inside = shapely.contains(seg.polygon.buffer(0.3), prints).all()
        if inside and (blocked is None or not shapely.intersects(prints, blocked).any()):
            end = Pose(float(poses[-1, 0]), float(poses[-1, 1]), ego.yaw)
            return poses, routing.Location(start.segment, max(start.pos - d, 0.0)), end
    return None


def _first_ahead(seen: Perception, start: routing.Location, lanes: Sequence[str],
                 standing: Sequence[VehicleState]) -> tuple[str, float]:  # fmt: skip
    """Lane and front position [m] of the nearest obstacle ahead along ``lanes`` (the
    start's own position when none is)."""
    offset, at = {}, -start.pos
    for lane in lanes:
        offset.setdefault(lane, at)
        at += seen.segment_map[lane].length
    ahead = [
        (offset[o.lane] + o.pos, o.lane, o.pos)
        for o in standing
        if o.lane in offset and offset[o.lane] + o.pos > 0.0
    ]
    if not ahead:
        return start.segment, start.pos
    _, lane, pos = min(ahead)
    return lane, pos


def _settings(budget: int) -> PlannerSettings:
    """The planner's settings with ``budget`` × its iterations, time cap and sampling box."""
    from dcpp_sumo.dcpp.planning import PlannerSettings

    base = PlannerSettings()
    if budget <= 1:
        return base
    return replace(
        base,
        max_iterations=base.max_iterations * budget,
        time_cap_s=base.time_cap_s * budget,
        box_margin=base.box_margin * 2.0,
    )


def _prefixed(found: CandidateSet, prefix: np.ndarray) -> CandidateSet:
    """The candidates with their paths starting by the straight reverse ``prefix``."""
    extra = float(cumulative_length(prefix)[-1])
    out = []
    for c in found.candidates:
        poses = np.vstack([prefix, c.path.poses[1:]])
        path = replace(c.path, poses=poses, length=c.path.length + extra)
        out.append(replace(c, path=path))
    return replace(found, candidates=tuple(out))
