"""The CommonRoad reactive planner (commonroad-reactive-planner) driven to the goal of a scenario.

Its default configuration, with these changes (docs/commonroad.md says why they are fair):
the vehicle is ours (length, width, and the steering limit that gives our minimum turning
radius with its wheelbase); the lateral sampling range is the start lane's width
(:func:`lateral_range`: the coarsest level ends on the oncoming lane's centre); the desired
speed is :data:`DESIRED_SPEED` also at standstill (:func:`plan_cycle`); the static obstacles are
grown by the check's clearance :data:`MARGIN` (:func:`grown`); its collision checker's time
slices are kept per time step (:class:`SliceCache`); one process (no worker pool); it replans
every ``replanning_frequency`` steps until the goal is reached, a plan fails, it stands
still, the goal's time window ends or the time limit is over. The reference path is the
route planner's shortest one from the initial state to the goal, extended straight by
:data:`EXTEND` m past both ends (:func:`extended`), in a curvilinear frame with
commonroad-clcs' default parameters.
"""

from __future__ import annotations

import copy
import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
from commonroad.geometry.shape import Polygon
from commonroad.scenario.obstacle import StaticObstacle
from commonroad.scenario.scenario import Scenario
from commonroad_clcs.config import CLCSParams
from commonroad_route_planner.reference_path_planner import ReferencePathPlanner
from commonroad_route_planner.route_planner import RoutePlanner
from commonroad_rp.reactive_planner import ReactivePlanner
from commonroad_rp.state import ReactivePlannerState
from commonroad_rp.utility.config import ReactivePlannerConfiguration
from commonroad_rp.utility.utils_coordinate_system import CoordinateSystem

DEFAULT_LATERAL = 3.0
"""The planner's default lateral sampling range [m] either side of the reference path (used
when no lanelet lies under the start)."""
DESIRED_SPEED = 3.0
"""Desired speed [m/s]: the speed our bypass is designed for."""
STALL_STEPS = 30
"""A run that has moved less than :data:`STALL_DISTANCE` m in this many steps has failed: in a
static scene a plan from standstill repeats exactly, so it would stand for ever."""
STALL_STEPS_TRAFFIC = 100
"""The same with traffic (dynamic obstacles), where it may be waiting for a gap: 10 s."""
STALL_DISTANCE = 0.1
MARGIN = 0.1
"""Clearance [m] to static obstacles the independent check requires: its collision checker sees
them grown by this much (it has a margin for dynamic obstacles only)."""
EXTEND = 40.0
"""Metres the reference path is extended straight past both ends: the curvilinear frame must
hold every sample of the 6 s horizon (up to 5 m/s) also near the goal at the network's end."""
_ARCS = 8
"""Segments per quarter circle of the grown obstacles' rounded corners."""


@dataclass
class ReactiveResult:
    """The driven states (vehicle centre), whether the goal was reached, why not, wall time."""

    poses: list = field(default_factory=list)  # (time step, x, y, yaw, speed)
    reached: bool = False
    failure: str | None = None
    wall_s: float = 0.0
    plans: int = 0


def configuration(scenario, problem, length: float, width: float, min_turning_radius: float):
    """The reactive planner's configuration for our vehicle (module docstring)."""
    config = ReactivePlannerConfiguration()
    config.update(scenario=scenario, planning_problem=problem)
    config.planning.dt = scenario.dt
    v = config.vehicle
    v.length, v.width = length, width
    v.delta_max = math.atan(v.wheelbase / min_turning_radius)
    v.delta_min = -v.delta_max
    v._update_computed_params()
    reach = lateral_range(scenario, problem)
    config.sampling.d_min, config.sampling.d_max = -reach, reach
    config.debug.multiproc = False
    config.debug.logging_level = "ERROR"
    config.debug.show_plots = config.debug.save_plots = False
    return config


def lateral_range(scenario, problem) -> float:
    """The width [m] of the lanelet under the initial state: the lateral sampling range, so
    that the coarsest sampling level (five offsets) ends on the centres of the lanes beside it
    (the oncoming lane, a sidewalk), as the default ± 3 m does for a 3 m lane."""
    xy = problem.initial_state.position
    best = None  # (distance to the centre line, width there) of the nearest lanelet's centre
    for lid in scenario.lanelet_network.find_lanelet_by_position([xy])[0]:
        ll = scenario.lanelet_network.find_lanelet_by_id(lid)
        gap = np.linalg.norm(ll.center_vertices - xy, axis=1)
        i = int(np.argmin(gap))
        width = float(np.linalg.norm(ll.left_vertices[i] - ll.right_vertices[i]))
        best = min(best or (math.inf, 0.0), (float(gap[i]), width))
    return best[1] if best else DEFAULT_LATERAL


class SliceCache:
    """The planner's collision checker with its time slices kept per time step: the planner
    asks ``time_slice(k)`` for every pose of every sample it checks, and a slice copies every
    object (the road boundary's hundreds of rectangles: ~2 ms); a slice depends on ``k``
    only, so every verdict stays the same and only the planner's time drops."""

    def __init__(self, checker):
        self.checker = checker
        self._slices = {}

    def time_slice(self, k: int):
        if k not in self._slices:
            self._slices[k] = self.checker.time_slice(k)
        return self._slices[k]

    def collide(self, obj) -> bool:
        return self.checker.collide(obj)

    def add_collision_object(self, obj) -> None:
        self._slices.clear()
        self.checker.add_collision_object(obj)


def grown(scenario, margin: float = MARGIN):
    """The scenario with every static obstacle grown by ``margin`` [m] on all sides (the
    rounded corners' polygon encloses the exact offset); lanelets and traffic the same objects."""
    out = Scenario(scenario.dt, scenario.scenario_id)
    out.add_objects(scenario.lanelet_network)
    out.add_objects(list(scenario.dynamic_obstacles))
    outward = margin / math.cos(math.pi / (4 * _ARCS))  # chords of the arcs stay outside
    for o in scenario.static_obstacles:
        ring = o.obstacle_shape.shapely_object.buffer(outward, quad_segs=_ARCS).exterior
        shape = Polygon([list(p) for p in ring.coords[:-1]])
        out.add_objects(StaticObstacle(o.obstacle_id, o.obstacle_type, shape, o.initial_state))
    return out


def extended(path: np.ndarray, metres: float = EXTEND) -> np.ndarray:
    """``path`` with straight pieces of ``metres`` added before its start and after its end,
    along its first and last segments, at their spacing."""
    ends = []
    for a, b in ((path[1], path[0]), (path[-2], path[-1])):
        step = b - a
        n = math.ceil(metres / max(float(np.linalg.norm(step)), 1e-3))
        ends.append(b + step * np.arange(1, n + 1)[:, None])
    return np.vstack([ends[0][::-1], path, ends[1]])


def _centre(state: ReactivePlannerState, rear: float):
    c = ReactivePlannerState.shift_state_to_center(state, rear)
    return (int(c.time_step), float(c.position[0]), float(c.position[1]),
            float(c.orientation), float(c.velocity))  # fmt: skip


def _moved(poses) -> float:
    return math.hypot(poses[-1][1] - poses[0][1], poses[-1][2] - poses[0][2])


def planner_for(scenario, problem, length, width, min_turning_radius) -> ReactivePlanner:
    """The planner on the grown scenario, its reference path the route planner's shortest."""
    config = configuration(grown(scenario), problem, length, width, min_turning_radius)
    routes = RoutePlanner(scenario.lanelet_network, problem).plan_routes()
    ref = ReferencePathPlanner(scenario.lanelet_network, problem, routes)
    path = extended(ref.plan_shortest_reference_path().reference_path)
    planner = ReactivePlanner(config)
    planner.set_collision_checker(collision_checker=SliceCache(planner.collision_checker))
    # the planner's own set_reference_path(path) passes no CLCS parameters, which
    # commonroad-clcs 2025.2 needs: its default parameters, given here
    planner.set_reference_path(coordinate_system=CoordinateSystem(path, clcs_params=CLCSParams()))
    return planner


def _stop(result: ReactiveResult, count: int, limit: int, deadline: float, stall: int):
    """Why the loop ends before the goal at step ``count``, or None."""
    if count >= limit:
        return "goal time window over"
    if count >= stall and _moved(result.poses[-stall:]) < STALL_DISTANCE:
        return f"stands still ({stall} steps)"
    if time.perf_counter() > deadline:
        return "time limit"
    return None


def plan_cycle(planner: ReactivePlanner):
    """One planning cycle: the optimal trajectory (output tuple), or why there is none."""
    # at exactly 0 m/s the planner replaces the desired speed by the planning problem's (the
    # goal's velocity interval, else the initial speed: 0, and it never starts); without a
    # current speed it samples the same velocity range, around the desired speed
    planner.set_desired_velocity(DESIRED_SPEED, current_speed=planner.x_0.velocity or None)
    try:
        optimal = planner.plan()
    except Exception as exc:  # raised inside the planner (coordinate system, ...)
        return None, f"planner: {type(exc).__name__}: {exc}"[:160]
    if not optimal:
        reasons = planner.infeasible_reason_dict or {}
        worst = max(reasons, key=reasons.get) if reasons else "none"
        return None, f"no feasible trajectory (most samples: {worst})"
    return optimal, None


def drive(
    scenario, problem, length, width, min_turning_radius, max_steps=None, time_limit=math.inf
) -> ReactiveResult:
    """Run the planner in its replanning loop from the initial state to the goal, for at most
    ``max_steps`` steps (default: the goal's time window) and ``time_limit`` s of wall time."""
    logging.getLogger("RP_LOGGER").setLevel(logging.ERROR)
    problem = copy.deepcopy(problem)  # the planner edits the initial state it is given
    result = ReactiveResult()
    t0 = time.perf_counter()
    try:
        planner = planner_for(scenario, problem, length, width, min_turning_radius)
    except Exception as exc:  # the route planner raises plain exceptions on unroutable scenes
        result.failure = f"set-up: {type(exc).__name__}: {exc}"[:160]
        result.wall_s = time.perf_counter() - t0
        return result
    limit = max_steps or int(problem.goal.state_list[0].time_step.end)
    stall = STALL_STEPS_TRAFFIC if scenario.dynamic_obstacles else STALL_STEPS
    rear = planner.config.vehicle.wb_rear_axle
    every = planner.config.planning.replanning_frequency
    optimal = None
    planner.record_state_and_input(planner.x_0)
    result.poses.append(_centre(planner.x_0, rear))
    while not planner.goal_reached():
        count = len(planner.record_state_list) - 1
        result.failure = _stop(result, count, limit, t0 + time_limit, stall)
        if result.failure:
            break
        k = count % every
        if k == 0 or optimal is None:
            optimal, result.failure = plan_cycle(planner)
            result.plans += 1
            if result.failure:
                break
            k = 0
        planner.record_state_and_input(optimal[0].state_list[1 + k])
        planner.reset(initial_state_cart=planner.record_state_list[-1],
                      initial_state_curv=(optimal[1][1 + k], optimal[2][1 + k]),
                      collision_checker=planner.collision_checker,
                      coordinate_system=planner.coordinate_system)  # fmt: skip
        result.poses.append(_centre(planner.x_0, rear))
    result.reached = planner.goal_reached() and result.failure is None
    result.wall_s = time.perf_counter() - t0
    return result
