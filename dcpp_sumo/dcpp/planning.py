"""Phase II: RRT* in a Reeds-Shepp state space (OMPL) on the occupancy grid.

The only module that imports ``ompl``. A path is planned for the vehicle's geometric centre
from the start pose to the goal pose inside the cells a Phase I route allows. The validity
check reads the grid's clearance map (distance to the nearest cell that is not allowed): the
centre alone decides most states, the covering circles most others, and the exact rectangle
(its perimeter points) the rest, so the Python callback stays a few microseconds on average.

Determinism: :func:`seed` restarts OMPL's RNG (each request for candidates calls it before it
builds anything that samples) and every solve stops on an iteration count, so the paths of a
request depend on its seed and problem only: the same in every process, whatever the process
planned before. A wall-clock cap is only a safety net (a capped solve is logged as not
reproducible).
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from dataclasses import dataclass

import numpy as np
import shapely

from dcpp_sumo.dcpp import vehicle_defaults as vd
from dcpp_sumo.dcpp.occupancy import GridFrame
from dcpp_sumo.errors import InputError, ToolError, Unfeasible
from dcpp_sumo.network.geometry import cumulative_length, steps

log = logging.getLogger(__name__)

FOOTPRINT_CIRCLES = 4
PERIMETER_SPACING = 0.1
"""Spacing of the exact footprint check's points around the rectangle [m]."""
SAMPLE_SPACING = 0.4
"""Spacing of the output poses [m] (≤ 0.5 m)."""
BACK_OFF = (2.0, 4.0, 6.0, 8.0)
"""Straight reversing distances tried before RRT* when leaving a tight spot [m]."""
MOTION_CHECK_STEP = 0.1
"""Distance between validity checks along a motion [m]."""
HEADING_WINDOW = 0.4
"""Heading changes are measured over at least this much driving [m] (:func:`heading_rate`)."""

PLANNERS = {
    "rrt_star": lambda og: og.RRTstar,
    "informed_rrt_star": lambda og: og.InformedRRTstar,
}
"""OMPL's asymptotically optimal planners a sampled piece may use (``PlannerSettings.planner``).
Informed RRT* samples only where a shorter path can be once it has one."""


class PlanningFailed(Unfeasible):
    """RRT* found no path within its iteration budget."""


@dataclass(frozen=True)
class Vehicle:
    """Footprint [m] and minimum turning radius [m] of the ego."""

    length: float = vd.LENGTH
    width: float = vd.WIDTH
    min_turning_radius: float = vd.MIN_TURNING_RADIUS


@dataclass(frozen=True)
class Pose:
    """Geometric centre [m] and yaw [rad, CCW from +x]."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class PlannerSettings:
    """RRT* budget: ``iterations`` once a solution exists, at most ``max_iterations``."""

    iterations: int = 60
    max_iterations: int = 2000
    time_cap_s: float = 1.0
    margin: float = 0.3  # safety margin around the footprint [m]
    goal_tolerance: float = 0.5  # Reeds-Shepp distance to the goal pose
    range: float = 4.0  # longest RRT* extension [m]
    goal_bias: float = 0.2
    box_margin: float = 4.0  # sampling box around the two poses of a piece [m]
    analytic: bool = True  # try analytic Reeds-Shepp curves before sampling
    analytic_radii: tuple[float, ...] = (1.0, 1.5, 2.5, 4.0)  # × the minimum turning radius
    simplify: bool = True
    planner: str = "rrt_star"  # a key of PLANNERS
    bypass: bool = True  # try the lane-aligned bypass primitives (dcpp_sumo.dcpp.bypass) first
    bypass_speed: float = 3.0  # manoeuvre speed the bypass curvature is bounded for [m/s]
    lateral_accel: float = 1.5  # lateral acceleration allowed at that speed [m/s²]
    edge_margin: float = 0.1  # margin to the edges of the drivable corridor [m]


@dataclass(frozen=True, eq=False)
class PlannedPath:
    """Poses every ≤ 0.5 m: columns x [m], y [m], yaw [rad], direction (+1 forward, -1 reverse)."""

    poses: np.ndarray
    length: float
    iterations: int
    solve_ms: float
    planner: str = "rrt_star"  # "bypass" | "reeds_shepp" | "rrt_star" (pieces joined: the last)

    @property
    def direction_changes(self) -> int:
        """Number of switches between forward and reverse."""
        d = self.poses[:, 3]
        return int(np.count_nonzero(d[1:] != d[:-1]))


def seed(value: int) -> int:
    """Restart OMPL's RNG from ``value`` and return it (OMPL has no seed 0).

    The solves that follow sample as in a fresh process seeded with ``value``, whatever was
    planned before; any seed may follow any other.

    Every OMPL object that samples (state sampler, planner, path simplifier) makes its own
    ``RNG``, seeded from one process-wide sequence that ``RNG.setSeed`` starts, and the binding
    exposes no seed of those RNGs; so the sequence is restarted. OMPL 2 restarts it on a later
    ``setSeed`` too and only logs that sampling "already started" (silenced here). That it
    really restarts is checked each time (two RNGs made after two restarts draw the same
    seed): should a version of OMPL stop doing so, this raises rather than let paths depend on
    what the process planned before.
    """
    if int(value) < 1:
        raise InputError(f"seed: must be an integer >= 1, got {value}")
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(value))
        first = ou.RNG().getLocalSeed()
        ou.RNG.setSeed(int(value))
        again = ou.RNG().getLocalSeed()
        ou.RNG.setSeed(int(value))
    finally:
        ou.setLogLevel(ou.LOG_ERROR)  # the simplifier's "may touch" notes: we re-check paths
    if first != again:
        raise ToolError("OMPL's RNG.setSeed no longer restarts its seed sequence: paths "
                        "would depend on what the process planned before")  # fmt: skip
    return int(value)


def footprints(poses: np.ndarray, vehicle: Vehicle) -> np.ndarray:
    """Footprint rectangles (shapely polygons) of the vehicle at centre poses (N, ≥3)."""
    hl, hw = vehicle.length / 2.0, vehicle.width / 2.0
    body = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    x = poses[:, 0:1] + c * body[:, 0] - s * body[:, 1]
    y = poses[:, 1:2] + s * body[:, 0] + c * body[:, 1]
    return shapely.polygons(np.stack([x, y], axis=-1))


def footprint_offsets(vehicle: Vehicle, count: int = FOOTPRINT_CIRCLES) -> tuple[np.ndarray, float]:
    """Circle centres along the axis [m from the centre] and their radius [m]."""
    half = vehicle.length / (2 * count)
    offsets = -vehicle.length / 2 + half * (2 * np.arange(count) + 1)
    return offsets, math.hypot(half, vehicle.width / 2)


def perimeter_points(vehicle: Vehicle, spacing: float = PERIMETER_SPACING) -> np.ndarray:
    """Points around the footprint rectangle, at most ``spacing`` apart, in the body frame [m]."""
    hl, hw = vehicle.length / 2, vehicle.width / 2
    corners = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw], [hl, hw]])
    points = []
    for a, b in itertools.pairwise(corners):
        n = max(1, math.ceil(np.linalg.norm(b - a) / spacing))
        points.append(a + (b - a) * (np.arange(n) / n)[:, None])
    return np.vstack(points)


class FootprintChecker:
    """Footprint validity on a clearance map, from cheap to exact.

    1. the centre's clearance beyond half the diagonal (plus margin): valid; within half the
       width: invalid (the inscribed disc touches a forbidden cell);
    2. the covering circles all clear: valid;
    3. otherwise the rectangle's perimeter points, each clear by the margin plus half their
       spacing (clearance is 1-Lipschitz, so nothing slips between two points).
    """

    def __init__(self, clearance: np.ndarray, frame: GridFrame, vehicle: Vehicle, margin: float):
        self.clearance = clearance
        self.frame = frame
        self.offsets, radius = footprint_offsets(vehicle)
        self.circle_need = radius + margin
        self.outer = math.hypot(vehicle.length, vehicle.width) / 2 + margin
        self.inner = vehicle.width / 2 + margin
        self.perimeter = perimeter_points(vehicle)
        self.perimeter_need = margin + PERIMETER_SPACING / 2
        self.rows, self.cols = clearance.shape
        self.inv = 1.0 / frame.resolution

    def _at(self, x: float, y: float) -> float:
        col = int((x - self.frame.x0) * self.inv)
        row = int((y - self.frame.y0) * self.inv)
        if 0 <= row < self.rows and 0 <= col < self.cols:
            return self.clearance[row, col]
        return 0.0

    def __call__(self, state) -> bool:
        x, y, yaw = state.getX(), state.getY(), state.getYaw()
        centre = self._at(x, y)
        if centre > self.outer:
            return True
        if centre <= self.inner:
            return False
        c, s = math.cos(yaw), math.sin(yaw)
        if all(self._at(x + o * c, y + o * s) > self.circle_need for o in self.offsets):
            return True
        return self.all_valid(np.array([[x, y, yaw]]))

    def all_valid(self, poses: np.ndarray) -> bool:
        """Exact-rectangle (perimeter) check of many poses (N, ≥3) at once."""
        c, s = np.cos(poses[:, 2:3]), np.sin(poses[:, 2:3])
        px, py = self.perimeter[:, 0], self.perimeter[:, 1]
        x = poses[:, 0:1] + c * px - s * py
        y = poses[:, 1:2] + s * px + c * py
        row, col = self.frame.cells(x, y)
        inside = (row >= 0) & (row < self.rows) & (col >= 0) & (col < self.cols)
        if not inside.all():
            return False
        return bool((self.clearance[row, col] > self.perimeter_need).all())


def plan_path(
    clearance: np.ndarray,
    frame: GridFrame,
    start: Pose,
    goal: Pose,
    vehicle: Vehicle,
    settings: PlannerSettings = PlannerSettings(),
) -> PlannedPath:
    """Plan with RRT* (Reeds-Shepp) from ``start`` to ``goal`` inside the allowed cells.

    Raises
    ------
    PlanningFailed
        Start or goal invalid, or no solution within ``settings.max_iterations``.
    """
    from ompl import base as ob
    from ompl import geometric as og

    checker = FootprintChecker(clearance, frame, vehicle, settings.margin)
    for name, pose in (("start", start), ("goal", goal)):
        if not checker.all_valid(np.array([[pose.x, pose.y, pose.yaw]])):
            raise PlanningFailed(
                f"{name} pose ({pose.x:.1f}, {pose.y:.1f}) is not clear of obstacles"
            )
    space = ob.ReedsSheppStateSpace(vehicle.min_turning_radius)
    space.setBounds(_bounds(ob, frame, start, goal, settings.box_margin))
    t0 = time.perf_counter()
    direct = _analytic(ob, start, goal, checker, vehicle, settings) if settings.analytic else None
    if direct is not None:
        ms = (time.perf_counter() - t0) * 1000.0
        return PlannedPath(direct, _length(direct), 0, ms, "reeds_shepp")
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(checker)
    si.setStateValidityCheckingResolution(MOTION_CHECK_STEP / space.getMaximumExtent())
    si.setup()
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(_state(space, start), _state(space, goal), settings.goal_tolerance)
    pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    planner = PLANNERS[settings.planner](og)(si)
    planner.setRange(settings.range)
    planner.setGoalBias(settings.goal_bias)
    planner.setProblemDefinition(pdef)
    planner.setup()
    solved_at: list[int] = []

    def done() -> bool:
        n = planner.numIterations()
        if not solved_at and math.isfinite(planner.bestCost().value()):  # pdef: only at the end
            solved_at.append(n)
        if (solved_at and n >= solved_at[0] + settings.iterations) or n >= settings.max_iterations:
            return True
        if time.perf_counter() - t0 > settings.time_cap_s:
            log.warning(
                "RRT* hit its %.1f s cap: this path is not reproducible", settings.time_cap_s
            )
            return True
        return False

    planner.solve(ob.PlannerTerminationCondition(done))
    if not pdef.hasExactSolution():
        raise PlanningFailed(f"no path within {planner.numIterations()} RRT* iterations")
    path = pdef.getSolutionPath()
    if settings.simplify:
        path = _simplified(si, path, checker)
    poses = _poses(path)
    return PlannedPath(
        poses, float(path.length()), planner.numIterations(), (time.perf_counter() - t0) * 1000.0
    )


def plan_through(
    clearance: np.ndarray,
    frame: GridFrame,
    poses: list[Pose],
    vehicle: Vehicle,
    settings: PlannerSettings = PlannerSettings(),
) -> PlannedPath:
    """Plan start → waypoints → goal piece by piece and join the pieces.

    A vehicle stopped close behind an obstacle first tries to back off straight
    (:data:`BACK_OFF` metres) when no direct curve leaves its position.
    """
    poses = list(poses)
    if len(poses) > 1 and not _connects(frame, clearance, poses[0], poses[1], vehicle, settings):
        for distance in BACK_OFF:
            back = Pose(
                poses[0].x - distance * math.cos(poses[0].yaw),
                poses[0].y - distance * math.sin(poses[0].yaw),
                poses[0].yaw,
            )
            if _connects(frame, clearance, poses[0], back, vehicle, settings) and _connects(
                frame, clearance, back, poses[1], vehicle, settings
            ):
                poses.insert(1, back)
                break
    pieces, here = [], poses[0]
    for goal in poses[1:]:  # each piece starts where the last one really ended (within tolerance)
        pieces.append(plan_path(clearance, frame, here, goal, vehicle, settings))
        here = Pose(*pieces[-1].poses[-1, :3])
    joined = np.vstack([pieces[0].poses, *(p.poses[1:] for p in pieces[1:])])
    sampled = any(p.planner == "rrt_star" for p in pieces)
    return PlannedPath(
        joined,
        sum(p.length for p in pieces),
        sum(p.iterations for p in pieces),
        sum(p.solve_ms for p in pieces),
        "rrt_star" if sampled else "reeds_shepp",
    )


def heading_rate(poses: np.ndarray, over: float = HEADING_WINDOW) -> float:
    """The largest heading change per metre [rad/m] of a pose list (N, 4), measured over at
    least ``over`` [m] of driving in one direction (a kink shows however densely sampled)."""
    worst = 0.0
    change = np.flatnonzero(poses[1:, 3] != poses[:-1, 3]) + 1
    for run in np.split(np.arange(len(poses)), change):
        if len(run) < 2:
            continue
        part = poses[run]
        s = cumulative_length(part)
        j = np.searchsorted(s, s + over)
        ok = j < len(part)
        if not ok.any():
            continue
        i, j = np.flatnonzero(ok), j[ok]
        turn = np.abs(np.angle(np.exp(1j * (part[j, 2] - part[i, 2]))))
        worst = max(worst, float((turn / (s[j] - s[i])).max()))
    return worst


def _connects(
    frame: GridFrame,
    clearance: np.ndarray,
    a: Pose,
    b: Pose,
    vehicle: Vehicle,
    settings: PlannerSettings,
) -> bool:
    """True when an analytic Reeds-Shepp curve from a to b is valid."""
    from ompl import base as ob

    checker = FootprintChecker(clearance, frame, vehicle, settings.margin)
    return _analytic(ob, a, b, checker, vehicle, settings) is not None


def _analytic(
    ob, a: Pose, b: Pose, checker: FootprintChecker, vehicle: Vehicle, settings: PlannerSettings
) -> np.ndarray | None:
    """The optimal Reeds-Shepp curve from a to b for the smallest radius whose curve is valid.

    A curve with a radius above the minimum is drivable too and often fits a lane where the
    tightest one cuts a corner (Hybrid A*'s analytic expansion, tried before sampling).
    """
    for factor in sorted(settings.analytic_radii):  # a larger radius never gives a shorter curve
        space = ob.ReedsSheppStateSpace(vehicle.min_turning_radius * factor)
        poses = _direct(space, a, b, checker)
        if poses is not None:
            return poses
    return None


def _bounds(ob, frame: GridFrame, a: Pose, b: Pose, margin: float):
    """Sampling bounds: the box around both poses grown by ``margin`` [m], inside the grid."""
    rows, cols = frame.shape
    x_lo, x_hi = frame.x0, frame.x0 + cols * frame.resolution
    y_lo, y_hi = frame.y0, frame.y0 + rows * frame.resolution
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, max(min(a.x, b.x) - margin, x_lo))
    bounds.setHigh(0, min(max(a.x, b.x) + margin, x_hi))
    bounds.setLow(1, max(min(a.y, b.y) - margin, y_lo))
    bounds.setHigh(1, min(max(a.y, b.y) + margin, y_hi))
    return bounds


def _direct(space, a: Pose, b: Pose, checker: FootprintChecker) -> np.ndarray | None:
    """The optimal Reeds-Shepp curve from a to b when it is valid (no sampling needed)."""
    sa, sb, tmp = _state(space, a), _state(space, b), space.allocState()
    n = max(2, math.ceil(space.distance(sa, sb) / SAMPLE_SPACING) + 1)
    rows = []
    for t in np.linspace(0.0, 1.0, n):
        space.interpolate(sa, sb, float(t), tmp)
        rows.append([tmp.getX(), tmp.getY(), tmp.getYaw()])
    xyz = np.array(rows)
    return _with_direction(xyz) if checker.all_valid(xyz) else None


def _length(poses: np.ndarray) -> float:
    return float(steps(poses).sum())


def _state(space, pose: Pose):
    state = space.allocState()
    state.setX(pose.x)
    state.setY(pose.y)
    state.setYaw(pose.yaw)
    return state


def _simplified(si, path, checker: FootprintChecker):
    """Shortcut the path; keep the original if the shortcut is not valid at the output spacing."""
    from ompl import geometric as og

    copy = type(path)(path)
    og.PathSimplifier(si).simplifyMax(copy)
    return copy if checker.all_valid(_poses(copy)) else path


def _poses(path) -> np.ndarray:
    """States every ≤ SAMPLE_SPACING m with the driving direction of each step."""
    dense = type(path)(path)
    # interpolate() shares the count out over the pieces by length: leave room for rounding
    dense.interpolate(max(2, math.ceil(path.length() / SAMPLE_SPACING) + 2 * path.getStateCount()))
    states = (dense.getState(i) for i in range(dense.getStateCount()))
    return _with_direction(np.array([[s.getX(), s.getY(), s.getYaw()] for s in states]))


def _with_direction(xyz: np.ndarray) -> np.ndarray:
    """Append +1 (forward) or -1 (reverse) per pose from the step to the next one."""
    step = np.diff(xyz[:, :2], axis=0)
    heading = np.column_stack([np.cos(xyz[:-1, 2]), np.sin(xyz[:-1, 2])])
    forward = np.sum(step * heading, axis=1) >= 0.0
    direction = np.where(np.append(forward, forward[-1] if len(forward) else True), 1.0, -1.0)
    return np.column_stack([xyz, direction])
