"""A CommonRoad scenario with a planning problem as a planning request of ours.

The lanelet network becomes a segment map (:func:`~dcpp_sumo.commonroad.lanelets.to_segment_map`:
types mapped to our attributes, adjacency to neighbours and opposite lanes, dashed lines to
lane changes, areas beside their lanes), the static obstacles (and the dynamic ones standing
over their whole trajectory) our obstacles, the planning problem's initial state the ego's
start and the centre of its goal region the target. Traffic, every dynamic obstacle that moves
at some time, is no obstacle, also while it stands at the initial step (a car queued behind
the ego): FindPathCandidates plans in a static map, as the co-simulation does at a request,
whose obstacles are what blocks the road; the road users standing (slower than
:data:`ROAD_USER_SPEED`) at step 0 are its ``road_users`` there (paths keep clear of them, they
block no part of a lane), the moving ones are left out.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

from commonroad.common.file_reader import CommonRoadFileReader
from shapely.geometry import Point
from shapely.geometry.base import BaseGeometry

from dcpp_sumo.commonroad.lanelets import to_segment_map
from dcpp_sumo.dcpp.drivable import Obstacle
from dcpp_sumo.dcpp.planning import Pose
from dcpp_sumo.dcpp.routing import Location
from dcpp_sumo.errors import InputError, located
from dcpp_sumo.network.segments import SegmentMap

STANDING = 0.1
"""A dynamic obstacle slower than this [m/s] in every state counts as an obstacle ..."""
STILL = 0.5
"""... when it also stays within this [m] of its initial position."""
ROAD_USER_SPEED = 1.0
"""[m/s] slower at step 0 (and not an obstacle): a road user the paths keep clear of (the
co-simulation's ``cosim.perception.STANDING_SPEED``)."""


@dataclass(frozen=True)
class ImportedRequest:
    """What ``dcpp-sumo plan`` needs of a CommonRoad scenario."""

    segment_map: SegmentMap
    obstacles: tuple[Obstacle, ...]
    road_users: tuple[BaseGeometry, ...]  # standing at step 0, driving on later
    start: Pose
    ego: Location  # the front bumper on the lane the start lies on
    target: Location
    planning_problem_id: int


def read(path: Path):
    """(scenario, planning problem set) of a CommonRoad XML file; InputError when unreadable."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            return CommonRoadFileReader(str(path)).open()
    except FileNotFoundError as exc:
        raise InputError(located(path, None, "not found")) from exc
    except Exception as exc:  # the reader raises what lxml or its own checks raise
        raise InputError(located(path, None, f"not a CommonRoad scenario: {exc}")) from exc


def _locate(segment_map: SegmentMap, x: float, y: float, yaw: float | None, what: str, path):
    """The lane under (x, y) heading closest to ``yaw``, and the arc length there [m] (areas
    beside a lane are no start or target: their lane is)."""
    p = Point(x, y)
    best = None
    for seg in segment_map.query(p.buffer(0.5)):
        if seg.kind != "lane":
            continue
        s = seg.centerline.project(p)
        a = seg.centerline.interpolate(max(s - 0.5, 0.0))
        b = seg.centerline.interpolate(min(s + 0.5, seg.centerline.length))
        off = 0.0
        if yaw is not None:
            d = math.atan2(b.y - a.y, b.x - a.x) - yaw
            off = abs(math.atan2(math.sin(d), math.cos(d)))
        key = (off > math.pi / 2, seg.centerline.distance(p), off)
        if best is None or key < best[0]:
            best = (key, seg, s)
    if best is None:
        raise InputError(located(path, what, f"({x:.1f}, {y:.1f}) lies on no lanelet"))
    return best[1], best[2]


def parked(obstacle) -> bool:
    """A dynamic obstacle standing from its initial state at step 0 to its last state."""
    first = obstacle.initial_state
    if first.time_step != 0:
        return False
    trajectory = getattr(obstacle.prediction, "trajectory", None)  # none: a set prediction
    states = [first, *(trajectory.state_list if trajectory is not None else ())]
    x0, y0 = (float(v) for v in first.position)
    for state in states:
        x, y = (float(v) for v in state.position)
        speed = abs(getattr(state, "velocity", 0.0) or 0.0)
        if speed >= STANDING or math.hypot(x - x0, y - y0) > STILL:
            return False
    return True


def _goal_centre(problem, path) -> tuple[float, float]:
    for state in problem.goal.state_list:
        position = getattr(state, "position", None)
        if position is not None:
            c = position.shapely_object.centroid
            return c.x, c.y
    raise InputError(located(path, "goal", "the goal region has no position"))


def request_of(path: Path, vehicle_length: float) -> ImportedRequest:
    """The planning request of the first planning problem of the scenario at ``path``."""
    scenario, problems = read(path)
    if not problems.planning_problem_dict:
        raise InputError(located(path, "planningProblem", "none in the file"))
    problem = next(iter(problems.planning_problem_dict.values()))
    segment_map = to_segment_map(scenario.lanelet_network, str(path))
    if not len(segment_map):
        raise InputError(located(path, "lanelet", "no lanelets"))
    obstacles = [
        Obstacle(o.occupancy_at_time(0).shape.shapely_object, "obstacle", str(o.obstacle_id))
        for o in scenario.static_obstacles
    ]
    users = []
    for o in scenario.dynamic_obstacles:
        if o.initial_state.time_step != 0:
            continue
        shape = o.occupancy_at_time(0).shape.shapely_object
        if parked(o):
            obstacles.append(Obstacle(shape, "obstacle", str(o.obstacle_id)))
        elif abs(getattr(o.initial_state, "velocity", 0.0) or 0.0) < ROAD_USER_SPEED:
            users.append(shape)
    init = problem.initial_state
    x, y = (float(v) for v in init.position)
    yaw = float(init.orientation)
    seg, s = _locate(segment_map, x, y, yaw, "initialState", path)
    ego = Location(seg.id, min(s + vehicle_length / 2.0, seg.length))
    gx, gy = _goal_centre(problem, path)
    gseg, gs = _locate(segment_map, gx, gy, None, "goal", path)
    target = Location(gseg.id, min(gs + vehicle_length / 2.0, gseg.length))
    return ImportedRequest(segment_map, tuple(obstacles), tuple(users), Pose(x, y, yaw), ego,
                           target, problem.planning_problem_id)  # fmt: skip
