"""Lane-aligned bypass primitives in the route's curvilinear (Frenet) frame.

The common bypass of a standing obstacle (into the adjacent lane, the oncoming lane, a
sidewalk, a bus lane or a parking bay) is a lateral shift along the vehicle's own lane:
shift out, hold the offset past the obstacle, shift back. Here a path is a lateral offset
``d(s)`` [m, left positive] over the arc length ``s`` [m] of a smoothed reference line (the
ego's lanes from behind it to the target), so the bypass follows curved lanes. The shifts are
quintic Hermite pieces (zero lateral curvature at both ends: the steering angle is continuous
and the heading has no kink at any join); their length is the shortest whose curvature stays
within ``min(1 / R_min, a_lat / v²)`` at the manoeuvre speed ``v`` (Autoware's shift lines
bound the lateral acceleration the same way).

The reference line and the shifts are :mod:`~dcpp_sumo.dcpp.frenet`, the footprint check
:mod:`~dcpp_sumo.dcpp.footprint_check`. The layout is searched, cheapest first, against the
exact footprint (shapely): the hold offset nearest the ego's lane that clears everything in
the way (with the preferred lateral clearance where the space allows), the latest shift-out
and the earliest shift-back (the least time in the O+ area), and a straight reverse first
when the ego stands too close behind the obstacle to pull out forward. Deterministic, no
sampling; None when no layout fits (the caller falls back to RRT*).
"""

from __future__ import annotations

import functools
import itertools
import math
import time
from dataclasses import dataclass

import numpy as np
import shapely
import shapely.ops
from shapely.geometry import box
from shapely.geometry.base import BaseGeometry

from dcpp_sumo.dcpp.footprint_check import ExactChecker, LaneRule
from dcpp_sumo.dcpp.frenet import Knot, ReferenceLine, path_curvature, profile, shift_length
from dcpp_sumo.dcpp.planning import PlannedPath, PlannerSettings, Pose, Vehicle
from dcpp_sumo.network.geometry import locate, steps

BAND_SPACING = 0.25
"""Length [m] of the pieces of the band the vehicle sweeps along the reference that are
tested against the blockers."""
PATH_SPACING = 0.4
"""Spacing of the path's poses along the reference [m]; closer where an offset on the outside
of a bend would space them more than :data:`MAX_STEP` along the path."""
MAX_STEP = 0.45
"""Largest distance between two poses of a path [m] (the candidates JSON promises 0.5)."""
OFFSET_STEP = 0.1
"""Lateral resolution of the hold-offset search [m]."""
CLEAR_BATCH = 4
"""Hold offsets checked over the whole blocked stretch in one batch."""
REACH = 8.0
"""Largest lateral offset from the reference considered [m]."""
LAYOUT_STEP = 1.0
"""Resolution of the shift-out and shift-back search along the reference [m]."""
SCAN_STEPS = 3
"""The search first strides this many resolution steps at a time."""
REVERSE = (1.0, 2.0, 3.0, 4.5, 6.0, 8.0, 10.0)
"""Straight reversing distances tried when no forward pull-out fits [m]."""
SETTLED_OFFSET = 0.15
"""A path is back on the reference within this offset [m] ..."""
SETTLED_SLOPE = 0.05
"""... and this slope (≈ 3° off the lane's heading)."""
SETTLE = 2.0
"""A path that cannot reach its goal along the reference ends no sooner than this [m] after
it is back on it."""
LENGTH_GROWTH = 1.15
"""Shift lengths grow by this factor when the curvature check of a path fails."""
SHALLOWER = (1.0, 1.4, 2.0)
"""Shift lengths tried, as multiples of the shortest: a longer shift turns less and sweeps a
narrower band (a sidewalk pull-out)."""

__all__ = ["LaneRule", "ReferenceLine", "max_curvature", "plan_bypass"]
"""With the reference line and the lane rule the caller builds a bypass from."""


# --- the layout search ----------------------------------------------------------------------


@dataclass(frozen=True)
class _Scene:
    ref: ReferenceLine
    checker: ExactChecker
    vehicle: Vehicle
    curvature: float  # the bound [1/m]
    start: Pose
    s0: float
    d0: float
    slope0: float
    sg: float
    dg: float
    blocked: tuple[float, float] | None  # arc-length interval of what is in the way

    @functools.cached_property
    def room_behind(self) -> float:
        """How far [m] the vehicle can reverse straight from its start (up to the longest of
        :data:`REVERSE`)."""
        ok = self.checker.valid(_reverse(self, REVERSE[-1])[:, :3])
        return REVERSE[-1] if ok.all() else PATH_SPACING * (int(np.argmin(ok)) - 1)


def max_curvature(vehicle: Vehicle, settings: PlannerSettings) -> float:
    """The curvature bound of a bypass [1/m]: the turning radius and the lateral
    acceleration at the manoeuvre speed."""
    return min(1.0 / vehicle.min_turning_radius,
               settings.lateral_accel / settings.bypass_speed**2)  # fmt: skip


def plan_bypass(
    ref: ReferenceLine,
    allowed: BaseGeometry,
    blockers: BaseGeometry,
    start: Pose,
    goal: Pose,
    vehicle: Vehicle,
    settings: PlannerSettings | None = None,
    preferred_clearance: float = 1.0,
    lane_rules: tuple[LaneRule, ...] = (),
) -> PlannedPath | None:
    """A shift-out, hold, shift-back path from ``start`` to ``goal`` along ``ref`` inside
    ``allowed``, clear of ``blockers``; None when no layout fits.

    ``preferred_clearance`` [m]: the lateral clearance to what is passed that the hold offset
    keeps where the space allows (at least ``settings.margin``).
    """
    t0 = time.perf_counter()
    settings = settings or PlannerSettings()
    reach = REVERSE[-1] + REACH + vehicle.length
    window = box(min(start.x, goal.x) - reach, min(start.y, goal.y) - reach,
                 max(start.x, goal.x) + reach, max(start.y, goal.y) + reach)  # fmt: skip
    checker = ExactChecker(allowed, blockers, vehicle, settings.margin, settings.edge_margin,
                           window, lane_rules)  # fmt: skip
    scene = _scene(ref, checker, vehicle, max_curvature(vehicle, settings), start, goal)
    if scene is None:
        return None
    extra = max(preferred_clearance - settings.margin, 0.0)
    poses = _search(scene, extra)
    if poses is None:
        return None
    length = float(steps(poses).sum())
    return PlannedPath(poses, length, 0, (time.perf_counter() - t0) * 1000.0, "bypass")


def _scene(ref: ReferenceLine, checker: ExactChecker, vehicle: Vehicle, curvature: float,
           start: Pose, goal: Pose) -> _Scene | None:  # fmt: skip
    s0, d0, th0 = ref.project(start.x, start.y)
    sg, dg, _ = ref.project(goal.x, goal.y)
    psi = math.remainder(start.yaw - th0, 2 * math.pi)
    if sg <= s0 + 1.0 or abs(psi) > math.pi / 3 or abs(d0) > REACH or abs(dg) > REACH:
        return None  # backwards, across, or too far from the reference: not a lane bypass
    (_, _, (k0,)) = ref.frame(np.array([s0]))
    slope0 = math.tan(psi) * (1.0 - k0 * d0)
    blocked = _blocked_interval(ref, checker, vehicle, s0, sg)
    return _Scene(ref, checker, vehicle, curvature, start, s0, d0, slope0, sg, dg, blocked)


def _blocked_interval(ref: ReferenceLine, checker: ExactChecker, vehicle: Vehicle,
                      s0: float, sg: float) -> tuple[float, float] | None:  # fmt: skip
    """Arc-length interval [m] of the blockers in the band the ego sweeps along the
    reference ahead of its rear, up to the goal: the band is cut into pieces
    :data:`BAND_SPACING` long; the first and the last piece that meets a blocker give the
    ends (their overlap projected onto the reference)."""
    if checker.blockers.is_empty:
        return None
    count = max(2, math.ceil((sg - s0 + vehicle.length) / BAND_SPACING) + 1)
    s = np.linspace(s0 - vehicle.length / 2.0, sg + vehicle.length / 2.0, count)
    p, th, _ = ref.frame(s)
    side = (vehicle.width / 2.0) * np.column_stack([-np.sin(th), np.cos(th)])
    left, right = p + side, p - side
    rings = np.stack([left[:-1], left[1:], right[1:], right[:-1], left[:-1]], axis=1)
    pieces = shapely.polygons(rings)
    hit = np.flatnonzero(shapely.intersects(pieces, checker.blockers))
    if not len(hit):
        return None
    ends = []
    for i, pick in ((hit[0], np.min), (hit[-1], np.max)):
        coords = shapely.get_coordinates(pieces[i].intersection(checker.blockers))
        local = (ref.s >= s[i] - 1.0) & (ref.s <= s[i + 1] + 1.0)
        ends.append(float(pick(locate(ref.xy[local], coords, ref.s[local]))))
    return ends[0], ends[1]


def _search(scene: _Scene, extra: float) -> np.ndarray | None:
    """The cheapest valid layout's poses (N, 4)."""
    if scene.blocked is None:  # nothing in the way: back to the lane and on
        return _through(scene, None)
    for hold in _hold_offsets(scene, extra):
        found = _through(scene, hold)
        if found is not None:
            return found
    return None


def _hold_offsets(scene: _Scene, extra: float) -> list[float]:
    """Offsets [m] at which the vehicle, aligned with the reference, clears the blocked
    stretch: per side the one nearest the reference (moved out by up to ``extra`` where that
    is valid too), nearest side first.

    Every offset is tried at the stretch's ends and middle first (one batch); the survivors,
    nearest first, over the whole stretch.
    """
    lo, hi = scene.blocked
    half = scene.vehicle.length / 2.0
    stretch = np.arange(lo - half, hi + half + 1e-9, 1.0)
    offsets = np.round(np.arange(-REACH, REACH + 1e-9, OFFSET_STEP), 3)
    key = np.array([lo, (lo + hi) / 2.0, hi])
    ss, dd = np.meshgrid(key, offsets)
    poses = scene.ref.poses(ss.ravel(), dd.ravel(), np.zeros(ss.size))
    survivors = offsets[scene.checker.valid(poses).reshape(dd.shape).all(axis=1)]

    def clear(ds: list[float]) -> list[bool]:
        """Per offset: valid over the whole stretch (all offsets in one batch)."""
        if not ds:
            return []
        ss, dd = np.meshgrid(stretch, ds)
        at = scene.ref.poses(ss.ravel(), dd.ravel(), np.zeros(ss.size))
        return scene.checker.valid(at).reshape(dd.shape).all(axis=1).tolist()

    sides = []
    for side in (1.0, -1.0):
        mine = sorted((d for d in survivors if d * side >= 0.0), key=abs)
        nearest = None
        for i in range(0, len(mine), CLEAR_BATCH):  # nearest first, a few at a time
            batch = mine[i : i + CLEAR_BATCH]
            nearest = next((d for d, ok in zip(batch, clear(batch), strict=True) if ok), None)
            if nearest is not None:
                break
        if nearest is None:
            continue
        further, outward = set(mine), []  # moved out while every offset on the way is clear
        while len(outward) * OFFSET_STEP < extra - 1e-9:
            step = round(nearest + side * OFFSET_STEP * (len(outward) + 1), 3)
            if step not in further:
                break
            outward.append(step)
        out = nearest
        for step, ok in zip(outward, clear(outward), strict=True):
            if not ok:
                break
            out = step
        sides.append((abs(nearest), [out, nearest] if out != nearest else [nearest]))
    return [float(d) for _, pair in sorted(sides, key=lambda item: item[0]) for d in pair]


def _through(scene: _Scene, hold: float | None) -> np.ndarray | None:
    """Poses of a path holding offset ``hold`` [m] over the blocked stretch (None: nothing
    is in the way). The shifts are designed for the curvature bound of the manoeuvre speed
    (``scene.curvature``) on top of the lane's own; where a lane bends, their lengths grow until
    the path's curvature stays within the turning radius (the speed profile slows for the
    rest)."""
    growth = 1.0
    for _ in range(4):
        poses = _layout(scene, hold, growth)
        if poses is None:
            return None
        forward = poses[poses[:, 3] > 0]
        turning = 1.0 / scene.vehicle.min_turning_radius
        if len(forward) < 2 or path_curvature(forward[:, :3]).max() <= turning * 1.02:
            return poses
        growth *= LENGTH_GROWTH
    return None


def _layout(scene: _Scene, hold: float | None, growth: float) -> np.ndarray | None:
    """The latest valid shift-out (after a reverse if needed) and the earliest valid
    shift-back for offset ``hold``, each as short as the curvature bound allows or, where that
    one does not fit, longer (shallower)."""
    ref = scene.ref
    near = (ref.s >= scene.s0 - REVERSE[-1]) & (ref.s <= scene.sg)
    bound = scene.curvature - float(np.abs(ref.curvature[near]).max(initial=0.0))
    bound = max(bound, 0.25 * scene.curvature)  # a bend sharper than that: the check decides
    if hold is None:  # only settle back onto the reference
        length = shift_length(scene.dg - scene.d0, bound) * growth
        knots = [Knot(scene.s0, scene.d0, scene.slope0), Knot(scene.s0 + length, scene.dg)]
        end = _settled_end(scene, knots, scene.s0)
        return None if end is None else _joined(scene, np.empty((0, 4)), knots, end)
    lo, hi = scene.blocked
    half = scene.vehicle.length / 2.0
    out_len = shift_length(hold - scene.d0, bound) * growth
    back_len = shift_length(hold - scene.dg, bound) * growth
    prefix = None
    for back, f in itertools.product((False, True), SHALLOWER):  # every forward try first
        prefix = _pull_out(scene, hold, out_len * f, lo - half, hi + half, back)
        if prefix is not None:
            break
    if prefix is None:
        return None
    reverse, knots = prefix
    for f in SHALLOWER:
        length = back_len * f

        def back_at(s2: float, length=length) -> tuple[list[Knot], float] | None:
            tail = [Knot(s2, hold), Knot(s2 + length, scene.dg)]
            end = _settled_end(scene, tail, s2, past=hi + half)
            return None if end is None else (tail, end)

        earliest = max(hi + half - 0.7 * length, knots[-1].s)
        found = _nearest(back_at, earliest, scene.sg - length)
        if found is not None:
            return _joined(scene, reverse, [*knots, *found[0]], found[1])
    return None


def _settled_end(scene: _Scene, knots: list[Knot], s_from: float,
                 past: float = -math.inf) -> float | None:  # fmt: skip
    """Where a path along ``knots`` from ``s_from`` ends [m]: at the goal when it is valid
    all the way, else at its last valid pose once it is back on the reference (within
    :data:`SETTLED_OFFSET` and :data:`SETTLED_SLOPE`) and its centre beyond ``past`` [m] plus
    :data:`SETTLE` — from there on it drives its own lanes, which SUMO
    takes over (a footprint may sweep past a lane's edge in a junction, and a lane may bend
    more sharply than a bypass may, as SUMO's cars drive them); None when it is invalid
    before that."""
    poses = _forward(scene, s_from, knots, scene.sg)
    s = np.linspace(s_from, scene.sg, len(poses))
    d, slope = profile(knots, s)
    settled = (np.abs(d - knots[-1].d) <= SETTLED_OFFSET) & (np.abs(slope) <= SETTLED_SLOPE)
    settled &= s >= knots[-2].s if len(knots) > 1 else True
    until = int(np.argmax(settled)) if settled.any() else len(poses)
    if not scene.checker.all_valid(poses[:until, :3]):
        return None  # invalid before it is back on its lanes (most layouts tried)
    ok = np.ones(len(poses), dtype=bool)  # and where the lane bends more than a bypass may:
    turning = 1.0 / scene.vehicle.min_turning_radius
    ok[1:][settled[1:]] = path_curvature(poses[:, :3])[settled[1:]] <= turning
    ok[until:] &= scene.checker.valid(poses[until:, :3])
    if ok.all():
        return scene.sg
    first = int(np.argmin(ok))
    if first == 0 or not settled[first - 1]:
        return None
    end = s[first - 1]
    return end if end >= past + SETTLE else None


def _nearest(attempt, tight: float, roomy: float, step: float = LAYOUT_STEP):
    """The result of ``attempt(x)`` for the ``x`` nearest ``tight`` (to within ``step``) on the
    way to ``roomy`` whose attempt succeeds; None when none does. Scanned in steps of
    ``SCAN_STEPS × step`` from ``tight``, then bisected back towards the last failure (room
    can run out at both ends: the obstacle at one, the corridor's end at the other)."""
    stride = SCAN_STEPS * step * (1.0 if roomy >= tight else -1.0)
    failed, x = None, tight
    while (roomy - x) * stride >= -1e-9:
        found = attempt(x)
        if found is not None:
            break
        failed, x = x, x + stride
    else:
        if failed == roomy or (found := attempt(roomy)) is None:
            return None
        x = roomy
    while failed is not None and abs(x - failed) > step:
        mid = (x + failed) / 2.0
        if (better := attempt(mid)) is None:
            failed = mid
        else:
            x, found = mid, better
    return found


def _pull_out(scene: _Scene, hold: float, length: float, hold_from: float, hold_to: float,
              reverse: bool) -> tuple[np.ndarray, list[Knot]] | None:  # fmt: skip
    """The latest forward shift-out that is valid through the blocked stretch, or with
    ``reverse`` the shortest straight reverse after which one is: (reverse poses, knots up
    to the hold)."""
    if reverse:
        return _reverse_out(scene, hold, length, hold_to)
    here, aligned = scene.s0, abs(scene.slope0) < 0.02

    def out_at(s1: float) -> list[Knot] | None:
        knots = [Knot(here, scene.d0, scene.slope0)]
        if s1 > here:
            knots.append(Knot(s1, scene.d0))
        knots.append(Knot(s1 + length, hold))
        poses = _forward(scene, here, knots, max(hold_to, knots[-1].s))
        return knots if scene.checker.all_valid(poses[:, :3]) else None

    latest = hold_from - 0.3 * length
    found = _nearest(out_at, latest, here) if aligned and latest > here else out_at(here)
    return None if found is None else (np.empty((0, 4)), found)


def _reverse_out(scene: _Scene, hold: float, length: float,
                 hold_to: float) -> tuple[np.ndarray, list[Knot]] | None:  # fmt: skip
    """The shortest straight reverse (as far as the space behind is free) after which a
    shift-out starting at once is valid through the blocked stretch."""
    free = [d for d in REVERSE if d <= scene.room_behind + 1e-9]
    if not free:
        return None

    def out_after(distance: float) -> tuple[np.ndarray, list[Knot]] | None:
        back = _reverse(scene, distance)
        x, y, _, _ = back[-1]
        s, d, th = scene.ref.project(x, y)
        (_, _, (k,)) = scene.ref.frame(np.array([s]))
        slope = math.tan(math.remainder(scene.start.yaw - th, 2 * math.pi)) * (1.0 - k * d)
        knots = [Knot(s, d, slope), Knot(s + length, hold)]
        poses = _forward(scene, s, knots, max(hold_to, s + length))
        return (back, knots) if scene.checker.all_valid(poses[:, :3]) else None

    tried: set[int] = set()
    for i in [*range(0, len(free), 2), len(free) - 1]:  # every other distance, then the one
        if i in tried:  # before the first that works
            continue
        tried.add(i)
        if (found := out_after(free[i])) is not None:
            before = i - 1 if i > 0 and i - 1 not in tried else None
            shorter = out_after(free[before]) if before is not None else None
            return shorter or found
    return None


def _reverse(scene: _Scene, distance: float) -> np.ndarray:
    """Straight reversing poses from the start pose, ``distance`` [m] back (direction -1)."""
    st = scene.start
    t = np.linspace(0.0, distance, max(2, math.ceil(distance / PATH_SPACING) + 1))
    x, y = st.x - t * math.cos(st.yaw), st.y - t * math.sin(st.yaw)
    return np.column_stack([x, y, np.full(len(t), st.yaw), -np.ones(len(t))])


def _forward(scene: _Scene, s_from: float, knots: list[Knot], s_to: float,
             spacing: float = PATH_SPACING) -> np.ndarray:  # fmt: skip
    """Forward poses (N, 4) along the reference from ``s_from`` to ``s_to`` [m]."""
    n = max(2, math.ceil((s_to - s_from) / spacing) + 1)
    s = np.linspace(s_from, s_to, n)
    d, slope = profile(knots, s)
    return np.column_stack([scene.ref.poses(s, d, slope), np.ones(n)])


def _joined(scene: _Scene, reverse: np.ndarray, knots: list[Knot],
            end: float) -> np.ndarray | None:  # fmt: skip
    """The whole path: reverse poses, then forward to ``end`` [m]; None when invalid."""
    forward = _forward(scene, knots[0].s, knots, end)
    step = float(steps(forward).max(initial=0.0))
    if step > MAX_STEP:
        forward = _forward(scene, knots[0].s, knots, end, PATH_SPACING * MAX_STEP / step)
    if len(reverse):
        forward[0, :3] = reverse[-1, :3]  # the cusp: one pose, the reversed one
        poses = np.vstack([reverse[:-1], forward])
    else:
        forward[0, :3] = (scene.start.x, scene.start.y, scene.start.yaw)
        poses = forward
    return poses if scene.checker.all_valid(poses[:, :3]) else None
