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

from dcpp_sumo import candidates, routing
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
ONCOMING_CLEAR = 130.0
"""Nobody may approach on an oncoming lane within this distance [m] before the ego enters it."""
BLOCKING_GAP = 20.0
"""An obstacle this close [m] ahead of a stopped ego in its lane blocks it."""
USER_MARGIN = 0.2
"""Gap-check margin around road users [m]: below the planner's, so a path planned around a
standing vehicle does not stop for it."""
STANDING_SPEED = 1.0
"""Road users slower than this [m/s] are obstacles in the planning grid."""
MANOEUVRE_MAX_SPEED = 8.3
"""An assisted manoeuvre never goes faster than this [m/s] (30 km/h)."""
LANE_CHANGE_NOMINAL = 512  # collision avoidance and safety only: no overtaking on its own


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
    trajectory: list[dict] = field(default_factory=list)

    def state(self) -> VehicleState:
        return self.session.state(EGO_ID)

    def stopped_behind_obstacle(self) -> bool:
        """Stopped, and the vehicle directly ahead in its lane is one of the obstacles."""
        if not self.session.present(EGO_ID) or self.state().speed > 0.1:
            return False
        return self.session.leader(EGO_ID, BLOCKING_GAP) in set(self.obstacle_ids)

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
        """FindPathCandidates from the live state (obstacles and road users from libsumo)."""
        ego = self.state()
        obstacles = [Obstacle(o.footprint(), "stopped_vehicle", o.id) for o in self._obstacles()]
        ahead = [o for o in self._obstacles() if o.lane == ego.lane and o.pos > ego.pos]
        front = min((o.pos for o in ahead), default=ego.pos)
        lanes = routing.straight_ahead(
            self.segment_map, ego.lane, front + self.profile.target_distance
        )
        target = routing.target_past(
            self.segment_map, lanes, ego.lane, front, self.profile.target_distance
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
        """One step of the manoeuvre: "hold" while a gap check fails, "done" at the end."""
        assert self.tracker is not None
        hold = self._gap_blocked()
        x, y, yaw, _ = self.tracker.advance(self.step_length, hold=hold)
        self.session.move_centre(EGO_ID, x, y, yaw, self.vehicle.length)
        self.trajectory.append(
            {
                "time": self.session.time,
                "x": x,
                "y": y,
                "yaw": yaw,
                "speed": self.tracker.speed,
                "assisted": True,
            }
        )
        if self.tracker.done:
            return "done"
        return "hold" if hold else "running"

    def _gap_blocked(self) -> bool:
        """Somebody on the next metres of the path, or traffic coming on an oncoming lane."""
        t = self.tracker
        ahead = (t.along >= t.s) & (t.along <= t.s + LOOKAHEAD)
        if not ahead.any():
            return False
        region = shapely.union_all(candidates.footprints(t.poses[ahead], self.vehicle))
        ego = self.state()
        for vehicle in self.session.neighbours(
            (ego.x, ego.y), ONCOMING_CLEAR, {EGO_ID, *self.obstacle_ids}
        ):
            if vehicle.footprint().buffer(USER_MARGIN).intersects(region):
                log.debug("hold: %s on the path ahead", vehicle.id)
                return True
        return self._oncoming_traffic(ego, region)

    def _oncoming_traffic(self, ego: VehicleState, region) -> bool:
        """Before entering an oncoming lane: anybody on it coming towards the manoeuvre."""
        if self.entered_oncoming or ego.lane in self.oncoming_lanes:
            self.entered_oncoming = True  # once in it, the way out is ahead: no stopping there
            return False
        entering = [
            s for s in self.oncoming_lanes if self.segment_map[s].polygon.intersects(region)
        ]
        if not entering:
            return False
        for vehicle in self.session.neighbours((ego.x, ego.y), ONCOMING_CLEAR, {EGO_ID}):
            if vehicle.lane in entering and vehicle.speed > 0.1:
                log.debug("hold: %s coming on the oncoming lane %s", vehicle.id, vehicle.lane)
                return True
        return False

    def minimal_risk(self) -> None:
        """Stop where it is (the simplest minimal-risk manoeuvre)."""
        if self.session.present(EGO_ID):
            self.session.set_speed(EGO_ID, 0.0)
        self.tracker = None

    def resume(self) -> None:
        """Hand the ego back to SUMO on the rest of its route; autonomous again."""
        ego = self.state()
        edge = self.segment_map[ego.lane].edge if ego.lane in self.segment_map.segments else None
        remaining = list(self.route)
        if edge and edge in remaining:
            remaining = remaining[remaining.index(edge) :]
        if remaining:
            self.session.set_route(EGO_ID, remaining)
        self.session.set_speed(EGO_ID, -1)
        self.session.set_lane_change_mode(EGO_ID, LANE_CHANGE_NOMINAL)
        self.tracker = None
