"""FindPathCandidates (the paper's Algorithm 1): map update → drivable area → Phase I → Phase II.

Every Phase I route becomes a corridor (the union of its segments) on the occupancy grid and a
chain of waypoints (where the route enters and leaves each segment it takes beside the
obstacle); each piece between them is an analytic Reeds-Shepp curve where one is valid and an
RRT* plan otherwise (``dcpp_sumo.dcpp.planning``). The ODD modifications are then recomputed along
the real path, from the footprint at every pose, and each candidate is scored:

``cost = w1 * length + Σ_i w2 / p(i) + w_modifications * n_modifications
+ w_clearance * max(0, clearance_ref - min_clearance) + w_direction * direction_changes``

where the first two terms are the paper's formula along the segments the path's centre passes
(``p`` from the drivable area; ``p_opposite_lane`` where it drives against a lane's direction).
The cheapest candidate is recommended; ranks follow cost. The JSON is documented in
``docs/candidates.md``.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon, box
from shapely.geometry.base import BaseGeometry

from dcpp_sumo.dcpp import bypass, modifications, planning, routing
from dcpp_sumo.dcpp.cost_graph import OPPOSITE, Location, node_segment
from dcpp_sumo.dcpp.drivable import (
    DrivableArea,
    Obstacle,
    calculate_drivable_area,
    update_map,
)
from dcpp_sumo.dcpp.occupancy import (
    DEFAULT_RESOLUTION,
    ROAD_USER_MARGIN,
    OccupancyGrid,
    build_occupancy,
    longitudinal_buffer,
)
from dcpp_sumo.dcpp.odd import OddProfile
from dcpp_sumo.dcpp.planning import PlannedPath, PlannerSettings, Pose, Vehicle, footprints
from dcpp_sumo.dcpp.routing import Route
from dcpp_sumo.errors import NoCandidates
from dcpp_sumo.network.geometry import shape_per_metre, steps
from dcpp_sumo.network.segments import SegmentMap

log = logging.getLogger(__name__)

SCHEMA = 1
SCENE_MARGIN = 15.0
"""The local grid covers start, target and obstacles plus this margin [m]."""


@dataclass(frozen=True)
class Scoring:
    """Weights of the candidate cost terms (see the module docstring)."""

    w_modifications: float = 20.0
    w_clearance: float = 50.0
    clearance_ref: float = 1.0  # [m]
    w_direction: float = 10.0


@dataclass(frozen=True, eq=False)
class Candidate:
    """A path with the ODD modifications it needs and its cost."""

    route: Route
    path: PlannedPath
    odd_modifications: tuple[routing.OddModification, ...]
    cost_terms: dict[str, float]
    cost: float
    min_clearance: float
    rank: int = 0
    recommended: bool = False


@dataclass(frozen=True, eq=False)
class CandidateSet:
    """The candidates of one assistance request, best first, and the timings [ms]."""

    vehicle: Vehicle
    obstacles: tuple[Obstacle, ...]
    candidates: tuple[Candidate, ...]
    timing_ms: dict[str, float] = field(default_factory=dict)
    seed: int = 0
    categories: Mapping[str, str] = field(default_factory=dict)
    """The ODD category each modification the candidates list modifies (the profile's)."""

    @property
    def recommended(self) -> Candidate:
        """The cheapest candidate."""
        return self.candidates[0]


def pose_at(segment_map: SegmentMap, loc: Location, vehicle: Vehicle) -> Pose:
    """The centre pose of a vehicle whose front bumper is at ``loc`` (SUMO's position)."""
    return _pose_on(segment_map, loc.segment, loc.pos - vehicle.length / 2.0, reverse=False)


def _pose_on(segment_map: SegmentMap, segment: str, s: float, reverse: bool) -> Pose:
    seg = segment_map[segment]
    line = seg.centerline
    scale = shape_per_metre(seg.length, line.length)
    d = min(max(s * scale, 0.0), line.length)
    a = line.interpolate(max(d - 0.5, 0.0))
    b = line.interpolate(min(d + 0.5, line.length))
    p = line.interpolate(d)
    yaw = math.atan2(b.y - a.y, b.x - a.x) + (math.pi if reverse else 0.0)
    return Pose(p.x, p.y, math.atan2(math.sin(yaw), math.cos(yaw)))


ROUTE_COST_RATIO = 5.0
"""Phase I routes costing more than this times the best are not planned (the routes command
offers up to 10 times). The O+ options of one obstacle lie within it (a solid-line crossing
at p = 1 costs about 3.3 times a sidewalk at p = 3 past a parked car); proving that no
cheaper one exists farther away would otherwise search much of a city per request."""
ESCALATIONS = 2
"""When none of the k best routes can be planned, the 2k, then the 4k best are tried."""


def find_path_candidates(
    segment_map: SegmentMap,
    obstacles: Iterable[Obstacle],
    profile: OddProfile,
    ego: Location,
    target: Location,
    vehicle: Vehicle | None = None,
    road_users: Iterable[BaseGeometry] = (),
    settings: PlannerSettings | None = None,
    scoring: Scoring | None = None,
    k: int | None = None,
    seed: int = 1,
    resolution: float = DEFAULT_RESOLUTION,
    start_pose: Pose | None = None,
) -> CandidateSet:
    """The paper's FindPathCandidates for the ego whose front is at ``ego``.

    ``start_pose`` (centre, yaw) is where the vehicle really is, if it is not aligned with its
    lane (after an interrupted manoeuvre); by default the pose on the lane at ``ego``. When
    Phase II plans none of the k best routes (the vehicle does not fit beside the obstacle on
    them), the next routes are tried (2k, then 4k) before "zero candidates".

    Raises
    ------
    NoCandidates
        "Zero candidates found": no route, or no route RRT* could plan.
    InputError
        Ego or target not in the drivable area.
    """
    vehicle, settings = vehicle or Vehicle(), settings or PlannerSettings()
    scoring = scoring or Scoring()
    seed = planning.seed(seed)
    road_users = tuple(road_users)
    t0 = time.perf_counter()
    overlay = update_map(segment_map, obstacles)
    area = calculate_drivable_area(segment_map, overlay, profile)
    t1 = time.perf_counter()
    k = profile.k if k is None else k
    start = start_pose or pose_at(segment_map, ego, vehicle)  # the real pose, when known
    goal = pose_at(segment_map, target, vehicle)
    context = _PlanningContext(area, start, goal, vehicle, settings, road_users, resolution,
                               scoring.clearance_ref)  # fmt: skip
    found: list[Candidate] = []
    tried: set[tuple[str, ...]] = set()
    phase1 = 0.0
    for more in range(ESCALATIONS + 1):  # none of the k best planned: look further down
        t = time.perf_counter()
        routes = routing.find_routes(area, ego, target, k=k * 2**more, max_ratio=ROUTE_COST_RATIO)
        phase1 += time.perf_counter() - t
        fresh = [r for r in routes if r.segments not in tried]
        for route in fresh:
            tried.add(route.segments)
            path = context.plan(route)
            candidate = (
                None
                if path is None
                else _candidate(area, route, path, vehicle, road_users, scoring)
            )
            if candidate is not None:
                found.append(candidate)
        if found or not fresh:
            break
    t3 = time.perf_counter()
    if not found:
        raise NoCandidates(
            f"Zero candidates found: none of {len(tried)} routes from {ego.segment}:{ego.pos:g} "
            f"could be planned under profile {profile.name}"
        )
    found = distinct_paths(sorted(found, key=lambda c: c.cost))
    ranked = tuple(replace(c, rank=i + 1, recommended=i == 0) for i, c in enumerate(found))
    timing = {"map_update": t1 - t0, "phase1": phase1, "phase2": t3 - t1 - phase1, "total": t3 - t0}
    categories = {m.parameter: profile.category(m.parameter) or ""
                  for c in ranked for m in c.odd_modifications}  # fmt: skip
    return CandidateSet(vehicle, overlay.obstacles, ranked,
                        {k: round(v * 1000, 3) for k, v in timing.items()}, seed,
                        categories)  # fmt: skip


def with_preparation(result: CandidateSet, load_ms: float, prepare_ms: float) -> CandidateSet:
    """``result`` with the times [ms] of a one-shot request's preparation in ``timing_ms``:
    ``load`` (reading the map and the profile; not part of ``total``) and ``prepare`` (what
    the map and profile make before any request, read from the disk cache or built:
    ``dcpp_sumo.dcpp.profile_cache``), which ``total`` then includes."""
    timing = {"load": round(load_ms, 3), "prepare": round(prepare_ms, 3), **result.timing_ms}
    timing["total"] = round(result.timing_ms["total"] + prepare_ms, 3)
    return replace(result, timing_ms=timing)


SAME_PATH = 0.05
"""Two candidates whose poses all lie within this [m] of each other are one option."""


def distinct_paths(ranked: list[Candidate]) -> list[Candidate]:
    """The candidates, cheapest first, without those that drive the same path as a cheaper
    one (two routes that part only beyond where their paths end)."""
    kept: list[Candidate] = []
    for c in ranked:
        same = any(
            k.path.poses.shape == c.path.poses.shape
            and np.abs(k.path.poses[:, :2] - c.path.poses[:, :2]).max() <= SAME_PATH
            for k in kept
        )
        if not same:
            kept.append(c)
    return kept


def _scene(start: Pose, goal: Pose, obstacles: Iterable[Obstacle]) -> Polygon:
    points = [(start.x, start.y), (goal.x, goal.y)]
    for o in obstacles:
        points += list(o.polygon.exterior.coords)
    xs, ys = zip(*points, strict=True)
    return box(min(xs), min(ys), max(xs), max(ys)).buffer(SCENE_MARGIN, join_style="mitre")


class _PlanningContext:
    """What every route of one FindPathCandidates call shares: the poses, the blockers, the
    lazily built grid.

    Each route is planned as a lane-aligned bypass (:mod:`dcpp_sumo.dcpp.bypass`) first; where none
    fits, through waypoints with analytic Reeds-Shepp curves and RRT* on the occupancy grid.
    """

    def __init__(self, area: DrivableArea, start: Pose, goal: Pose, vehicle: Vehicle,
                 settings: PlannerSettings, road_users: tuple[BaseGeometry, ...],
                 resolution: float, preferred_clearance: float) -> None:  # fmt: skip
        self.area, self.start, self.goal = area, start, goal
        self.vehicle, self.settings = vehicle, settings
        self.road_users, self.resolution = road_users, resolution
        self.preferred_clearance = preferred_clearance
        self.here = footprints(np.array([[start.x, start.y, start.yaw]]), vehicle)[0]
        blockers = [longitudinal_buffer(o.polygon) for o in area.overlay.obstacles]
        blockers += [g.buffer(ROAD_USER_MARGIN) for g in road_users]
        free = self.here.buffer(settings.margin + 0.05)  # where it stands is free (as the grid)
        self.blockers = shapely.union_all(blockers).difference(free) if blockers else Polygon()
        self.lane_rules = lane_rules(area.segment_map, area.overlay.obstacles)
        self._occupancy: OccupancyGrid | None = None

    @property
    def occupancy(self) -> OccupancyGrid:
        if self._occupancy is None:
            window = _scene(self.start, self.goal, self.area.overlay.obstacles)
            self._occupancy = build_occupancy(self.area, window, self.resolution, self.road_users)
        return self._occupancy

    def plan(self, route: Route) -> PlannedPath | None:
        """The route's path; None when it cannot be planned."""
        m = self.area.segment_map
        corridor = shapely.union_all([m[s].polygon for s in route.segments])
        if self.settings.bypass:
            path = self._bypass(route, corridor)
            if path is not None:
                return path
        return self._sampled(route, corridor.buffer(0.05))

    def _bypass(self, route: Route, corridor: BaseGeometry) -> PlannedPath | None:
        m = self.area.segment_map
        lanes = home_lanes(m, route, self.start, REFERENCE_BEHIND + self.vehicle.length)
        behind = [m[s].polygon for s in lanes if self.area.usable(s)]
        allowed = shapely.union_all([corridor, *behind, self.here.buffer(0.2)])
        try:
            ref = bypass.ReferenceLine.from_polyline(
                np.vstack([np.asarray(m[s].centerline.coords) for s in lanes])
            )
        except ValueError:
            return None
        return bypass.plan_bypass(
            ref, allowed, self.blockers, self.start, self.goal, self.vehicle, self.settings,
            self.preferred_clearance, self.lane_rules,
        )  # fmt: skip

    def _sampled(self, route: Route, corridor: BaseGeometry) -> PlannedPath | None:
        """RRT* through the route's corridor and waypoints; None when it cannot be planned."""
        occupancy, settings, vehicle = self.occupancy, self.settings, self.vehicle
        allowed = occupancy.frame.rasterize([corridor])
        clearance = occupancy.clearance(
            allowed, [self.here.buffer(settings.margin + 2 * occupancy.frame.resolution)]
        )
        checker = planning.FootprintChecker(clearance, occupancy.frame, vehicle, settings.margin)
        name = " → ".join(route.segments)
        waypoints = _waypoints(self.area.segment_map, route, checker, vehicle)
        if waypoints is None:
            log.info("route %s: the vehicle does not fit beside the obstacle", name)
            return None
        chains = [[self.start, *waypoints, self.goal]]
        if waypoints:  # the waypoints may be what makes it infeasible: then straight to the goal
            chains.append([self.start, self.goal])
        for chain, budget in zip(chains, (settings, replace(settings, **DIRECT)), strict=False):
            try:
                path = planning.plan_through(clearance, occupancy.frame, chain, vehicle, budget)
            except planning.PlanningFailed as exc:
                log.info("route %s: %s", name, exc)
                continue
            rate = planning.heading_rate(path.poses)
            if rate <= TURN_TOLERANCE / vehicle.min_turning_radius:
                return path
            log.info("route %s: heading changes by %.2f rad/m where pieces join", name, rate)
        return None


DIRECT = {"planner": "informed_rrt_star", "max_iterations": 4000, "box_margin": 6.0}
"""The RRT* budget of a route planned from start to goal without waypoints (the last resort)."""
TURN_TOLERANCE = 1.05
"""A sampled path whose heading changes faster than this over the minimum turning radius is
not offered (Reeds-Shepp pieces joined within the goal tolerance can kink)."""


def lane_rules(m: SegmentMap, obstacles: Iterable[Obstacle]) -> tuple[bypass.LaneRule, ...]:
    """What SUMO's lane-based collision check sees of each obstacle: its extent along every
    lane it stands on (vehicles are mapped to lanes, so only lanes count)."""
    rules = []
    for obstacle in obstacles:
        for seg in m.query(obstacle.polygon):
            if seg.kind != "lane" or seg.polygon.intersection(obstacle.polygon).area < 1e-3:
                continue
            along = shapely.line_locate_point(
                seg.centerline, shapely.points(shapely.get_coordinates(obstacle.polygon))
            )
            rules.append(bypass.LaneRule(seg.polygon, seg.centerline, along.min(), along.max()))
    return tuple(rules)


REFERENCE_BEHIND = 15.0
"""The reference line of a bypass reaches this far [m] (plus a vehicle length) behind the
start, so that reversing stays on it."""


def home_lanes(m: SegmentMap, route: Route, start: Pose, behind: float) -> list[str]:
    """The lanes of the ego's own direction that end at the route's target segment and reach
    ``behind`` [m] behind the start: predecessors back from the target, the route's own first,
    then the straightest."""
    on_route = set(route.segments)
    chain = [node_segment(route.nodes[-1])]
    point = Point(start.x, start.y)
    for _ in range(MAX_HOME_LANES):
        line = LineString(np.vstack([np.asarray(m[s].centerline.coords) for s in chain]))
        if line.project(point) >= behind and line.distance(point) < bypass.REACH:
            break
        first = m[chain[0]]
        options = [p for p in m.predecessors.get(chain[0], ())
                   if p not in chain and m[p].kind == "lane"]  # fmt: skip
        if not options:
            break
        chain.insert(0, min(options, key=lambda p: (p not in on_route, _bend(m[p], first))))
    return chain


MAX_HOME_LANES = 12
"""Lanes followed back from the target at most."""


def _bend(before, after) -> float:
    """Heading change [rad] from the end of segment ``before`` to the start of ``after``."""
    (ax, ay), (bx, by) = before.centerline.coords[-2], before.centerline.coords[-1]
    (cx, cy), (dx, dy) = after.centerline.coords[0], after.centerline.coords[1]
    turn = math.atan2(dy - cy, dx - cx) - math.atan2(by - ay, bx - ax)
    return abs(math.remainder(turn, 2 * math.pi))


def _waypoints(m: SegmentMap, route: Route, checker, vehicle: Vehicle) -> list[Pose] | None:
    """Where the route enters and leaves each segment between its start and target nodes.

    On a bypass these are the poses beside the two ends of the blocked stretch, half a
    vehicle length outside it (the front is beside it before it enters, the rear after it
    leaves): the lane change happens before the obstacle and the return after it. Both are
    moved sideways by the one offset that keeps the whole stretch between them valid and lies
    nearest the ego's own lane (pass close, as drivers do: the shortest swerve and the least
    use of the O+ area); None when there is none (the route is too narrow for the vehicle: no
    RRT* budget is spent on it).
    """
    own = node_segment(route.nodes[0])
    home = m[own].centerline
    out = []
    for node, (a, b) in zip(route.nodes[1:-1], route.intervals[1:-1], strict=True):
        segment = node_segment(node)
        if segment == own:
            continue  # back in the ego's lane past the obstacle: the bypass's exit leads there
        reverse = node.endswith(OPPOSITE)
        half = vehicle.length / 2.0 * (1.0 if b >= a else -1.0)
        ends = (a - half, b + half) if abs(b - a) > 1.0 else ((a + b) / 2.0,)
        count = max(2, math.ceil(abs(ends[-1] - ends[0]) / 1.0) + 1)
        stretch = [
            _pose_on(m, segment, min(max(s, 0.0), m[segment].length), reverse)
            for s in np.linspace(ends[0], ends[-1], count)
        ]
        shifted = _shift_to_valid(stretch, checker, home)
        if shifted is None:
            return None
        out += [shifted[0], shifted[-1]] if len(ends) == 2 else [shifted[0]]
    return out


def _shift_to_valid(
    poses: list[Pose], checker, toward: LineString, reach: float = 2.0, step: float = 0.1
) -> list[Pose] | None:
    """``poses`` shifted sideways by the offset (up to ``reach`` [m]) nearest ``toward`` at
    which all of them are valid; None when there is none."""
    base = np.array([[p.x, p.y, p.yaw] for p in poses])
    normal = np.column_stack([-np.sin(base[:, 2]), np.cos(base[:, 2])])
    offsets = np.arange(-reach, reach + step / 2, step)
    firsts = shapely.points(base[0, :2] + offsets[:, None] * normal[0])
    for k in np.argsort(shapely.distance(toward, firsts), kind="stable"):
        moved = base.copy()
        moved[:, :2] += offsets[k] * normal
        if checker.all_valid(moved):
            return [Pose(*row) for row in moved]
    return None


def _candidate(
    area: DrivableArea,
    route: Route,
    path: PlannedPath,
    vehicle: Vehicle,
    road_users: tuple[BaseGeometry, ...],
    scoring: Scoring,
) -> Candidate:
    poses = path.poses
    prints = footprints(poses, vehicle)
    ds = steps(poses)
    ds = np.append(ds, 0.0)
    mods, on = modifications.odd_modifications(area, route, poses, prints, ds)
    obstacles = [o.polygon for o in area.overlay.obstacles] + list(road_users)
    clearance = (
        float(shapely.distance(prints, shapely.union_all(obstacles)).min())
        if obstacles
        else math.inf
    )
    users = shapely.distance(prints, shapely.union_all(road_users)) if road_users else None
    short = modifications.too_close(area.profile, on, users)
    if short:
        log.debug("route %s: %s", "→".join(route.segments), short)
        return None
    pref = _preference_cost(area, route, poses)
    length = float(ds.sum())
    terms = {
        "length": round(length, 3),
        "distance": round(area.profile.w1 * length, 3),
        "preference": round(pref, 3),
        "modifications": len(mods),
        "clearance_penalty": round(max(0.0, scoring.clearance_ref - clearance), 3),
        "direction_changes": path.direction_changes,
    }
    cost = (
        area.profile.w1 * length
        + pref
        + scoring.w_modifications * len(mods)
        + scoring.w_clearance * terms["clearance_penalty"]
        + scoring.w_direction * path.direction_changes
    )
    return Candidate(route, path, mods, terms, round(cost, 4), round(clearance, 3))


def _preference_cost(area: DrivableArea, route: Route, poses: np.ndarray) -> float:
    """Σ w2 / p(i) over the route segments the path's centre passes through, in order."""
    m, w2 = area.segment_map, area.profile.w2
    points = shapely.points(poses[:, :2])
    keys = [n if n.endswith(OPPOSITE) else node_segment(n) for n in route.nodes]
    covered = np.array([shapely.covers(m[node_segment(n)].polygon, points)
                        for n in route.nodes])  # fmt: skip
    sequence: list[str] = []
    for i in np.flatnonzero(covered.any(axis=0)):  # the first route node covering each point
        key = keys[int(np.argmax(covered[:, i]))]
        if not sequence or sequence[-1] != key:
            sequence.append(key)
    p_opposite = (
        area.profile.preference("opposite_lane") if area.profile.allows("opposite_lane") else None
    )
    total = 0.0
    for key in sequence[:-1]:
        p = (
            p_opposite
            if key.endswith(OPPOSITE) and p_opposite
            else area.preference[key.removesuffix(OPPOSITE)]
        )
        total += w2 / p
    return total


def to_json(result: CandidateSet, timings: bool = True) -> dict:
    """The candidates JSON (``"schema": 1``, docs/candidates.md); net XY in metres."""
    v = result.vehicle
    data = {
        "schema": SCHEMA,
        "seed": result.seed,
        "vehicle": {
            "length": v.length,
            "width": v.width,
            "min_turning_radius": v.min_turning_radius,
        },
        "obstacles": [
            {"polygon": [[round(x, 3), round(y, 3)] for x, y in o.polygon.exterior.coords]}
            for o in result.obstacles
        ],
        "candidates": [_candidate_json(c, result.categories) for c in result.candidates],
    }
    if timings:
        data["timing_ms"] = result.timing_ms
    return data


def _candidate_json(c: Candidate, categories: Mapping[str, str]) -> dict:
    return {
        "rank": c.rank,
        "recommended": c.recommended,
        "cost": c.cost,
        "cost_terms": c.cost_terms,
        "length_m": c.cost_terms["length"],
        "min_clearance_m": c.min_clearance if math.isfinite(c.min_clearance) else None,
        "route_segments": list(c.route.segments),
        "planner": c.path.planner,
        "odd_modifications": [
            {
                "parameter": m.parameter,
                "category": categories.get(m.parameter, ""),
                "length_m": m.length_m,
                "count": m.count,
                "duration_s": m.duration_s,
            }
            for m in c.odd_modifications
        ],
        "path": [
            [round(x, 3), round(y, 3), round(yaw, 4), int(d)] for x, y, yaw, d in c.path.poses
        ],
    }
