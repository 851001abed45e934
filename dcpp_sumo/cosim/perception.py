"""What an automated vehicle sees of the simulation: itself, its obstacles, the road users
around and where it is on its route, read from libsumo (through the session) and the map.

:class:`Perception` holds nothing of a manoeuvre: the obstacles the vehicle is blocked by and
its route (both changed from outside: the loop drops an obstacle that has left, a reroute sets
a new route), and the profile's classification of the map.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from shapely.geometry import Point, Polygon

from dcpp_sumo.cosim import gap
from dcpp_sumo.cosim.gap import OncomingStretch
from dcpp_sumo.cosim.lane_users import LaneUser
from dcpp_sumo.cosim.session import SumoSession, VehicleState
from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.drivable import zone_polygons
from dcpp_sumo.dcpp.odd import OddProfile
from dcpp_sumo.dcpp.oncoming import heading_at, turn
from dcpp_sumo.network.geometry import locate, metres_per_shape
from dcpp_sumo.network.segments import Segment, SegmentMap

if TYPE_CHECKING:  # imported where used: planning (scipy), routing (networkx)
    from dcpp_sumo.dcpp import routing
    from dcpp_sumo.dcpp.planning import Vehicle

PERCEPTION_RADIUS = 80.0
"""Road users within this distance [m] enter the occupancy grid."""
BLOCKING_GAP = 20.0
"""An obstacle (or a standing vehicle queued behind one) this close [m] ahead blocks the ego."""
QUEUE_DEPTH = 2
"""Standing vehicles between the ego and the obstacle it still counts as blocked by."""
HALTING_SPEED = 0.1
"""A vehicle at this speed [m/s] or slower has stopped (SUMO's halting threshold): the ego and
the queue ahead of it, when it asks whether it is stopped behind an obstacle."""
STANDING_SPEED = 1.0
"""Road users slower than this [m/s] are obstacles in the planning grid (the moving ones are
left to the gap checks of the execution)."""
USER_MARGIN = 0.2
"""Margin [m] around road users in the checks of a path (isValid, the gap checks): below the
planner's, so a path planned around a standing vehicle does not stop for it."""
ROUTE_REACH = 4.0
"""A lane of the route within this distance [m] of the ego, heading its way, is where it
plans from and where it is handed back."""
ALONG_ANGLE = math.radians(60.0)
"""The ego heads along a lane when their directions differ by less than this."""


def footprints(poses: np.ndarray, vehicle: Vehicle) -> np.ndarray:
    """:func:`dcpp_sumo.dcpp.planning.footprints`, imported at the first call: a run that never
    plans (strategies baseline, human, wait) does not load the planner (scipy, PIL)."""
    from dcpp_sumo.dcpp.planning import footprints as planned_footprints

    return planned_footprints(poses, vehicle)


def along(seg: Segment, pos: float, yaw: float) -> bool:
    """A vehicle heading ``yaw`` [rad] at ``pos`` [m along ``seg``] heads along the segment."""
    return turn(heading_at(seg, pos), yaw) < ALONG_ANGLE


@dataclass
class Perception:
    """The automated vehicle ``vid``'s view of the live simulation."""

    session: SumoSession
    segment_map: SegmentMap
    profile: OddProfile
    vid: str
    obstacle_ids: Sequence[str]
    route: Sequence[str] = ()
    known_classes: dict[str, str] | None = field(default=None, repr=False)
    """The profile's classification of the map when the caller has it (else computed)."""
    _under: tuple[tuple, dict[str, float]] | None = field(default=None, repr=False)
    _zone_caps: list[tuple[Polygon, float]] | None = field(default=None, repr=False)
    _edges_into: dict[str, frozenset[str]] = field(default_factory=dict, repr=False)

    def state(self) -> VehicleState:
        return self.session.state(self.vid)

    @property
    def classes(self) -> dict[str, str]:
        """Segment → ``nominal`` | ``extended`` | ``outside`` under the profile (cached)."""
        if self.known_classes is None:
            self.known_classes = odd.classify(self.segment_map, self.profile)
        return self.known_classes

    @property
    def zone_caps(self) -> list[tuple[Polygon, float]]:
        """(polygon in net XY, max_speed [m/s]) of the profile's zones with a speed cap."""
        if self._zone_caps is None:
            zones = zone_polygons(self.profile, self.segment_map)
            self._zone_caps = [(poly, z.max_speed) for z, poly in zones if z.max_speed]
        return self._zone_caps

    def obstacles(self) -> list[VehicleState]:
        """The obstacles still in the network."""
        return [self.session.state(o) for o in self.obstacle_ids if self.session.present(o)]

    def road_users(self, ego: VehicleState, moving: bool = False) -> list[Polygon]:
        """Footprints of the vehicles and persons within PERCEPTION_RADIUS.

        For planning only the standing ones (``moving=False``): the moving ones will be
        elsewhere when the ego gets there; the gap checks of the execution handle them.
        """
        skip = {self.vid, *self.obstacle_ids}
        around = self.session.neighbours((ego.x, ego.y), PERCEPTION_RADIUS, skip, self.vid)
        users = [v.footprint() for v in around if moving or v.speed < STANDING_SPEED]
        return users + self.session.persons((ego.x, ego.y), PERCEPTION_RADIUS)

    def others(self, ego: VehicleState, radius: float) -> list[VehicleState]:
        """The vehicles within ``radius`` [m] of the ego but itself and its obstacles."""
        skip = {self.vid, *self.obstacle_ids}
        return self.session.neighbours((ego.x, ego.y), radius, skip, self.vid)

    def on_lanes(self, ego: VehicleState, radius: float,
                 lanes: Iterable[str]) -> Iterator[LaneUser]:  # fmt: skip
        """:meth:`others` on ``lanes`` only, lane by lane in their order (only their vehicles
        are read, as far as the caller iterates: :meth:`.SumoSession.lane_users`)."""
        skip = {self.vid, *self.obstacle_ids}
        return self.session.lane_users((ego.x, ego.y), radius, lanes, skip)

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

    def on_route(self, lane: str, depth: int = 3) -> bool:
        """``lane`` is on an edge of the route, or a junction lane leading onto one."""
        seg = self.segment_map.segments.get(lane)
        if seg is None:
            return False
        if seg.edge in self.route:
            return True
        if depth == 0 or not (seg.edge or "").startswith(":"):
            return False
        return any(self.on_route(s, depth - 1) for s in self.segment_map.successors.get(lane, ()))

    def against_lane(self, ego: VehicleState) -> bool:
        """The ego's front is on a lane that runs against its heading (an oncoming one)."""
        seg = self.segment_map.segments.get(ego.lane)
        return seg is not None and not along(seg, ego.pos, ego.yaw)

    def route_lane(self, ego: VehicleState) -> routing.Location | None:
        """Where on its route the ego is: the route's lane nearest its front within
        ROUTE_REACH heading its way, and the front's position along it (None: none near)."""
        from dcpp_sumo.dcpp import routing

        front = Point(ego.x, ego.y)
        seg = self.segment_map.segments.get(ego.lane)
        if seg is not None and self.on_route(ego.lane) and along(seg, ego.pos, ego.yaw):
            return routing.Location(ego.lane, ego.pos)
        best = None
        for seg in self.segment_map.query(front.buffer(ROUTE_REACH)):
            if seg.kind != "lane" or not self.on_route(seg.id):
                continue
            line = seg.centerline
            scale = metres_per_shape(seg.length, line.length)
            pos = line.project(front) * scale
            distance = line.distance(front)
            if along(seg, pos, ego.yaw) and (best is None or distance < best[0]):
                best = (distance, routing.Location(seg.id, pos))
        return best[1] if best else None

    def upstream(self, lane: str) -> dict[str, float]:
        """Lanes leading into ``lane`` within ONCOMING_RANGE → distance [m] from their end to
        ``lane``'s start (junction lanes and the side roads turning in included)."""
        segs = self.segment_map
        return gap.upstream_lanes(lane, segs.predecessors, lambda x: segs[x].length)

    def to_exit(self, vehicle: LaneUser, lane: str, st: OncomingStretch,
                counts: Callable[[float], bool] | None = None) -> float | None:  # fmt: skip
        """Distance [m] ``vehicle`` has to go to where the ego leaves ``lane`` (≤ 0: it is in
        the stretch); None when it cannot get there (not upstream, gone by, or its route turns
        away: asked only when ``counts(distance)``, if given, holds; None then too)."""
        return gap.distance_to_exit(
            vehicle.lane, vehicle.pos, vehicle.length, lane, st,
            lane_length=lambda x: self.segment_map[x].length,
            heads_into=lambda: self.heads_into(vehicle.id, lane), counts=counts,
        )  # fmt: skip

    def heads_into(self, vid: str, lane: str) -> bool:
        """``vid``'s route goes on to ``lane``'s edge (or, for a junction lane, to the edge it
        leads to); True when SUMO does not tell."""
        edges = self._edges_into.get(lane)
        if edges is None:
            seg = self.segment_map[lane]
            edges = {seg.edge}
            if (seg.edge or "").startswith(":"):
                succ = self.segment_map.successors.get(lane, ())
                edges |= {self.segment_map[s].edge for s in succ}
            edges = self._edges_into[lane] = frozenset(edges)
        try:
            ahead = self.session.route_ahead(vid)
        except Exception:  # libsumo's own exception types
            return True
        return not edges.isdisjoint(ahead)

    def lanes_under(self, ego: VehicleState) -> dict[str, float]:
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
            scale = metres_per_shape(seg.length, line.length)
            out[seg.id] = float(locate(np.asarray(line.coords), corners).min()) * scale
        self._under = (key, out)
        return out
