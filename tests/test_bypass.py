"""Lane-aligned bypass primitives: paths checked with shapely, independently of the planner."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely import affinity
from shapely.geometry import LineString, Point, Polygon, box

from dcpp_sumo.dcpp import bypass, frenet
from dcpp_sumo.dcpp.planning import PlannerSettings, Pose, Vehicle

VEHICLE = Vehicle()
SETTINGS = PlannerSettings()
LANE = 3.2


def rectangle(x: float, y: float, yaw: float) -> Polygon:
    """The footprint, built here with shapely.affinity (not with the library's helper)."""
    rect = box(-VEHICLE.length / 2, -VEHICLE.width / 2, VEHICLE.length / 2, VEHICLE.width / 2)
    return affinity.translate(affinity.rotate(rect, yaw, origin=(0, 0), use_radians=True), x, y)


def heading_rate(poses: np.ndarray, over: float = 0.4) -> float:
    """Largest heading change per metre over >= ``over`` m of driving in one direction."""
    worst = 0.0
    for i in range(len(poses)):
        s = 0.0
        for j in range(i + 1, len(poses)):
            if poses[j, 3] != poses[i, 3]:
                break
            s += math.hypot(*(poses[j, :2] - poses[j - 1, :2]))
            if s >= over:
                turn = abs(math.remainder(poses[j, 2] - poses[i, 2], 2 * math.pi))
                worst = max(worst, turn / s)
                break
    return worst


def street(length: float = 120.0):
    """A straight two-lane street along +x: own lane centred on y = 0, oncoming lane above."""
    centre = np.array([[0.0, 0.0], [length, 0.0]])
    own = box(0, -LANE / 2, length, LANE / 2)
    oncoming = box(0, LANE / 2, length, 1.5 * LANE)
    return centre, own, oncoming


def check(path, allowed, obstacle, start: Pose, goal: Pose) -> None:
    poses = path.poses
    prints = [rectangle(x, y, yaw) for x, y, yaw, _ in poses]
    assert min(p.distance(obstacle) for p in prints) >= SETTINGS.margin - 1e-6
    assert all(allowed.buffer(0.01).covers(p) for p in prints)
    assert np.allclose(poses[0, :3], [start.x, start.y, start.yaw], atol=1e-6)
    assert math.hypot(poses[-1, 0] - goal.x, poses[-1, 1] - goal.y) < 0.05
    assert heading_rate(poses) <= 1.0 / VEHICLE.min_turning_radius + 1e-6
    steps = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)
    assert steps.max() <= 0.5


def test_oncoming_lane_bypass_on_a_straight_street():
    centre, own, oncoming = street()
    obstacle = box(55, -1.0, 60, 1.0)
    start, goal = Pose(40.0, 0.0, 0.0), Pose(90.0, 0.0, 0.0)
    ref = bypass.ReferenceLine.from_polyline(centre)
    allowed = own.union(oncoming)
    path = bypass.plan_bypass(ref, allowed, obstacle, start, goal, VEHICLE, SETTINGS)
    assert path is not None and path.direction_changes == 0
    check(path, allowed, obstacle, start, goal)
    lateral = path.poses[:, 1]
    assert lateral.max() > 1.0 + VEHICLE.width / 2 + SETTINGS.margin  # it goes round
    # the least shift that clears the obstacle with the preferred 1 m where the lane allows
    assert lateral.max() <= 1.0 + 1.0 + VEHICLE.width / 2 + 0.11
    beside = path.poses[(path.poses[:, 0] > 40.0) & (path.poses[:, 0] < 90.0)]
    in_oncoming = sum(
        math.hypot(*(b[:2] - a[:2]))
        for a, b in itertools.pairwise(beside)
        if oncoming.contains(Point(a[:2]))
    )
    assert in_oncoming <= 5.0 + 30.0


def test_the_bypass_follows_a_curved_lane():
    radius, centre_xy = 40.0, np.array([0.0, 40.0])
    angles = np.linspace(-math.pi / 2, 0.3, 200)
    centre = centre_xy + radius * np.column_stack([np.cos(angles), np.sin(angles)])
    line = LineString(centre)
    own = line.buffer(LANE / 2, cap_style="flat")
    inner = line.offset_curve(LANE).buffer(LANE / 2, cap_style="flat")  # the oncoming lane
    allowed = own.union(inner)
    at = line.interpolate(30.0)
    tangent = line.interpolate(30.5)
    yaw = math.atan2(tangent.y - at.y, tangent.x - at.x)
    obstacle = affinity.rotate(box(-2.5, -1.0, 2.5, 1.0), yaw, origin=(0, 0), use_radians=True)
    obstacle = affinity.translate(obstacle, at.x, at.y)
    start = _pose_on(line, 15.0)
    goal = _pose_on(line, 60.0)
    ref = bypass.ReferenceLine.from_polyline(centre)
    path = bypass.plan_bypass(ref, allowed, obstacle, start, goal, VEHICLE, SETTINGS)
    assert path is not None
    check(path, allowed, obstacle, start, goal)


def _pose_on(line: LineString, s: float) -> Pose:
    a, b = line.interpolate(s - 0.25), line.interpolate(s + 0.25)
    p = line.interpolate(s)
    return Pose(p.x, p.y, math.atan2(b.y - a.y, b.x - a.x))


def test_standing_close_behind_it_reverses_first():
    centre, own, oncoming = street()
    start = Pose(55 - 2.5 - VEHICLE.length / 2, 0.0, 0.0)  # SUMO's 2.5 m standing gap
    goal = Pose(90.0, 0.0, 0.0)
    ref = bypass.ReferenceLine.from_polyline(centre)
    allowed = own.union(oncoming)
    # SUMO's lane-based collision check: 2 m kept free in front of and behind the obstacle
    blockers = box(53, -1.0, 62, 1.0)
    path = bypass.plan_bypass(ref, allowed, blockers, start, goal, VEHICLE, SETTINGS)
    assert path is not None
    assert path.direction_changes == 1 and path.poses[1, 3] == -1
    check(path, allowed, blockers, start, goal)
    reversed_by = start.x - path.poses[:, 0].min()
    assert 0.0 < reversed_by <= max(bypass.REVERSE) + 1e-6


def test_no_room_is_none():
    centre, own, _ = street()
    obstacle = box(55, -1.0, 60, 1.0)
    ref = bypass.ReferenceLine.from_polyline(centre)
    path = bypass.plan_bypass(ref, own, obstacle, Pose(40, 0, 0), Pose(90, 0, 0), VEHICLE, SETTINGS)
    assert path is None


def test_a_narrow_sidewalk_fits_when_its_width_does():
    """2 m sidewalk beside a 3.2 m lane, 2 m obstacle in the lane's middle: 2.6 m of free
    width for a 1.9 m car (0.3 m margin to the obstacle, 0.1 m to the kerb)."""
    centre, own, _ = street()
    sidewalk = box(0, -LANE / 2 - 2.0, 120, -LANE / 2)
    obstacle = box(55, -1.0, 60, 1.0)
    ref = bypass.ReferenceLine.from_polyline(centre)
    allowed = own.union(sidewalk)
    start, goal = Pose(40, 0, 0), Pose(95, 0, 0)
    path = bypass.plan_bypass(ref, allowed, obstacle, start, goal, VEHICLE, SETTINGS)
    assert path is not None
    check(path, allowed, obstacle, start, goal)
    assert path.poses[:, 1].min() < -(1.0 + VEHICLE.width / 2)


def test_from_the_oncoming_lane_at_an_angle_back_to_the_lane():
    """A manoeuvre interrupted beside the obstacle: re-planned from where the ego stands."""
    centre, own, oncoming = street()
    obstacle = box(55, -1.0, 60, 1.0)
    start = Pose(57.0, 3.0, 0.15)
    goal = Pose(95.0, 0.0, 0.0)
    ref = bypass.ReferenceLine.from_polyline(centre)
    allowed = own.union(oncoming)
    path = bypass.plan_bypass(ref, allowed, obstacle, start, goal, VEHICLE, SETTINGS)
    assert path is not None
    check(path, allowed, obstacle, start, goal)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(0.5, 20.0), st.floats(-4.0, 4.0), st.floats(-0.5, 0.5)),
        min_size=2,
        max_size=5,
    )
)
def test_the_lateral_profile_is_smooth_and_meets_its_knots(raw):
    s, knots = 0.0, []
    for gap, d, slope in raw:
        s += gap
        knots.append(frenet.Knot(s, d, slope))
    grid = np.linspace(knots[0].s, knots[-1].s, 4000)
    d, slope = frenet.profile(knots, grid)
    for k in knots:
        i = int(np.argmin(np.abs(grid - k.s)))
        assert abs(d[i] - k.d) < 0.05 + abs(k.slope) * abs(grid[i] - k.s) * 2
    step = np.diff(grid)[0]
    jumps = np.abs(np.diff(d)) / step
    assert jumps.max() <= np.abs(slope).max() + 1.0  # no step in the offset
    # the slope the profile reports is the derivative of its offset (away from the knots,
    # where the curvature jumps and a central difference is off by about step × the jump)
    away = np.ones(len(grid), dtype=bool)
    away[:5] = away[-5:] = False
    for k in knots:
        away &= np.abs(grid - k.s) > 3 * step
    assert np.allclose(np.gradient(d, grid)[away], slope[away], atol=0.05, rtol=0.01)


@settings(max_examples=40, deadline=None)
@given(st.floats(5.0, 70.0), st.floats(-3.0, 3.0))
def test_project_inverts_poses(s, d):
    angles = np.linspace(0.0, 1.2, 80)
    centre = 60.0 * np.column_stack([np.sin(angles), 1.0 - np.cos(angles)])
    ref = bypass.ReferenceLine.from_polyline(centre)
    s_ref = s + frenet.EXTENSION
    ((x, y, _),) = ref.poses(np.array([s_ref]), np.array([d]), np.zeros(1))
    s2, d2, _ = ref.project(x, y)
    assert s2 == pytest.approx(s_ref, abs=0.02)
    assert d2 == pytest.approx(d, abs=0.02)


def test_sumo_sees_no_overlap_on_the_obstacle_lane():
    """SUMO puts a vehicle on the lane of its front centre and measures gaps along it: the
    bypass never has its front on the obstacle's lane while its body is beside the obstacle."""
    centre, own, oncoming = street()
    obstacle = box(55, -1.0, 60, 1.0)
    rule = bypass.LaneRule(own, LineString(centre), 55.0, 60.0)
    ref = bypass.ReferenceLine.from_polyline(centre)
    allowed = own.union(oncoming)
    start, goal = Pose(40.0, 0.0, 0.0), Pose(90.0, 0.0, 0.0)
    free = bypass.plan_bypass(ref, allowed, obstacle, start, goal, VEHICLE, SETTINGS)
    ruled = bypass.plan_bypass(
        ref, allowed, obstacle, start, goal, VEHICLE, SETTINGS, lane_rules=(rule,)
    )
    assert free is not None and ruled is not None

    def overlaps(path) -> int:
        n = 0
        for x, y, yaw, _ in path.poses:
            fx, fy = x + VEHICLE.length / 2 * math.cos(yaw), y + VEHICLE.length / 2 * math.sin(yaw)
            if own.contains(Point(fx, fy)) and fx > 55.0 and fx - VEHICLE.length < 60.0:
                n += 1
        return n

    assert overlaps(free) > 0  # without the rule the return starts beside the obstacle
    assert overlaps(ruled) == 0
    check(ruled, allowed, obstacle, start, goal)
