"""Exported scenarios judged by CommonRoad's drivability checker (commonroad-drivability-checker).

- :func:`collides`: a solution trajectory (the vehicle's rectangle along it, time-variant)
  against the scenario's static and dynamic obstacles.
- :func:`leaves_road`: the same trajectory against the road boundary of the lanelets it may
  use: the nominal ones (no type of :data:`~dcpp_sumo.commonroad.lanelets.NON_NOMINAL`) and
  those its ODD modifications open (:data:`~dcpp_sumo.commonroad.lanelets.PARAMETER_TYPES`).
"""

from __future__ import annotations

from collections.abc import Iterable

from commonroad.geometry.shape import Rectangle
from commonroad.prediction.prediction import TrajectoryPrediction
from commonroad.scenario.lanelet import LaneletNetwork
from commonroad.scenario.scenario import Scenario
from commonroad.scenario.trajectory import Trajectory
from commonroad_dc.boundary.boundary import create_road_boundary_obstacle
from commonroad_dc.collision.collision_detection.pycrcc_collision_dispatch import (
    create_collision_checker,
    create_collision_object,
)

from dcpp_sumo.commonroad.lanelets import NON_NOMINAL, PARAMETER_TYPES

ROAD_BOUNDARY = "obb_rectangles"
"""The drivability checker's road-boundary method (its default, the reactive planner's too):
rectangles along the contour of the lanelets' union. Its Delaunay ``triangulation`` (the
``triangle`` library) crashed the process on some exported networks."""


def _vehicle(trajectory: Trajectory, length: float, width: float):
    return create_collision_object(TrajectoryPrediction(trajectory, Rectangle(length, width)))


def collides(
    scenario: Scenario, trajectory: Trajectory, length: float, width: float, dynamic: bool = True
) -> bool:
    """True when the vehicle along ``trajectory`` touches a static (or, with ``dynamic``, a
    dynamic) obstacle of the scenario."""
    if not dynamic:
        only = Scenario(scenario.dt)
        only.add_objects(list(scenario.static_obstacles))
        scenario = only
    return bool(create_collision_checker(scenario).collide(_vehicle(trajectory, length, width)))


def allowed_network(network: LaneletNetwork, parameters: Iterable[str]) -> LaneletNetwork:
    """The lanelets a vehicle using the O+ ``parameters`` may drive on."""
    opened = set().union(*(PARAMETER_TYPES.get(p, set()) for p in parameters))
    keep = [ll for ll in network.lanelets if not (set(ll.lanelet_type) & NON_NOMINAL - opened)]
    return LaneletNetwork.create_from_lanelet_list(keep)


def leaves_road(
    scenario: Scenario,
    trajectory: Trajectory,
    length: float,
    width: float,
    parameters: Iterable[str] = (),
) -> bool:
    """True when the vehicle along ``trajectory`` leaves the lanelets ``parameters`` allow
    (the drivability checker's road-compliance test: collision with the road boundary)."""
    road = Scenario(scenario.dt)
    road.add_objects(allowed_network(scenario.lanelet_network, parameters))
    _, boundary = create_road_boundary_obstacle(road, method=ROAD_BOUNDARY)
    return bool(boundary.collide(_vehicle(trajectory, length, width)))


AREA_PARAMETERS = frozenset(PARAMETER_TYPES)
"""The O+ parameters that open lanelets outside the nominal road (``oncoming_lane`` opens
none: the oncoming lane is a nominal lanelet)."""


def disagreements(scenario: Scenario, meta: dict, solutions: dict) -> list[str]:
    """Where the checker's verdicts on an exported scene's candidates differ from our figures
    (empty: they agree). Per candidate (``solutions``: rank → its solution's trajectory):
    a static collision ⇔ ``min_clearance_m`` ≤ 0; it leaves the nominal road ⇔ its ODD
    modifications use an O+ area; it stays in the lanelets its own modifications open."""
    length, width = meta["vehicle"]["length"], meta["vehicle"]["width"]
    out = []
    for c in meta["candidates"]:
        traj = solutions[c["rank"]]
        params = {m["parameter"] for m in c["odd_modifications"]}
        clear = c["min_clearance_m"]
        if collides(scenario, traj, length, width, dynamic=False) != (
            clear is not None and clear <= 0.0
        ):
            out.append(f"candidate {c['rank']}: collision vs clearance {clear}")
        if leaves_road(scenario, traj, length, width) != bool(params & AREA_PARAMETERS):
            out.append(f"candidate {c['rank']}: nominal road vs {sorted(params)}")
        if leaves_road(scenario, traj, length, width, params):
            out.append(f"candidate {c['rank']}: leaves the lanelets {sorted(params)} open")
    return out
