"""The CommonRoad reactive planner (commonroad-reactive-planner) driven to the goal of a scenario.

Its default configuration, with these changes (docs/commonroad.md says why they are fair):
the vehicle is ours (length, width, and the steering limit that gives our minimum turning
radius with its wheelbase), the lateral sampling is widened to ±:data:`LATERAL` m (the
oncoming lane and the sidewalk beside a 3.2 m lane), one process (no worker pool), and it
replans every ``replanning_frequency`` steps until the goal is reached, a plan fails, or the
goal's time window ends. The reference path is the route planner's shortest one from the
initial state to the goal, in a curvilinear frame with commonroad-clcs' default parameters.
"""

from __future__ import annotations

import copy
import logging
import math
import time
from dataclasses import dataclass, field

from commonroad_clcs.config import CLCSParams
from commonroad_route_planner.reference_path_planner import ReferencePathPlanner
from commonroad_route_planner.route_planner import RoutePlanner
from commonroad_rp.reactive_planner import ReactivePlanner
from commonroad_rp.state import ReactivePlannerState
from commonroad_rp.utility.config import ReactivePlannerConfiguration
from commonroad_rp.utility.utils_coordinate_system import CoordinateSystem

LATERAL = 4.0
"""Lateral sampling range [m] either side of the reference path."""
DESIRED_SPEED = 3.0
"""Desired speed [m/s]: the speed our bypass is designed for."""
STALL_STEPS = 30
"""A run that has moved less than :data:`STALL_DISTANCE` m in this many steps has failed."""
STALL_DISTANCE = 0.1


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
    config.sampling.d_min, config.sampling.d_max = -LATERAL, LATERAL
    config.debug.multiproc = False
    config.debug.logging_level = "ERROR"
    config.debug.show_plots = config.debug.save_plots = False
    return config


def _centre(state: ReactivePlannerState, rear: float):
    c = ReactivePlannerState.shift_state_to_center(state, rear)
    return (int(c.time_step), float(c.position[0]), float(c.position[1]),
            float(c.orientation), float(c.velocity))  # fmt: skip


def _moved(poses) -> float:
    return math.hypot(poses[-1][1] - poses[0][1], poses[-1][2] - poses[0][2])


def drive(scenario, problem, length, width, min_turning_radius, max_steps=None) -> ReactiveResult:
    """Run the planner in its replanning loop from the initial state to the goal."""
    logging.getLogger("RP_LOGGER").setLevel(logging.ERROR)
    problem = copy.deepcopy(problem)  # the planner edits the initial state it is given
    result = ReactiveResult()
    t0 = time.perf_counter()
    try:
        config = configuration(scenario, problem, length, width, min_turning_radius)
        routes = RoutePlanner(scenario.lanelet_network, problem).plan_routes()
        ref = ReferencePathPlanner(scenario.lanelet_network, problem, routes)
        path = ref.plan_shortest_reference_path().reference_path
        planner = ReactivePlanner(config)
        # the planner's own set_reference_path(path) passes no CLCS parameters, which
        # commonroad-clcs 2025.2 needs: its default parameters, given here
        planner.set_reference_path(
            coordinate_system=CoordinateSystem(path, clcs_params=CLCSParams())
        )
    except Exception as exc:  # the route planner raises plain exceptions on unroutable scenes
        result.failure = f"set-up: {type(exc).__name__}: {exc}"[:160]
        result.wall_s = time.perf_counter() - t0
        return result
    goal_steps = problem.goal.state_list[0].time_step
    limit = max_steps or int(goal_steps.end)
    rear = config.vehicle.wb_rear_axle
    every = config.planning.replanning_frequency
    optimal = None
    planner.record_state_and_input(planner.x_0)
    result.poses.append(_centre(planner.x_0, rear))
    while not planner.goal_reached():
        count = len(planner.record_state_list) - 1
        if count >= limit:
            result.failure = "goal time window over"
            break
        if count >= STALL_STEPS and _moved(result.poses[-STALL_STEPS:]) < STALL_DISTANCE:
            result.failure = f"stands still ({STALL_STEPS} steps)"
            break
        k = count % every
        if k == 0 or optimal is None:
            planner.set_desired_velocity(DESIRED_SPEED, current_speed=planner.x_0.velocity)
            try:
                optimal = planner.plan()
            except Exception as exc:  # raised inside the planner (coordinate system, ...)
                result.failure = f"planner: {type(exc).__name__}: {exc}"[:160]
                break
            result.plans += 1
            if not optimal:
                reasons = planner.infeasible_reason_dict or {}
                worst = max(reasons, key=reasons.get) if reasons else "none"
                result.failure = f"no feasible trajectory (most samples: {worst})"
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
