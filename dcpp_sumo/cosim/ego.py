"""The automated ego in SUMO: the vehicle side of Algorithm 1 (a :class:`VehiclePort`).

It perceives the obstacle and the road users around from libsumo, plans with
FindPathCandidates, validates the operator's choice against the state at that moment, and
executes the path by ``moveToXY`` with a speed profile and gap checks; afterwards it hands
itself back to SUMO on its route.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import Polygon

from dcpp_sumo import candidates, odd, routing
from dcpp_sumo.candidates import Candidate, CandidateSet
from dcpp_sumo.cosim.controller import PathTracker, speed_profile
from dcpp_sumo.cosim.session import EGO_ID, SumoSession, VehicleState
from dcpp_sumo.drivable import Obstacle
from dcpp_sumo.network.segments import SegmentMap
from dcpp_sumo.odd import OddProfile
from dcpp_sumo.planning import Pose, Vehicle

log = logging.getLogger(__name__)

PERCEPTION_RADIUS = 80.0
"""Road users within this distance [m] enter the occupancy grid."""
LOOKAHEAD = 8.0
"""Path length [m] ahead that must be free of road users before the ego moves on."""
ONCOMING_RANGE = 250.0
"""Oncoming traffic is looked for this far [m] upstream of the stretch the ego uses."""
ONCOMING_MARGIN = 4.0
"""An oncoming vehicle must reach the ego's exit point this much later [s] than the ego
leaves the oncoming lane (gap acceptance)."""
BLOCKING_GAP = 20.0
"""An obstacle (or a standing vehicle queued behind one) this close [m] ahead blocks the ego."""
QUEUE_DEPTH = 2
"""Standing vehicles between the ego and the obstacle it still counts as blocked by."""
USER_MARGIN = 0.2
"""Gap-check margin around road users [m]: below the planner's, so a path planned around a
standing vehicle does not stop for it."""
PERSON_MARGIN = 1.0
"""The ego keeps this far [m] from persons on its path (it waits for them to pass)."""
STANDING_SPEED = 1.0
"""Road users slower than this [m/s] are obstacles in the planning grid."""
MANOEUVRE_MAX_SPEED = 8.3
"""An assisted manoeuvre never goes faster than this [m/s] (30 km/h)."""


AV_CLASS = "custom1"
"""SUMO vehicle class of the automated ego: a passenger car's permissions on the lanes of its
nominal ODD, none elsewhere (so SUMO never drives it onto a parking, bus or shoulder lane that
passenger cars may use)."""


def open_nominal_lanes(session: SumoSession, segment_map: SegmentMap, profile: OddProfile) -> int:
    """Open the nominal ODD's lanes (and lanes too short to be segments, e.g. tiny internal
    lanes) to :data:`AV_CLASS` as to the profile's class, and close all others."""
    classes = odd.classify(segment_map, profile)
    lanes = [lane for lane, cls in classes.items() if cls == odd.NOMINAL_CLASS]
    return session.restrict_class(AV_CLASS, profile.vehicle_class,
                                  [*lanes, *segment_map.skipped])  # fmt: skip


@dataclass(frozen=True)
class OncomingStretch:
    """The part of an oncoming lane a path uses: entry and exit [m along that lane], the
    path's arc length [m] at the exit, and upstream lanes → their distance [m] to the lane."""

    entry: float
    exit: float
    path_exit: float
    upstream: dict[str, float]


@dataclass
class AutomatedEgo:
    """The ego's vehicle side of the assistance loop, backed by a live SUMO session."""

    session: SumoSession
    segment_map: SegmentMap
    profile: OddProfile
    vehicle: Vehicle
    obstacle_ids: Sequence[str]
    route: Sequence[str] = ()
    step_length: float = 0.1  # [s]
    accel: float = 2.0
    decel: float = 3.0
    seed: int = 1
    tracker: PathTracker | None = None
    chosen: Candidate | None = None
    entered_oncoming: bool = False
    oncoming_lanes: frozenset[str] = frozenset()
    oncoming: dict[str, OncomingStretch] = field(default_factory=dict)

    def state(self) -> VehicleState:
        return self.session.state(EGO_ID)

    def restrict_to_nominal(self) -> None:
        """No overtaking through the oncoming lane on its own (call when the ego departs).

        The lanes it may use follow from its vehicle class (:data:`AV_CLASS`, open only on the
        nominal lanes: see :func:`open_nominal_lanes`); passing on a dashed line is nominal and
        left to SUMO.
        """
        self.session.set_lane_change_param(EGO_ID, "lcOpposite", 0)

    def stopped_behind_obstacle(self) -> bool:
        """Stopped, and the vehicles directly ahead are one of the obstacles or a standing
        queue of at most QUEUE_DEPTH vehicles in front of one (SUMO's leader chain)."""
        if not self.session.present(EGO_ID) or self.state().speed > 0.1:
            return False
        obstacles, vid = set(self.obstacle_ids), EGO_ID
        for _ in range(QUEUE_DEPTH + 1):
            leader = self.session.leader(vid, BLOCKING_GAP)
            if leader is None:
                return False
            if leader in obstacles:
                return True
            if self.session.state(leader).speed > 0.1:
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
        route = self.session.reroute_avoiding(EGO_ID, blocked)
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
        skip = {EGO_ID, *self.obstacle_ids}
        around = self.session.neighbours((ego.x, ego.y), PERCEPTION_RADIUS, skip)
        users = [v.footprint() for v in around if moving or v.speed < STANDING_SPEED]
        return users + self.session.persons((ego.x, ego.y), PERCEPTION_RADIUS)

    def find_candidates(self) -> CandidateSet:
        """FindPathCandidates from the live state (obstacles and road users from libsumo),
        to the profile's target distance past the first obstacle ahead on the ego's route."""
        ego = self.state()
        standing = self._obstacles()
        obstacles = [Obstacle(o.footprint(), "stopped_vehicle", o.id) for o in standing]
        reach = ego.pos + PERCEPTION_RADIUS + self.profile.target_distance  # from the lane start
        lanes = routing.straight_ahead(self.segment_map, ego.lane, reach, self.route)
        lane, front = self._first_ahead(ego, lanes, standing)
        target = routing.target_past(
            self.segment_map, lanes, lane, front, self.profile.target_distance
        )
        return candidates.find_path_candidates(
            self.segment_map,
            obstacles,
            self.profile,
            routing.Location(ego.lane, ego.pos),
            target,
            vehicle=self.vehicle,
            road_users=self._road_users(ego),
            seed=self.seed,
            start_pose=Pose(*ego.centre, ego.yaw),
        )

    def _first_ahead(self, ego: VehicleState, lanes: Sequence[str],
                     standing: Sequence[VehicleState]) -> tuple[str, float]:  # fmt: skip
        """Lane and front position [m] of the nearest obstacle ahead along ``lanes`` (the ego's
        own position when none is)."""
        offset, start = {}, -ego.pos
        for lane in lanes:
            offset.setdefault(lane, start)
            start += self.segment_map[lane].length
        ahead = [
            (offset[o.lane] + o.pos, o.lane, o.pos)
            for o in standing
            if o.lane in offset and offset[o.lane] + o.pos > 0.0
        ]
        if not ahead:
            return ego.lane, ego.pos
        _, lane, pos = min(ahead)
        return lane, pos

    def is_valid(self, candidate: Candidate) -> bool:
        """isValid: the ego is still where the path starts and no road user is on the path now."""
        ego = self.state()
        cx, cy = ego.centre
        x0, y0 = candidate.path.poses[0, :2]
        if math.hypot(cx - x0, cy - y0) > 1.0:
            return False
        prints = candidates.footprints(candidate.path.poses, self.vehicle)
        users = [u.buffer(USER_MARGIN) for u in self._road_users(ego)]
        return not users or not shapely.intersects(prints, shapely.union_all(users)).any()

    def start(self, candidate: Candidate) -> None:
        """Begin executing ``candidate`` with a speed profile capped by its O+ parameters."""
        poses = candidate.path.poses
        caps = self._caps(poses)
        self.tracker = PathTracker(poses, speed_profile(poses, caps, self.accel, self.decel))
        self.chosen = candidate
        self.entered_oncoming = False
        lane = self.state().lane
        self.oncoming_lanes = frozenset({self.segment_map.opposite.get(lane)} - {None})
        self.oncoming = {
            o: stretch
            for o in self.oncoming_lanes
            if (stretch := self._stretch(o, poses)) is not None
        }

    def _stretch(self, lane: str, poses: np.ndarray) -> OncomingStretch | None:
        """Where the path uses the oncoming ``lane`` (None when it does not)."""
        seg = self.segment_map[lane]
        prints = candidates.footprints(poses, self.vehicle)
        inside = np.flatnonzero(shapely.intersects(prints, seg.polygon))
        if not len(inside):
            return None
        line = seg.centerline
        along = line.project(shapely.points(poses[inside, :2]))
        scale = seg.length / line.length if line.length > 0 else 1.0
        path_s = self.tracker.along if self.tracker is not None else np.zeros(len(poses))
        return OncomingStretch(
            entry=float(along.max() * scale),
            exit=float(along.min() * scale),
            path_exit=float(path_s[inside.max()]),
            upstream=self._upstream(lane),
        )

    def _upstream(self, lane: str) -> dict[str, float]:
        """Lanes leading into ``lane`` within ONCOMING_RANGE → distance [m] from their end."""
        found, frontier = {lane: 0.0}, [(lane, 0.0)]
        predecessors = self.segment_map.predecessors
        while frontier:
            current, dist = frontier.pop()
            for pred in predecessors.get(current, ()):
                d = dist + self.segment_map[pred].length
                if pred not in found and dist < ONCOMING_RANGE:
                    found[pred] = dist
                    frontier.append((pred, d))
        return found

    def _caps(self, poses: np.ndarray) -> np.ndarray:
        """Speed cap [m/s] per pose: the lowest cap of the O+ parameters whose areas it is in."""
        caps = np.full(len(poses), MANOEUVRE_MAX_SPEED)
        points = shapely.points(poses[:, :2])
        for seg in self.segment_map.query(shapely.union_all(points).envelope.buffer(2.0)):
            limits = [
                p.max_speed
                for name, p in self.profile.parameters.items()
                if name in seg.attributes and p.max_speed
            ]
            if limits:
                inside = shapely.contains(seg.polygon, points)
                caps[inside] = np.minimum(caps[inside], min(limits))
        return caps

    def drive(self) -> str:
        """One step of the manoeuvre: "done" at the end; "hold" while a gap check keeps the ego
        at the start of the path (the loop may give up: MRM); once under way, a failed gap
        check stops it where it is ("running": it waits there, it cannot give up half-way)."""
        t = self.tracker
        assert t is not None
        hold = self._gap_blocked()
        if hold and t.s == 0.0:
            # not moved yet: SUMO keeps it standing behind the obstacle (setSpeed(0) together
            # with moveToXY makes SUMO flip the ego's angle and later drive it backwards)
            return "hold"
        x, y, yaw, _ = t.advance(self.step_length, hold=hold)
        self.session.move_centre(EGO_ID, x, y, yaw, self.vehicle.length)
        return "done" if t.done else "running"

    def _gap_blocked(self) -> bool:
        """Somebody (a vehicle, or a person on a sidewalk: the ego yields) on the next metres
        of the path, or traffic coming on an oncoming lane."""
        t = self.tracker
        ahead = (t.along >= t.s) & (t.along <= t.s + LOOKAHEAD)
        if not ahead.any():
            return False
        region = shapely.union_all(candidates.footprints(t.poses[ahead], self.vehicle))
        ego = self.state()
        for vehicle in self.session.neighbours(
            (ego.x, ego.y), LOOKAHEAD + 20.0, {EGO_ID, *self.obstacle_ids}
        ):
            if vehicle.footprint().buffer(USER_MARGIN).intersects(region):
                log.debug("hold: %s on the path ahead", vehicle.id)
                return True
        for person in self.session.persons((ego.x, ego.y), LOOKAHEAD + 20.0):
            if person.buffer(PERSON_MARGIN).intersects(region):
                log.debug("hold: a person on the path ahead")
                return True
        return self._oncoming_traffic(ego, region)

    def _oncoming_traffic(self, ego: VehicleState, region) -> bool:
        """Before entering an oncoming lane: an oncoming vehicle reaches the ego's exit point
        less than ONCOMING_MARGIN after the ego would have left the lane, or is already in
        the stretch the ego uses (gap acceptance on time, not distance)."""
        if self.entered_oncoming or ego.lane in self.oncoming_lanes:
            self.entered_oncoming = True  # once in it, the way out is ahead: no stopping there
            return False
        entering = {
            lane: st
            for lane, st in self.oncoming.items()
            if self.segment_map[lane].polygon.intersects(region)
        }
        if not entering:
            return False
        radius = ONCOMING_RANGE + LOOKAHEAD + 50.0
        others = self.session.neighbours((ego.x, ego.y), radius, {EGO_ID, *self.obstacle_ids})
        for lane, st in entering.items():
            need = self.tracker.time_to(st.path_exit) + ONCOMING_MARGIN
            for vehicle in others:
                if vehicle.lane not in st.upstream:
                    continue
                if vehicle.lane == lane:
                    to_exit = st.exit - vehicle.pos
                    if to_exit <= 0.0:  # past the exit point: in the stretch or gone by
                        if vehicle.pos - vehicle.length <= st.entry + 1.0:
                            log.debug("hold: %s in the oncoming stretch", vehicle.id)
                            return True
                        continue
                else:
                    length = self.segment_map[vehicle.lane].length
                    to_exit = st.upstream[vehicle.lane] + (length - vehicle.pos) + st.exit
                arrives = to_exit / max(vehicle.speed, 0.1)
                if arrives < need:
                    log.debug(
                        "hold: %s reaches the exit in %.1f s < %.1f s", vehicle.id, arrives, need
                    )
                    return True
        return False

    def minimal_risk(self) -> None:
        """Stop where it is (the simplest minimal-risk manoeuvre)."""
        if self.session.present(EGO_ID):
            self.session.set_speed(EGO_ID, 0.0)
        self.tracker = None

    def resume(self) -> None:
        """Hand the ego back to SUMO on the rest of its route; autonomous again.

        On an edge of its route it continues on the rest of the route; anywhere else (an
        internal junction lane, an edge the manoeuvre ended on) SUMO routes it from there to
        the route's last edge.
        """
        ego = self.state()
        edge = ego.lane.rsplit("_", 1)[0]
        route = list(self.route)
        if edge in route:
            self.session.set_route(EGO_ID, route[route.index(edge) :])
        elif route:
            self.session.change_target(EGO_ID, route[-1])
        self.session.set_speed(EGO_ID, -1)
        self.tracker = None
