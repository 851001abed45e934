"""CommonRoad scenarios of assistance requests (commonroad-io; docs/commonroad.md).

Per :class:`~dcpp_sumo.commonroad.scenes.RequestScene`, in ``DIR/<name>/``:

- ``scenario.xml``: the local lanelet network (segments within :data:`REGION_MARGIN` of the
  start, the candidates and the obstacles), the obstacles as static obstacles, the road users
  around the ego as dynamic obstacles with their recorded trajectories over the horizon, and
  the planning problem (initial state at the request, goal region where the candidates end).
- ``candidate-<rank>.solution.xml``: each candidate as a CommonRoad solution trajectory (KS
  model: its path at :data:`CANDIDATE_SPEED`, backwards where it reverses);
  ``driven.solution.xml``: the trajectory the ego drove (recorded), when it drove one.
- ``meta.json``: the candidates' ranks, costs and ODD modifications, the driven rank, the
  segment ↔ lanelet ids, the obstacle ids and where the scene comes from.

Coordinates are net XY [m]; time step :data:`DT` s, step 0 at the request.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
from commonroad.common.file_writer import CommonRoadFileWriter, OverwriteExistingFile
from commonroad.common.solution import (
    CommonRoadSolutionWriter,
    CostFunction,
    PlanningProblemSolution,
    Solution,
    VehicleModel,
    VehicleType,
)
from commonroad.common.util import AngleInterval, Interval
from commonroad.geometry.shape import Rectangle
from commonroad.planning.goal import GoalRegion
from commonroad.planning.planning_problem import PlanningProblem, PlanningProblemSet
from commonroad.prediction.prediction import TrajectoryPrediction
from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType, StaticObstacle
from commonroad.scenario.scenario import Location, Scenario, ScenarioID, Tag
from commonroad.scenario.state import CustomState, InitialState, KSState
from commonroad.scenario.trajectory import Trajectory
from shapely.geometry import MultiPoint, Polygon, box

from dcpp_sumo import __version__
from dcpp_sumo.commonroad.lanelets import to_lanelet_network
from dcpp_sumo.commonroad.scenes import RequestScene
from dcpp_sumo.fileio import write_json
from dcpp_sumo.network.segments import SegmentMap

DT = 0.1
"""Time step [s] of the exported scenarios."""
REGION_MARGIN = 30.0
"""Segments within this [m] of the scene's start, candidates and obstacles are exported."""
OBSTACLE_MARGIN = 60.0
"""Obstacles farther than this [m] from the start are left out."""
CANDIDATE_SPEED = 2.0
"""Speed [m/s] at which a candidate's path is timed in its solution trajectory."""
GOAL_LENGTH, GOAL_WIDTH = 4.0, 3.0
"""The goal rectangle around the end of the recommended candidate [m]."""
GOAL_ANGLE = 0.6
"""± heading tolerance [rad] of the goal."""
PLANNING_PROBLEM_ID = 1
FIRST_OBSTACLE_ID = 100
FIRST_LANELET_ID = 1000


@dataclass(frozen=True)
class Exported:
    """One written scene: its folder and what went into it."""

    folder: Path
    scenario: Path
    solutions: dict  # rank or "driven" → path
    meta: dict


def _scenario_id(scene: RequestScene, index: int) -> ScenarioID:
    name = re.sub(r"[^A-Za-z0-9]", "", scene.net.name.split(".")[0]) or "net"
    return ScenarioID(
        country_id="ZAM",
        map_name=name[:30],
        map_id=1,
        obstacle_behavior="T",
        configuration_id=index + 1,
        prediction_id=1,
    )


def _region(scene: RequestScene) -> Polygon:
    pts = [tuple(p[:2]) for c in scene.doc["candidates"] for p in c["path"]]
    start = scene.doc["candidates"][0]["path"][0]
    for o in _obstacles_near(scene, start):
        pts += [tuple(p) for p in o["polygon"]]
    return MultiPoint(pts).convex_hull.buffer(REGION_MARGIN)


def _obstacles_near(scene: RequestScene, start) -> list[dict]:
    here = box(start[0], start[1], start[0], start[1]).buffer(OBSTACLE_MARGIN)
    return [o for o in scene.doc["obstacles"] if Polygon(o["polygon"]).intersects(here)]


def _rectangle(polygon: Polygon) -> tuple[float, float, float, float, float]:
    """Centre x, y, length, width [m] and heading [rad] of a box polygon."""
    rect = np.asarray(polygon.minimum_rotated_rectangle.exterior.coords)[:4]
    a, b, c = rect[0], rect[1], rect[2]
    s1, s2 = np.linalg.norm(b - a), np.linalg.norm(c - b)
    long = b - a if s1 >= s2 else c - b
    centre = rect.mean(axis=0)
    return centre[0], centre[1], max(s1, s2), min(s1, s2), math.atan2(long[1], long[0])


def _static(ids, scene: RequestScene, start) -> list[StaticObstacle]:
    out = []
    for o in _obstacles_near(scene, start):
        x, y, length, width, yaw = _rectangle(Polygon(o["polygon"]))
        state = InitialState(
            position=np.array([x, y]),
            orientation=yaw,
            velocity=0.0,
            time_step=0,
            yaw_rate=0.0,
            slip_angle=0.0,
            acceleration=0.0,
        )
        out.append(
            StaticObstacle(next(ids), ObstacleType.PARKED_VEHICLE, Rectangle(length, width), state)
        )
    return out


def _unwrap_interp(t: np.ndarray, tq: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    return np.interp(tq, t, np.unwrap(yaw))


def _is_obstacle(rows, boxes) -> bool:
    """True for the obstacle's own vehicle: its centre always inside one obstacle box (the
    candidates document's obstacles carry no SUMO id)."""
    x, y = rows.x.to_numpy(), rows.y.to_numpy()
    return any(bool(shapely.contains_xy(b, x, y).all()) for b in boxes)


def _dynamic(ids, scene: RequestScene, n_steps: int) -> tuple[list[DynamicObstacle], dict]:
    """The recorded road users (fcd every 0.5 s) interpolated to :data:`DT`."""
    out, names = [], {}
    if scene.traffic is None or not len(scene.traffic):
        return out, names
    static_ids = {o.get("id") for o in scene.doc["obstacles"]}
    boxes = [Polygon(o["polygon"]) for o in scene.doc["obstacles"]]
    for vehicle, rows in scene.traffic.groupby("vehicle", sort=True):
        rows = rows.sort_values("time")
        t = rows.time.to_numpy() - scene.time
        k0, k1 = math.ceil(t[0] / DT - 1e-9), min(math.floor(t[-1] / DT + 1e-9), n_steps)
        if vehicle in static_ids or k1 - k0 < 1 or _is_obstacle(rows, boxes):
            continue
        tq = np.arange(k0, k1 + 1) * DT
        x, y = np.interp(tq, t, rows.x), np.interp(tq, t, rows.y)
        yaw, v = _unwrap_interp(t, tq, rows.yaw.to_numpy()), np.interp(tq, t, rows.speed)
        states = [
            CustomState(
                position=np.array([x[i], y[i]]),
                orientation=float(yaw[i]),
                velocity=float(v[i]),
                time_step=int(k0 + i),
            )
            for i in range(len(tq))
        ]
        shape = Rectangle(float(rows.length.iloc[0]), float(rows.width.iloc[0]))
        init = InitialState(
            position=states[0].position,
            orientation=states[0].orientation,
            velocity=states[0].velocity,
            time_step=k0,
            yaw_rate=0.0,
            slip_angle=0.0,
            acceleration=0.0,
        )
        kind = ObstacleType.PEDESTRIAN if shape.length < 1.0 else ObstacleType.CAR
        oid = next(ids)
        names[oid] = str(vehicle)
        out.append(
            DynamicObstacle(
                oid,
                kind,
                shape,
                init,
                TrajectoryPrediction(Trajectory(k0 + 1, states[1:]), shape)
                if len(states) > 1
                else None,
            )
        )
    return out, names


def _planning_problem(scene: RequestScene, n_steps: int) -> PlanningProblem:
    best = scene.doc["candidates"][0]
    x, y, yaw, _ = best["path"][0]
    gx, gy, gyaw, _ = best["path"][-1]
    init = InitialState(
        position=np.array([x, y]),
        orientation=yaw,
        velocity=scene.ego_speed,
        time_step=0,
        yaw_rate=0.0,
        slip_angle=0.0,
        acceleration=0.0,
    )
    goal = CustomState(
        position=Rectangle(GOAL_LENGTH, GOAL_WIDTH, np.array([gx, gy]), gyaw),
        orientation=AngleInterval(gyaw - GOAL_ANGLE, gyaw + GOAL_ANGLE),
        time_step=Interval(0, max(n_steps, 1)),
    )
    return PlanningProblem(PLANNING_PROBLEM_ID, init, GoalRegion([goal]))


def path_states(path, speed: float = CANDIDATE_SPEED) -> list[KSState]:
    """A candidate's poses timed at ``speed`` (backwards where it reverses), every :data:`DT`."""
    p = np.asarray(path, dtype=float)
    step = np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1]))
    s = np.concatenate([[0.0], np.cumsum(step)])
    sq = np.arange(0.0, s[-1] + 1e-9, speed * DT)
    if sq[-1] < s[-1]:
        sq = np.append(sq, s[-1])
    x, y = np.interp(sq, s, p[:, 0]), np.interp(sq, s, p[:, 1])
    yaw = np.interp(sq, s, np.unwrap(p[:, 2]))
    direction = p[np.minimum(np.searchsorted(s, sq, side="right") - 1, len(p) - 1), 3]
    return [
        KSState(
            position=np.array([x[i], y[i]]),
            orientation=float(yaw[i]),
            velocity=float(speed * direction[i]) if 0 < i < len(sq) - 1 else 0.0,
            steering_angle=0.0,
            time_step=i,
        )
        for i in range(len(sq))
    ]


def driven_states(scene: RequestScene) -> list[KSState] | None:
    """The ego's recorded trajectory from the request to the end of the driven execution."""
    if scene.driven_rank is None or scene.ego is None or len(scene.ego) < 2:
        return None
    rows = scene.ego.sort_values("time")
    t = rows.time.to_numpy() - scene.time
    end = min(scene.execution[1] - scene.time, t[-1])
    tq = np.arange(0, math.floor(end / DT + 1e-9) + 1) * DT
    x, y = np.interp(tq, t, rows.x), np.interp(tq, t, rows.y)
    yaw, v = _unwrap_interp(t, tq, rows.yaw.to_numpy()), np.interp(tq, t, rows.speed)
    return [
        KSState(
            position=np.array([x[i], y[i]]),
            orientation=float(yaw[i]),
            velocity=float(v[i]),
            steering_angle=0.0,
            time_step=i,
        )
        for i in range(len(tq))
    ]


def _solution(scenario_id: ScenarioID, states: list[KSState]) -> Solution:
    pps = PlanningProblemSolution(
        planning_problem_id=PLANNING_PROBLEM_ID,
        vehicle_model=VehicleModel.KS,
        vehicle_type=VehicleType.FORD_ESCORT,
        cost_function=CostFunction.SA1,
        trajectory=Trajectory(0, states),
    )
    return Solution(scenario_id, [pps])


def build_scenario(scene: RequestScene, segment_map: SegmentMap, index: int = 0):
    """(Scenario, PlanningProblemSet, meta) of one scene."""
    sid = _scenario_id(scene, index)
    start = scene.doc["candidates"][0]["path"][0]
    n_steps = max(round(scene.horizon / DT), 1)
    lanelets = to_lanelet_network(
        segment_map, [s.id for s in segment_map.query(_region(scene))], FIRST_LANELET_ID
    )
    scenario = Scenario(
        DT,
        scenario_id=sid,
        author="dcpp_sumo",
        affiliation="dcpp_sumo",
        source=f"dcpp_sumo {__version__}",
        tags={Tag.URBAN},
    )
    scenario.add_objects(lanelets.network)
    ids = iter(range(FIRST_OBSTACLE_ID, FIRST_LANELET_ID - 1))
    static = _static(ids, scene, start)
    dynamic, names = _dynamic(ids, scene, n_steps)
    scenario.add_objects(static + dynamic)
    problem = _planning_problem(scene, n_steps)
    meta = {
        "schema": 1,
        "scenario_id": str(sid),
        "dt": DT,
        "time": scene.time,
        "horizon_s": n_steps * DT,
        "source": scene.source,
        "vehicle": scene.doc["vehicle"],
        "driven_rank": scene.driven_rank,
        "execution": list(scene.execution) if scene.execution else None,
        "lanelets": dict(lanelets.lanelet_ids),
        "static_obstacles": [o.obstacle_id for o in static],
        "dynamic_obstacles": {str(k): v for k, v in names.items()},
        "candidates": [
            {
                k: c[k]
                for k in (
                    "rank",
                    "recommended",
                    "cost",
                    "length_m",
                    "min_clearance_m",
                    "route_segments",
                    "odd_modifications",
                )
                if k in c
            }
            | {"driven": c["rank"] == scene.driven_rank}
            for c in scene.doc["candidates"]
        ],
    }
    return scenario, PlanningProblemSet([problem]), meta


def _location(scene: RequestScene, segment_map: SegmentMap) -> Location:
    """The request's place in lon/lat when the net is geo-referenced (else CommonRoad's none)."""
    if segment_map.projection is None:
        return Location()
    x, y = scene.doc["candidates"][0]["path"][0][:2]
    lon, lat = segment_map.projection.to_lonlat([[x, y]])[0]
    return Location(gps_latitude=float(lat), gps_longitude=float(lon))


def write_scene(scene: RequestScene, segment_map: SegmentMap, out: Path, index: int = 0):
    """Write one scene's folder ``out/<name>`` (module docstring); returns :class:`Exported`."""
    scenario, problems, meta = build_scenario(scene, segment_map, index)
    folder = Path(out) / scene.name
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "scenario.xml"
    CommonRoadFileWriter(
        scenario,
        problems,
        author="dcpp_sumo",
        affiliation="dcpp_sumo",
        source=f"dcpp_sumo {__version__}",
        tags={Tag.URBAN},
        location=_location(scene, segment_map),
    ).write_to_file(str(path), OverwriteExistingFile.ALWAYS)
    solutions = {}
    for c in scene.doc["candidates"]:
        name = f"candidate-{c['rank']}.solution.xml"
        _write_solution(_solution(scenario.scenario_id, path_states(c["path"])), folder, name)
        solutions[c["rank"]] = folder / name
        meta["candidates"][c["rank"] - 1]["solution"] = name
    driven = driven_states(scene)
    if driven is not None:
        _write_solution(_solution(scenario.scenario_id, driven), folder, "driven.solution.xml")
        solutions["driven"] = folder / "driven.solution.xml"
        meta["driven_solution"] = "driven.solution.xml"
    write_json(folder / "meta.json", meta)
    return Exported(folder, path, solutions, meta)


def _write_solution(solution: Solution, folder: Path, name: str) -> None:
    CommonRoadSolutionWriter(solution).write_to_file(str(folder), name, overwrite=True)
