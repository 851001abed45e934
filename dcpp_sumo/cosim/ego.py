"""The automated ego in SUMO: the vehicle side of Algorithm 1 (a :class:`VehiclePort`).

It perceives the obstacle and the road users around from libsumo, plans with
FindPathCandidates (from wherever it is: behind the obstacle, half-way through a bypass, in the
oncoming lane at an angle), validates the operator's choice against the state at that moment,
and executes the path by ``moveToXY`` at a speed profile within its vehicle type's
acceleration and deceleration, reporting the speed it drives to SUMO (``setSpeed``), so that
the drivers around see it. Gap checks look as far ahead as it needs to stop; before it enters
an oncoming lane it accepts a gap only when every vehicle that can reach the stretch (along
the lane, or turning into it at a junction) arrives there after it has left; once in the
lane, oncoming drivers that would meet it are held upstream until it has left. Afterwards it
hands itself back to SUMO at the speed the lane allows, on the rest of its route or the best
continuation it finds (:meth:`AutomatedEgo.resume` never raises).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry import Point, Polygon

from dcpp_sumo.cosim import gap
from dcpp_sumo.cosim.assistance import Drive, Handback, Request, Situation
from dcpp_sumo.cosim.controller import PathTracker, speed_profile
from dcpp_sumo.cosim.gap import (
    COMING_SPEED,
    HOLD_STAND_OFF,
    ONCOMING_ANGLE,
    ONCOMING_RANGE,
    ONCOMING_SLACK,
    OTHERS_DECEL,
    REACTION_TIME,
    OncomingStretch,
)
from dcpp_sumo.cosim.session import EGO_ID, SimulationError, SumoSession, VehicleState
from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.drivable import Obstacle, update_map
from dcpp_sumo.dcpp.odd import OddProfile
from dcpp_sumo.errors import InputError, NoCandidates
from dcpp_sumo.network.geometry import cumulative_length, locate
from dcpp_sumo.network.segments import Segment, SegmentMap

if TYPE_CHECKING:  # imported where used: planning (scipy), routing (networkx), candidates
    from dcpp_sumo.dcpp import routing
    from dcpp_sumo.dcpp.candidates import Candidate, CandidateSet
    from dcpp_sumo.dcpp.planning import PlannerSettings, Pose, Vehicle

log = logging.getLogger(__name__)

PERCEPTION_RADIUS = 80.0
"""Road users within this distance [m] enter the occupancy grid."""
LOOKAHEAD = 8.0
"""Path length [m] beyond the distance the ego needs to stop that must be free of road users."""
SEARCH_MARGIN = 20.0
"""The gap check looks for road users this much farther [m] from the ego than the path it
checks reaches (a road user's centre may lie beyond that while its footprint reaches it)."""
START_DRIFT = 1.0
"""[m] A manoeuvre whose vehicle SUMO has moved this far from the path's start before it began
is moot (the obstacle left and SUMO drove it on)."""
KEEP_LANE_RADIUS = 15.0
"""Drivers whose front is this close [m] to the ego's change no lane while it is under remote
control."""
FOLLOW_GAP = 2.5
"""Drivers behind are held this far [m] behind where the ego stood before its manoeuvre."""
FOLLOW_RANGE = 100.0
"""Drivers behind are looked for this far [m] upstream of where the ego stood."""
BLOCKING_GAP = 20.0
"""An obstacle (or a standing vehicle queued behind one) this close [m] ahead blocks the ego."""
QUEUE_DEPTH = 2
"""Standing vehicles between the ego and the obstacle it still counts as blocked by."""
USER_MARGIN = 0.2
"""Gap-check margin around road users [m]: below the planner's, so a path planned around a
standing vehicle does not stop for it."""
PERSON_MARGIN = 1.0
"""The ego keeps this far [m] from persons on its path (it waits for them to pass)."""
HALTING_SPEED = 0.1
"""A vehicle at this speed [m/s] or slower has stopped (SUMO's halting threshold): the ego and
the queue ahead of it, when it asks whether it is stopped behind an obstacle."""
STANDING_SPEED = 1.0
"""Road users slower than this [m/s] are obstacles in the planning grid (the moving ones are
left to the gap checks of the execution)."""
STANDING_STILL = 0.2
"""Below this speed [m/s] the ego stands under remote control (the deadlock detection counts
from then); a path ending at a speed above it is handed back to SUMO moving."""
MANOEUVRE_MAX_SPEED = 8.3
"""An assisted manoeuvre never goes faster than this [m/s] (30 km/h) until the ego is back
on its lane past the obstacle; from there the lane's speed (capped by the ego's) applies."""
ROUTE_REACH = 4.0
"""A lane of the route within this distance [m] of the ego, heading its way, is where it
plans from and where it is handed back."""
ALONG_ANGLE = math.radians(60.0)
"""The ego heads along a lane when their directions differ by less than this."""

AV_CLASS = "custom1"
"""SUMO vehicle class of the automated ego: a passenger car's permissions on the lanes of its
nominal ODD, none elsewhere (so SUMO never drives it onto a parking, bus or shoulder lane that
passenger cars may use)."""


def footprints(poses: np.ndarray, vehicle: Vehicle) -> np.ndarray:
    """:func:`dcpp_sumo.dcpp.planning.footprints`, imported at the first call: a run that never
    plans (strategies baseline, human, wait) does not load the planner (scipy, PIL)."""
    from dcpp_sumo.dcpp.planning import footprints as planned_footprints

    return planned_footprints(poses, vehicle)


def open_nominal_lanes(session: SumoSession, segment_map: SegmentMap, profile: OddProfile) -> int:
    """Open the nominal ODD's lanes (and lanes too short to be segments, e.g. tiny internal
    lanes) to :data:`AV_CLASS` as to the profile's class, and close all others."""
    classes = odd.classify(segment_map, profile)
    lanes = [lane for lane, cls in classes.items() if cls == odd.NOMINAL_CLASS]
    return session.restrict_class(AV_CLASS, profile.vehicle_class,
                                  [*lanes, *segment_map.skipped])  # fmt: skip


def heading_at(seg: Segment, pos: float) -> float:
    """Direction [rad] of the segment's centre line at ``pos`` [m along it]."""
    line = seg.centerline
    d = min(max(pos * (line.length / seg.length if seg.length > 0 else 1.0), 0.0), line.length)
    a, b = line.interpolate(max(d - 0.5, 0.0)), line.interpolate(min(d + 0.5, line.length))
    return math.atan2(b.y - a.y, b.x - a.x)


def turn(a: float, b: float) -> float:
    """|b − a| wrapped to [0, π] [rad]."""
    return abs(math.remainder(b - a, 2.0 * math.pi))


@dataclass
class AutomatedEgo:
    """The ego's vehicle side of the assistance loop, backed by a live SUMO session.

    ``accel``, ``decel`` [m/s²] and ``max_speed`` [m/s] are its vehicle type's: the speed
    profile and the tracker keep within them. ``vehicle`` (the planner's footprint and turning
    radius) may be None where the ego is never planned for nor driven (the loop's observe and
    reroute modes).
    """

    session: SumoSession
    segment_map: SegmentMap
    profile: OddProfile
    vehicle: Vehicle | None
    obstacle_ids: Sequence[str]
    route: Sequence[str] = ()
    step_length: float = 0.1  # [s]
    accel: float = 2.6
    decel: float = 4.5
    max_speed: float = 13.9
    seed: int = 1
    vid: str = EGO_ID  # its SUMO vehicle id
    known_classes: dict[str, str] | None = field(default=None, repr=False)
    """The profile's classification of the map when the caller has it (else computed)."""
    tracker: PathTracker | None = None
    chosen: Candidate | None = None
    oncoming: dict[str, OncomingStretch] = field(default_factory=dict)
    moved: bool = False  # under remote control away from where it stood
    driving: bool = False  # the tracker drives it (False: standing, MRM or deadlock)
    entered_oncoming: bool = False
    in_the_way: tuple[str, ...] = ()
    gap_wait: bool = False  # only the gap acceptance before an oncoming lane holds it
    held: dict[str, float] = field(default_factory=dict)  # drivers held → their speed cap
    kept_in_lane: dict[str, int] = field(default_factory=dict)  # drivers → their lane-change mode
    profiles: list = field(default_factory=list)  # (poses, speed profile) of every path driven
    _pose: tuple[float, float, float] | None = None  # where it stands under remote control
    _remapped: bool = False
    _origin: routing.Location | None = None  # where it stood before the manoeuvre (its front)
    _behind: dict[str, float] = field(default_factory=dict)  # lanes leading to the origin
    _against: bool = False  # its front is on a lane against its heading (an oncoming one)
    _speed_mode: int | None = None  # SUMO's speed mode before the ego was taken over
    _under: tuple[tuple, dict[str, float]] | None = None  # pose → lanes its body covers

    # --- perception ----------------------------------------------------------------------

    def state(self) -> VehicleState:
        return self.session.state(self.vid)

    def restrict_to_nominal(self) -> None:
        """No overtaking through the oncoming lane on its own (call when the ego departs).

        The lanes it may use follow from its vehicle class (:data:`AV_CLASS`, open only on the
        nominal lanes: see :func:`open_nominal_lanes`); passing on a dashed line is nominal and
        left to SUMO.
        """
        self.session.set_lane_change_param(self.vid, "lcOpposite", 0)

    def stopped_behind_obstacle(self) -> bool:
        """Stopped, and the vehicles directly ahead are one of the obstacles or a standing
        queue of at most QUEUE_DEPTH vehicles in front of one (SUMO's leader chain)."""
        if not self.session.present(self.vid) or self.state().speed > HALTING_SPEED:
            return False
        obstacles, vid = set(self.obstacle_ids), self.vid
        for _ in range(QUEUE_DEPTH + 1):
            leader = self.session.leader(vid, BLOCKING_GAP)
            if leader is None:
                return False
            if leader in obstacles:
                return True
            if self.session.state(leader).speed > HALTING_SPEED:
                return False
            vid = leader
        return False

    def obstacles_gone(self) -> bool:
        """Every obstacle has left the network (its stop ended)."""
        return not self._obstacles()

    def reroute(self) -> bool:
        """Reroute within the nominal ODD around the edges of the obstacles ahead.

        SUMO's router avoids the blocked edges (their travel time set very high for the ego);
        True when the new route no longer uses them. From the blocked edge itself there is
        no nominal way out (turning is not nominal): False.
        """
        ego = self.state()
        blocked = {o.lane.rsplit("_", 1)[0] for o in self._obstacles()}
        route = self.session.reroute_avoiding(self.vid, blocked)
        current = self.segment_map[ego.lane].edge if ego.lane in self.segment_map.segments else ""
        ahead = route[route.index(current) + 1 :] if current in route else route
        if current in blocked or blocked & set(ahead):
            return False
        self.route = tuple(route)
        return True

    def _obstacles(self) -> list[VehicleState]:
        return [self.session.state(o) for o in self.obstacle_ids if self.session.present(o)]

    def _road_users(self, ego: VehicleState, moving: bool = False) -> list[Polygon]:
        """Footprints of the vehicles and persons around.

        For planning only the standing ones (``moving=False``): the moving ones will be
        elsewhere when the ego gets there; the gap checks of the execution handle them.
        """
        skip = {self.vid, *self.obstacle_ids}
        around = self.session.neighbours((ego.x, ego.y), PERCEPTION_RADIUS, skip)
        users = [v.footprint() for v in around if moving or v.speed < STANDING_SPEED]
        return users + self.session.persons((ego.x, ego.y), PERCEPTION_RADIUS)

    @property
    def classes(self) -> dict[str, str]:
        """Segment → ``nominal`` | ``extended`` | ``outside`` under the profile (cached)."""
        if self.known_classes is None:
            self.known_classes = odd.classify(self.segment_map, self.profile)
        return self.known_classes

    def _on_route(self, lane: str, depth: int = 3) -> bool:
        """``lane`` is on an edge of the route, or a junction lane leading onto one."""
        seg = self.segment_map.segments.get(lane)
        if seg is None:
            return False
        if seg.edge in self.route:
            return True
        if depth == 0 or not (seg.edge or "").startswith(":"):
            return False
        return any(self._on_route(s, depth - 1) for s in self.segment_map.successors.get(lane, ()))

    def _route_lane(self, ego: VehicleState) -> routing.Location | None:
        """Where on its route the ego is: the route's lane nearest its front within
        ROUTE_REACH heading its way, and the front's position along it (None: none near)."""
        from dcpp_sumo.dcpp import routing

        front = Point(ego.x, ego.y)
        seg = self.segment_map.segments.get(ego.lane)
        if seg is not None and self._on_route(ego.lane) and self._along(seg, ego.pos, ego.yaw):
            return routing.Location(ego.lane, ego.pos)
        best = None
        for seg in self.segment_map.query(front.buffer(ROUTE_REACH)):
            if seg.kind != "lane" or not self._on_route(seg.id):
                continue
            line = seg.centerline
            scale = seg.length / line.length if line.length > 0 else 1.0
            pos = line.project(front) * scale
            gap = line.distance(front)
            if self._along(seg, pos, ego.yaw) and (best is None or gap < best[0]):
                best = (gap, routing.Location(seg.id, pos))
        return best[1] if best else None

    @staticmethod
    def _along(seg: Segment, pos: float, yaw: float) -> bool:
        return turn(heading_at(seg, pos), yaw) < ALONG_ANGLE

    # --- planning --------------------------------------------------------------------------

    def find_candidates(self, request: Request | None = None) -> CandidateSet:
        """FindPathCandidates from the live state (obstacles and road users from libsumo) and
        the ego's real pose, to ``request.target`` × the profile's target distance past the
        first obstacle ahead on its route, with ``request.k`` × the profile's routes and
        ``request.budget`` × the planner's iterations; after reversing ``request.reverse`` m
        first where there is room behind (the candidates' paths then begin with it)."""
        from dcpp_sumo.dcpp import candidates, routing

        request = request or Request()
        ego = self.state()
        standing = self._obstacles()
        obstacles = [Obstacle(o.footprint(), "stopped_vehicle", o.id) for o in standing]
        start, pose = self._plan_start(ego, obstacles)
        users = self._road_users(ego)
        back = self._reverse_start(ego, start, request.reverse, users) if request.reverse else None
        if back is not None:
            prefix, start, pose = back
        distance = self.profile.target_distance * request.target
        lanes = routing.straight_ahead(
            self.segment_map, start.segment, start.pos + PERCEPTION_RADIUS + distance, self.route
        )
        lane, front = self._first_ahead(start, lanes, standing)
        try:
            target = routing.target_past(self.segment_map, lanes, lane, front, distance)
            found = candidates.find_path_candidates(
                self.segment_map, obstacles, self.profile, start, target, vehicle=self.vehicle,
                road_users=users, settings=_settings(request.budget),
                k=self.profile.k * request.k, seed=self.seed, start_pose=pose,
            )  # fmt: skip
        except InputError as exc:  # the start or target is not in the drivable area
            raise NoCandidates(f"Zero candidates found: {exc}") from exc
        return found if back is None else _prefixed(found, prefix)

    def _plan_start(self, ego: VehicleState, obstacles) -> tuple[routing.Location, Pose]:
        """The start of a plan: the ego's real pose, and its place on its route (the front's
        position on the route's lane beside it; inside a stretch the obstacles block, its
        start, so that the routes lead around them)."""
        from dcpp_sumo.dcpp import routing
        from dcpp_sumo.dcpp.planning import Pose

        pose = Pose(*ego.centre, ego.yaw)
        loc = self._route_lane(ego) or routing.Location(ego.lane, ego.pos)
        s0, s1 = update_map(self.segment_map, obstacles).blocked.get(loc.segment, (1.0, 0.0))
        if s0 - 0.5 < loc.pos < s1 + 0.5:
            loc = routing.Location(loc.segment, max(s0 - 0.5, 0.0))
        return loc, pose

    def _reverse_start(self, ego: VehicleState, start: routing.Location, distance: float,
                       users: list[Polygon]):  # fmt: skip
        """(reverse poses, start location, start pose) ``distance`` m (or less) straight back
        in the ego's lane where nobody is; None when there is no room."""
        from dcpp_sumo.dcpp import routing
        from dcpp_sumo.dcpp.planning import Pose

        seg = self.segment_map.segments.get(start.segment)
        if seg is None or self.moved:
            return None
        blocked = shapely.union_all([u.buffer(USER_MARGIN) for u in users]) if users else None
        cx, cy = ego.centre
        c, s = math.cos(ego.yaw), math.sin(ego.yaw)
        for d in (distance, distance / 2.0):
            steps = np.linspace(0.0, d, max(int(d / 0.4), 1) + 1)
            yaws, back = np.full(len(steps), ego.yaw), -np.ones(len(steps))
            poses = np.column_stack([cx - c * steps, cy - s * steps, yaws, back])
            prints = footprints(poses, self.vehicle)
            inside = shapely.contains(seg.polygon.buffer(0.3), prints).all()
            if inside and (blocked is None or not shapely.intersects(prints, blocked).any()):
                end = Pose(float(poses[-1, 0]), float(poses[-1, 1]), ego.yaw)
                return poses, routing.Location(start.segment, max(start.pos - d, 0.0)), end
        return None

    def _first_ahead(self, start: routing.Location, lanes: Sequence[str],
                     standing: Sequence[VehicleState]) -> tuple[str, float]:  # fmt: skip
        """Lane and front position [m] of the nearest obstacle ahead along ``lanes`` (the
        start's own position when none is)."""
        offset, at = {}, -start.pos
        for lane in lanes:
            offset.setdefault(lane, at)
            at += self.segment_map[lane].length
        ahead = [
            (offset[o.lane] + o.pos, o.lane, o.pos)
            for o in standing
            if o.lane in offset and offset[o.lane] + o.pos > 0.0
        ]
        if not ahead:
            return start.segment, start.pos
        _, lane, pos = min(ahead)
        return lane, pos

    def is_valid(self, candidate: Candidate) -> bool:
        """isValid: the ego is still where the path starts and no road user is on the path now."""
        ego = self.state()
        cx, cy = ego.centre
        x0, y0 = candidate.path.poses[0, :2]
        if math.hypot(cx - x0, cy - y0) > 1.0:
            return False
        prints = footprints(candidate.path.poses, self.vehicle)
        users = [u.buffer(USER_MARGIN) for u in self._road_users(ego)]
        return not users or not shapely.intersects(prints, shapely.union_all(users)).any()

    # --- execution -------------------------------------------------------------------------

    def start(self, candidate: Candidate) -> None:
        """Begin executing ``candidate``: a speed profile from the ego's speed now, capped by
        the O+ parameters it uses, ending at the speed its lane allows."""
        if not self.moved:  # it stands where SUMO left it: the place its way back leads to
            self._origin = self._route_lane(self.state())
            lanes = self._upstream(self._origin.segment) if self._origin else {}
            here = self._origin.segment if self._origin else None
            self._behind = {k: v for k, v in lanes.items() if k != here and v < FOLLOW_RANGE}
        self._follow(candidate.path.poses)
        self.chosen = candidate

    def _follow(self, poses: np.ndarray, end_speed: float | None = None) -> None:
        self.oncoming = self._stretches(poses)
        caps = self._caps(poses)
        end = float(caps[-1]) if end_speed is None else end_speed
        start_speed = self.tracker.speed if self.tracker is not None and self.moved else 0.0
        profile = speed_profile(poses, caps, self.accel, self.decel, end, start_speed)
        self.tracker = PathTracker(poses, profile, self.accel, self.decel)
        self.profiles.append((poses, profile))
        self.entered_oncoming = any(st.path_entry <= 0.5 for st in self.oncoming.values())
        self.driving = True
        self.in_the_way = ()

    def _stretches(self, poses: np.ndarray) -> dict[str, OncomingStretch]:
        """The oncoming lanes the path's footprint uses: driving lanes (junction lanes
        included) whose direction is against the ego's heading there."""
        along = cumulative_length(poses)
        prints = footprints(poses, self.vehicle)
        out = {}
        for seg in self.segment_map.query(shapely.union_all(prints).envelope):
            if seg.kind != "lane" or "driving" not in seg.attributes:
                continue
            inside = np.flatnonzero(shapely.intersects(prints, seg.polygon.buffer(-0.05)))
            if not len(inside):
                continue
            line = seg.centerline
            scale = seg.length / line.length if line.length > 0 else 1.0
            pos = line.project(shapely.points(poses[inside, :2])) * scale
            against = [turn(heading_at(seg, p), y) > ONCOMING_ANGLE
                       for p, y in zip(pos, poses[inside, 2], strict=True)]  # fmt: skip
            if sum(against) * 2 <= len(against):
                continue
            out[seg.id] = OncomingStretch(
                entry=float(pos.max()),
                exit=float(pos.min()),
                path_entry=float(along[inside.min()]),
                path_exit=float(along[inside.max()]),
                upstream=self._upstream(seg.id),
            )
        return out

    def _upstream(self, lane: str) -> dict[str, float]:
        """Lanes leading into ``lane`` within ONCOMING_RANGE → distance [m] from their end to
        ``lane``'s start (junction lanes and the side roads turning in included)."""
        segs = self.segment_map
        return gap.upstream_lanes(lane, segs.predecessors, lambda x: segs[x].length)

    def _caps(self, poses: np.ndarray) -> np.ndarray:
        """Speed cap [m/s] per pose: the lowest cap of the O+ parameters whose areas it is in
        (``opposite_lane`` in an oncoming lane), MANOEUVRE_MAX_SPEED up to a vehicle length
        past the last of them and the obstacles, the lane's speed (at most the ego's) after."""
        caps = np.full(len(poses), MANOEUVRE_MAX_SPEED)
        points = shapely.points(poses[:, :2])
        along = cumulative_length(poses)
        special = np.zeros(len(poses), dtype=bool)
        lane_speed = np.full(len(poses), np.nan)
        for seg in self.segment_map.query(shapely.union_all(points).envelope.buffer(2.0)):
            inside = shapely.contains(seg.polygon, points)
            limits = [p.max_speed for name, p in self.profile.parameters.items()
                      if name in seg.attributes and p.max_speed]  # fmt: skip
            if limits:
                caps[inside] = np.minimum(caps[inside], min(limits))
            if self.classes.get(seg.id) != odd.NOMINAL_CLASS:
                special |= inside
            elif seg.kind == "lane":
                lane_speed[inside] = np.fmin(lane_speed[inside], seg.speed)
        opposite = self.profile.parameters.get("opposite_lane")
        for st in self.oncoming.values():
            span = (along >= st.path_entry) & (along <= st.path_exit)
            special |= span
            if opposite is not None and opposite.max_speed:
                caps[span] = np.minimum(caps[span], opposite.max_speed)
        near = self._near_obstacles(poses)
        special |= near
        if special.any():
            free = along > along[np.flatnonzero(special).max()] + self.vehicle.length
            lanes = np.where(np.isnan(lane_speed), MANOEUVRE_MAX_SPEED, lane_speed)
            caps[free] = np.minimum(lanes[free], self.max_speed)
        return caps

    def _near_obstacles(self, poses: np.ndarray) -> np.ndarray:
        """Poses whose footprint is within a vehicle length of an obstacle."""
        shapes = [o.footprint() for o in self._obstacles()]
        if not shapes:
            return np.zeros(len(poses), dtype=bool)
        reach = shapely.union_all(shapes).buffer(self.vehicle.length)
        return shapely.intersects(footprints(poses, self.vehicle), reach)

    def drive(self) -> Drive:
        """One step of the manoeuvre: ``DONE`` at the end (SUMO drives the last step itself at
        the hand-back speed); ``HOLD`` while a gap check holds the ego (before it moves: SUMO
        keeps it standing behind the obstacle; under way: it brakes to stand before the road
        user, as far as it can within its deceleration); ``VOID`` when SUMO drove it away
        from the path's start before it moved (the obstacle left: the manoeuvre is moot)."""
        t = self.tracker
        assert t is not None
        dt = self.step_length
        ego = self.state()
        if not self.moved and math.dist(ego.centre, t.poses[0][:2]) > START_DRIFT:
            self.tracker, self.driving = None, False  # SUMO drove it on: the way cleared
            return Drive.VOID
        self.driving = True
        if t.done or (self.moved and t.end_speed > STANDING_STILL and t.remaining < t.speed * dt):
            return Drive.DONE
        stop_at, self.in_the_way = self._conflict(t)
        seg = self.segment_map.segments.get(ego.lane)
        self._against = seg is not None and not self._along(seg, ego.pos, ego.yaw)
        if stop_at is not None and not self.moved and t.speed <= STANDING_STILL:
            # not moved yet: SUMO keeps it standing behind the obstacle (setSpeed(0) together
            # with moveToXY makes SUMO flip the ego's angle and later drive it backwards)
            return Drive.HOLD
        x, y, yaw, _ = t.advance(dt, stop_at=stop_at)
        self.moved = self.moved or t.s > 0.0
        self._place(x, y, yaw, t.speed)
        if any(st.path_entry - 0.5 <= t.s for st in self.oncoming.values()):
            self.entered_oncoming = True
        return Drive.HOLD if stop_at is not None else Drive.RUNNING

    def _place(self, x: float, y: float, yaw: float, speed: float) -> None:
        """moveToXY, and SUMO reports the path's speed as it is (speed mode 0: no clipping to
        a safe speed behind the obstacle), also in an oncoming lane, whose drivers take it as
        going their way: they are held by :meth:`hold_traffic` instead."""
        if self._speed_mode is None:
            self._speed_mode = self.session.set_speed_mode(self.vid, 0)
        self.session.move_centre(self.vid, x, y, yaw, self.vehicle.length)
        self.session.set_speed(self.vid, speed)
        self._pose = (x, y, yaw)

    def _conflict(self, t: PathTracker) -> tuple[float | None, tuple[str, ...]]:
        """The arc length [m] before which the ego must stand (None: the way is free) and who
        is in the way: a vehicle or person on the path within the distance the ego needs to
        stop plus LOOKAHEAD (beyond the path's end along its last heading, where SUMO drives it
        on), or oncoming traffic before it enters an oncoming lane."""
        reach = LOOKAHEAD + t.stopping_distance()
        ahead = (t.along > t.s) & (t.along <= t.s + reach)
        poses, s_of = t.poses[ahead], t.along[ahead]
        beyond = t.s + reach - t.length
        if beyond > 0 and t.end_speed > STANDING_STILL:
            x, y, yaw = t.poses[-1, :3]
            d = np.arange(0.5, beyond + 0.5, 0.5)
            ext = np.column_stack([x + d * math.cos(yaw), y + d * math.sin(yaw),
                                   np.full(len(d), yaw), np.ones(len(d))])  # fmt: skip
            poses, s_of = np.vstack([poses, ext]), np.concatenate([s_of, t.length + d])
        if not len(poses):
            return None, ()
        prints = footprints(poses, self.vehicle)
        ego = self.state()
        first, who = math.inf, []
        around = self.session.neighbours(
            (ego.x, ego.y), reach + SEARCH_MARGIN, {self.vid, *self.obstacle_ids}
        )
        shapes = [(v.id, _coming(v, ego.yaw).buffer(USER_MARGIN)) for v in around]
        persons = self.session.persons((ego.x, ego.y), reach + SEARCH_MARGIN)
        shapes += [("person", p.buffer(PERSON_MARGIN)) for p in persons]
        here = footprints(np.array([t.pose()[:3]]), self.vehicle)[0]
        for name, shape in shapes:
            hits = np.flatnonzero(shapely.intersects(prints, shape))
            if not len(hits):
                continue
            if here.intersects(shape):  # next to it already: a conflict only when it gets closer
                now = here.intersection(shape).area
                later = shapely.area(shapely.intersection(prints[hits[:3]], shape))
                if later.max() <= now + 1e-6:
                    continue
            keep = 0.5 + (self.vehicle.length if self._against else 0.0)  # (against its lane
            first = min(first, float(s_of[hits[0]]) - keep)  # SUMO takes it a length longer)
            who.append(name)
            log.debug("hold: %s on the path ahead", name)
        self.gap_wait = False
        if not self.entered_oncoming:
            at, coming = self._oncoming_traffic(t, ego)
            if coming:
                self.gap_wait = not who  # only the gap acceptance holds it
                first, who = min(first, at), who + coming
        return (None, ()) if not who else (max(first, t.s), tuple(dict.fromkeys(who)))

    def _oncoming_traffic(self, t: PathTracker, ego: VehicleState) -> tuple[float, list[str]]:
        """Gap acceptance before the ego enters an oncoming lane: where it waits (the arc
        length of the first oncoming stretch) and the vehicles that reach a stretch's exit
        point less than ONCOMING_MARGIN after the ego would have left it, or are in it."""
        reach = LOOKAHEAD + t.stopping_distance()
        near = {lane: st for lane, st in self.oncoming.items() if st.path_entry <= t.s + reach}
        if not near:
            return math.inf, []
        radius = ONCOMING_RANGE + reach + ONCOMING_SLACK
        others = self.session.neighbours((ego.x, ego.y), radius, {self.vid, *self.obstacle_ids})
        coming = []
        for lane, st in near.items():
            need = gap.leave_time(t.time_to(st.path_exit))
            for vehicle in others:
                to_exit = self._to_exit(vehicle, lane, st)
                if to_exit is None or vehicle.id in coming:
                    continue
                top = self.segment_map[lane].speed
                if gap.rejects_gap(to_exit, vehicle.speed, top, need):
                    log.debug("hold: %s reaches the oncoming stretch of %s", vehicle.id, lane)
                    coming.append(vehicle.id)
        wait = min(st.path_entry for st in near.values()) - 0.5
        return wait, coming

    def _to_exit(self, vehicle: VehicleState, lane: str, st: OncomingStretch) -> float | None:
        """Distance [m] ``vehicle`` has to go to where the ego leaves ``lane`` (≤ 0: it is in
        the stretch); None when it cannot get there (not upstream, gone by, or its route turns
        away)."""
        return gap.distance_to_exit(
            vehicle.lane, vehicle.pos, vehicle.length, lane, st,
            lane_length=lambda x: self.segment_map[x].length,
            heads_into=lambda: self._heads_into(vehicle.id, lane),
        )  # fmt: skip

    def _heads_into(self, vid: str, lane: str) -> bool:
        """``vid``'s route goes on to ``lane``'s edge (or, for a junction lane, to the edge it
        leads to); True when SUMO does not tell."""
        seg = self.segment_map[lane]
        edges = {seg.edge}
        if (seg.edge or "").startswith(":"):
            edges |= {self.segment_map[s].edge for s in self.segment_map.successors.get(lane, ())}
        try:
            ahead = self.session.route_ahead(vid)
        except Exception:  # libsumo's own exception types
            return True
        return bool(edges & set(ahead))

    # --- the state the loop watches, and the recoveries ----------------------------------

    def situation(self) -> Situation:
        """Where the ego is (off its nominal lanes? in an oncoming lane? on its route?), whether
        it stands, and who is in its way."""
        t = self.tracker
        ego = self.state()
        seg = self.segment_map.segments.get(ego.lane)
        along = seg is not None and self._along(seg, ego.pos, ego.yaw)
        in_oncoming = t is not None and any(
            st.path_entry - 0.5 <= t.s <= st.path_exit for st in self.oncoming.values()
        )
        nominal = seg is not None and self.classes.get(seg.id) == odd.NOMINAL_CLASS
        speed = t.speed if t is not None and self.moved else ego.speed
        path_free = False
        if t is not None and self.moved and not self.driving and not t.done:
            path_free = self._conflict(t)[0] is None
        return Situation(
            moved=self.moved,
            standing=speed < STANDING_STILL,
            exposed=not (nominal and along) or in_oncoming,
            oncoming=in_oncoming,
            in_the_way=self.in_the_way,
            gap_wait=self.gap_wait,
            on_route=along and self._on_route(ego.lane),
            path_free=path_free,
        )

    def stand(self) -> None:
        """One step standing where it is; under remote control it is kept at its pose (left
        alone, SUMO would drive it on along the lane it is mapped onto, an oncoming one too)."""
        if self.moved and self._pose is not None:
            self._place(*self._pose, 0.0)
        if self.tracker is not None:
            self.tracker.speed = 0.0
        self.driving = False

    def go_on(self) -> bool:
        """Continue the interrupted path from where the ego stands; False when there is none."""
        t = self.tracker
        if t is None or t.done or not self.moved:
            return False
        self.driving = True
        return True

    def reverse_out(self) -> bool:
        """Drive the path back from here to where it started (the way it came, reversing, at
        most REVERSE_SPEED); False when it has not moved yet."""
        t = self.tracker
        if t is None or not self.moved or t.s < 0.5:
            return False
        x, y, yaw, _ = t.pose()
        back = t.poses[t.along < t.s][::-1].copy()
        poses = np.vstack([[x, y, yaw, -1.0], back])
        poses[:, 3] = -1.0
        self.tracker = None
        self._follow(poses, end_speed=0.0)
        self.entered_oncoming = True  # it leaves the oncoming lane: no gap acceptance
        return True

    def hold_traffic(self) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """Proceed with priority: hold the oncoming drivers who would reach the ego's stretch
        before it has left it (all who come, while it stands), and the drivers behind who would
        take the place it started from (its way back). Each is slowed, step by step, to stop
        HOLD_STAND_OFF m short of the stretch (or a gap behind that place) braking at
        HOLD_DECEL, or as hard as SUMO lets it where it is too close for that. Returns the newly
        held and the released (drivers who no longer come its way)."""
        t = self.tracker
        if t is None:
            return (), ()
        ego = self.state()
        radius = ONCOMING_RANGE + ONCOMING_SLACK
        others = self.session.neighbours((ego.x, ego.y), radius, {self.vid, *self.obstacle_ids})
        rooms: dict[str, tuple[float, float]] = {}  # id → (room to its stop point [m], speed)
        for lane, st in self.oncoming.items():
            if st.path_exit <= t.s or not self.entered_oncoming:  # before: gap acceptance
                continue
            leave = gap.leave_time(t.time_to(st.path_exit)) if self.driving else math.inf
            top = self.segment_map[lane].speed
            for v in others:
                to_exit = self._to_exit(v, lane, st)
                if to_exit is not None and gap.meets_ego(
                    to_exit, v.speed, top, leave, held=v.id in self.held
                ):
                    room = to_exit - HOLD_STAND_OFF
                    rooms[v.id] = (min(room, rooms.get(v.id, (math.inf, 0.0))[0]), v.speed)
        under = self._lanes_under(ego) if self.moved else {}
        for v in others:
            for room in (self._behind_origin(v), self._behind_body(v, under)):
                if room is not None:
                    rooms[v.id] = (min(room, rooms.get(v.id, (math.inf, 0.0))[0]), v.speed)
        self._keep_in_lane(ego, others)
        return self._hold(rooms)

    def _keep_in_lane(self, ego: VehicleState, others: Sequence[VehicleState]) -> None:
        """The drivers within KEEP_LANE_RADIUS of the ego change no lane while it is under
        remote control (SUMO's lane change is a jump sideways, blind to a vehicle off its
        lane: one cut back from the oncoming lane into a vehicle passing an obstacle)."""
        near = {v.id for v in others if math.hypot(v.x - ego.x, v.y - ego.y) <= KEEP_LANE_RADIUS}
        for vid in [v for v in self.kept_in_lane if v not in near]:
            self._free_lanes(vid)
        for vid in near - self.kept_in_lane.keys():
            self.kept_in_lane[vid] = self.session.set_lane_change_mode(vid, 0)

    def _free_lanes(self, vid: str) -> None:
        mode = self.kept_in_lane.pop(vid)
        if self.session.present(vid):
            self.session.set_lane_change_mode(vid, mode)

    def _hold(
        self, rooms: dict[str, tuple[float, float]]
    ) -> tuple[tuple[str, ...], tuple[str, ...]]:
        released = tuple(vid for vid in self.held if vid not in rooms)  # gone by, turned away
        for vid in released:
            if self.session.present(vid):
                self.session.set_speed(vid, -1)
            del self.held[vid]
        new = []
        for vid, (room, speed) in rooms.items():
            cap, limited = gap.hold_cap(room, speed)
            if vid in self.held or limited:
                self.session.set_speed(vid, cap if limited else -1)
                if vid not in self.held:
                    new.append(vid)
                self.held[vid] = cap
        return tuple(new), released

    def _behind_origin(self, v: VehicleState) -> float | None:
        """Room [m] a driver behind has up to a gap behind where the ego started (None: not
        behind it, or already past that point)."""
        if self._origin is None:
            return None
        lane, pos = self._origin.segment, self._origin.pos
        stop = pos - self.vehicle.length - FOLLOW_GAP
        if v.lane == lane:
            room = stop - v.pos
        elif v.lane in self._behind:
            room = self._behind[v.lane] + (self.segment_map[v.lane].length - v.pos) + stop
        else:
            return None
        return self._unless_past(v, room)

    def _unless_past(self, v: VehicleState, room: float) -> float | None:
        """``room`` [m], or None when the driver is past its mark (a held one a vehicle's
        length past it: no flapping at the mark)."""
        slack = self.vehicle.length if v.id in self.held else 1.0
        return room if room > -slack else None

    def _lanes_under(self, ego: VehicleState) -> dict[str, float]:
        """The lanes the ego's body covers → the position [m along the lane] of its rearmost
        point there (SUMO's drivers see a vehicle moved off its lane on one lane only)."""
        key = (round(ego.x, 2), round(ego.y, 2), round(ego.angle, 1))
        if self._under is not None and self._under[0] == key:  # standing: as last step
            return self._under[1]
        body = ego.footprint()
        corners = np.asarray(body.exterior.coords)
        out = {}
        for seg in self.segment_map.query(body):
            line = seg.centerline
            scale = seg.length / line.length if line.length > 0 else 1.0
            out[seg.id] = float(locate(np.asarray(line.coords), corners).min()) * scale
        self._under = (key, out)
        return out

    def _behind_body(self, v: VehicleState, under: Mapping[str, float]) -> float | None:
        """Room [m] a driver has up to FOLLOW_GAP behind the ego's body on a lane the body
        covers (None: not on one, or level with the body or past it)."""
        rear = under.get(v.lane)
        if rear is None:
            return None
        return self._unless_past(v, rear - FOLLOW_GAP - v.pos)

    def release_traffic(self) -> tuple[str, ...]:
        """Give the held drivers back to SUMO."""
        released = tuple(self.held)
        for vid in released:
            if self.session.present(vid):
                self.session.set_speed(vid, -1)
        self.held.clear()
        for vid in list(self.kept_in_lane):
            self._free_lanes(vid)
        return released

    def minimal_risk(self) -> None:
        """Stop where it is (the simplest minimal-risk manoeuvre); under remote control the
        interrupted path is kept (to go on, or to reverse out along it)."""
        if self.session.present(self.vid):
            self.session.set_speed(self.vid, 0.0)
        if self.moved:
            self.stand()
        else:
            self.tracker = None
            self.driving = False

    # --- hand-back -------------------------------------------------------------------------

    def resume(self) -> Handback:
        """Hand the ego back to SUMO; autonomous again. Never raises.

        In order: the rest of its route from the edge it is on (a junction lane: from the edge
        it leads to); mapped onto the route's lane its front is on when SUMO mapped it onto
        another (pending: the route is set in the next step); SUMO's route to each later edge
        of the route, the destination first (the longest continuation of the mission; the
        route being connected, a later edge is only reachable when the ones after it are too
        unless the ego's class may not use them); SUMO's findRoute from the edge it is on; else
        it stands where it is (``ok`` False), also on a lane against its heading (an oncoming
        one: SUMO would turn it round there), from where it plans its way back first.
        """
        if not self.session.present(self.vid):
            return Handback(False, "the ego is not in the network")
        ego = self.state()
        seg = self.segment_map.segments.get(ego.lane)
        edge = ego.lane.rsplit("_", 1)[0] if ego.lane else ""
        tried: list[str] = []
        against = seg is not None and not self._along(seg, ego.pos, ego.yaw)
        if not against:
            for rest, how in self._route_rests(ego.lane, edge):
                if self._try(tried, how, self.session.set_route, self.vid, rest):
                    return self._handed_back(how)
        if (seg is None or not self._on_route(ego.lane)) and not self._remapped:
            placed = self._remap(ego, tried)
            if placed:
                return Handback(False, placed, pending=True)
        if against:
            tried.append("its front is on a lane against its heading (SUMO would turn it round)")
        elif edge:
            for target in reversed(self._later_edges(edge)):
                how = f"SUMO's route from {edge} to {target}"
                if self._try(tried, how, self.session.change_target, self.vid, target):
                    return self._handed_back(how)
            found = self._find_route(edge, tried)
            if found:
                return self._handed_back(found)
        self.session.set_speed(self.vid, 0.0)
        self._remapped = False
        return Handback(False, f"no continuation from {ego.lane or 'off the network'}: "
                               + "; ".join(tried))  # fmt: skip

    def _route_rests(self, lane: str, edge: str) -> list[tuple[list[str], str]]:
        route = list(self.route)
        if edge in route:
            return [(route[route.index(edge) :], f"rest of the route from {edge}")]
        out = []
        if edge.startswith(":"):
            for nxt in self.segment_map.successors.get(lane, ()):
                e = self.segment_map[nxt].edge
                if e in route:
                    out.append((route[route.index(e) :], f"rest of the route from {e}"))
        return out

    def _later_edges(self, edge: str) -> list[str]:
        """The route's edges after where the ego is (the whole route when it is off it)."""
        route = list(self.route)
        return route[route.index(edge) + 1 :] if edge in route else route

    def _find_route(self, edge: str, tried: list[str]) -> str | None:
        """SUMO's findRoute from ``edge`` to the route's later edges, destination first."""
        try:
            vtype = self.session.type_of(self.vid)
        except Exception:
            return None
        for target in reversed(self._later_edges(edge)):
            how = f"findRoute from {edge} to {target}"
            try:
                found = self.session.find_route(edge, target, vtype)
            except Exception as exc:  # libsumo's own exception types
                tried.append(f"{how}: {exc}")
                continue
            if found and self._try(tried, how, self.session.set_route, self.vid, found):
                return how
            tried.append(f"{how}: none")
        return None

    def _remap(self, ego: VehicleState, tried: list[str]) -> str | None:
        """Map the ego onto the lane of its route its front is on, heading its way (SUMO mapped
        it onto another one, e.g. a junction lane across); no sideways jump."""
        loc = self._route_lane(ego)
        if loc is None or loc.segment == ego.lane:
            tried.append("no lane of the route under it")
            return None
        seg = self.segment_map[loc.segment]
        if not seg.polygon.contains(Point(ego.x, ego.y)):
            tried.append(f"its front is beside {loc.segment}, not on it")
            return None
        x, y = ego.centre
        speed = self.tracker.speed if self.tracker is not None else 0.0
        step = speed * self.step_length
        x, y = x + step * math.cos(ego.yaw), y + step * math.sin(ego.yaw)
        index = int(loc.segment.rsplit("_", 1)[1])
        how = f"mapped onto {loc.segment}"
        if not self._try(tried, how, self.session.place_on, self.vid, seg.edge, index, x, y,
                         ego.yaw, self.vehicle.length):  # fmt: skip
            return None
        self.session.set_speed(self.vid, speed)
        self._remapped = True
        return how

    @staticmethod
    def _try(tried: list[str], how: str, call, *args) -> bool:
        try:
            call(*args)
        except SimulationError as exc:
            tried.append(f"{how}: {exc}")
            return False
        return True

    def _handed_back(self, how: str) -> Handback:
        try:  # sorted in among its lane's vehicles again (it may have passed one on its lane)
            self.session.reinsert(self.vid)
        except SimulationError as exc:
            log.warning("%s", exc)
        self.session.set_speed(self.vid, -1)  # the car-following model goes on from its speed
        if self._speed_mode is not None:
            self.session.set_speed_mode(self.vid, self._speed_mode)
            self._speed_mode = None
        self.tracker, self.chosen, self._pose, self._origin = None, None, None, None
        self.moved = self.driving = self._remapped = self._against = False
        self.oncoming, self.in_the_way = {}, ()
        return Handback(True, how)


def _coming(v: VehicleState, yaw: float) -> Polygon:
    """``v``'s footprint; for a vehicle coming towards the ego (heading against ``yaw``
    [rad]), stretched ahead by the way it needs to stop (REACTION_TIME, then OTHERS_DECEL)."""
    if v.speed < COMING_SPEED or turn(v.yaw, yaw) < ONCOMING_ANGLE:
        return v.footprint()
    ahead = v.speed * REACTION_TIME + v.speed**2 / (2.0 * OTHERS_DECEL)
    cx, cy = v.centre
    c, s = math.cos(v.yaw), math.sin(v.yaw)
    hl, hw = v.length / 2.0, v.width / 2.0
    corners = [(hl + ahead, hw), (-hl, hw), (-hl, -hw), (hl + ahead, -hw)]
    return Polygon([(cx + c * a - s * b, cy + s * a + c * b) for a, b in corners])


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
