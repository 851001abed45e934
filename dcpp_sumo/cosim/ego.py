"""The automated ego in SUMO: the vehicle side of Algorithm 1 (a :class:`VehiclePort`).

It is made of the parts of what a vehicle does: it perceives the obstacle and the road users
around from libsumo (:mod:`~dcpp_sumo.cosim.perception`), plans with FindPathCandidates from
wherever it is and validates the operator's choice against the state at that moment
(:mod:`~dcpp_sumo.cosim.replan`), drives the path with speed caps, gap checks and gap
acceptance before an oncoming lane (:mod:`~dcpp_sumo.cosim.manoeuvre`), holds the traffic
that would meet it (:mod:`~dcpp_sumo.cosim.holds`) and hands itself back to SUMO afterwards
(:mod:`~dcpp_sumo.cosim.handback`). A :class:`~dcpp_sumo.cosim.manoeuvre.Manoeuvre` lives from
the first path it starts where SUMO left it to the hand-back.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from dcpp_sumo.cosim import replan
from dcpp_sumo.cosim.assistance import Drive, Handback, RetryScale, Situation
from dcpp_sumo.cosim.handback import HandBack
from dcpp_sumo.cosim.holds import TrafficHold
from dcpp_sumo.cosim.manoeuvre import STANDING_STILL, Dynamics, Manoeuvre
from dcpp_sumo.cosim.perception import Perception, along
from dcpp_sumo.cosim.session import SumoSession, VehicleState
from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp import vehicle_defaults as vd
from dcpp_sumo.dcpp.odd import OddProfile
from dcpp_sumo.ids import DEFAULT_EGO_ID, lane_edge
from dcpp_sumo.network.segments import SegmentMap

if TYPE_CHECKING:
    import numpy as np

    from dcpp_sumo.cosim.controller import PathTracker
    from dcpp_sumo.dcpp.candidates import Candidate, CandidateSet
    from dcpp_sumo.dcpp.planning import Vehicle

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


class AutomatedEgo:
    """The ego's vehicle side of the assistance loop, backed by a live SUMO session.

    ``accel``, ``decel`` [m/s²] and ``max_speed`` [m/s] are its vehicle type's: the speed
    profile and the tracker keep within them. ``vehicle`` (the planner's footprint and turning
    radius) may be None where the ego is never planned for nor driven (the loop's observe and
    reroute modes). ``vid`` is its SUMO id; ``known_classes`` the profile's classification of
    the map when the caller has it (else computed). ``manoeuvre`` is the one under way (None
    while SUMO drives it); ``profiles``: (poses, speed profile) of every path it drove.
    """

    def __init__(self, session: SumoSession, segment_map: SegmentMap, profile: OddProfile,
                 vehicle: Vehicle | None, obstacle_ids: Sequence[str], route: Sequence[str] = (),
                 step_length: float = 0.1, accel: float = vd.ACCEL, decel: float = vd.DECEL,
                 max_speed: float = vd.MAX_SPEED, seed: int = 1, vid: str = DEFAULT_EGO_ID,
                 known_classes: dict[str, str] | None = None) -> None:  # fmt: skip
        self.session, self.segment_map, self.profile = session, segment_map, profile
        self.vehicle, self.seed, self.vid = vehicle, seed, vid
        self.seen = Perception(session, segment_map, profile, vid, obstacle_ids, route,
                               known_classes)  # fmt: skip
        self.dynamics = Dynamics(accel, decel, max_speed, step_length)
        length = vehicle.length if vehicle is not None else 0.0
        self.traffic = TrafficHold(self.seen, vehicle)
        self.handback = HandBack(self.seen, length, step_length)
        self.manoeuvre: Manoeuvre | None = None
        self.profiles: list[tuple[np.ndarray, np.ndarray]] = []

    @property
    def obstacle_ids(self) -> Sequence[str]:
        """The obstacles it may be blocked by (the loop drops those that have left)."""
        return self.seen.obstacle_ids

    @obstacle_ids.setter
    def obstacle_ids(self, ids: Sequence[str]) -> None:
        self.seen.obstacle_ids = ids

    @property
    def route(self) -> Sequence[str]:
        """Its route's edges (a reroute sets a new one)."""
        return self.seen.route

    @property
    def moved(self) -> bool:
        """Under remote control away from where it stood."""
        return self.manoeuvre is not None and self.manoeuvre.moved

    def state(self) -> VehicleState:
        return self.seen.state()

    # --- nominal driving ---------------------------------------------------------------------

    def restrict_to_nominal(self) -> None:
        """No overtaking through the oncoming lane on its own (call when the ego departs).

        The lanes it may use follow from its vehicle class (:data:`AV_CLASS`, open only on the
        nominal lanes: see :func:`open_nominal_lanes`); passing on a dashed line is nominal and
        left to SUMO.
        """
        self.session.set_lane_change_param(self.vid, "lcOpposite", 0)

    def stopped_behind_obstacle(self) -> bool:
        return self.seen.stopped_behind_obstacle()

    def obstacles_gone(self) -> bool:
        """Every obstacle has left the network (its stop ended)."""
        return not self.seen.obstacles()

    def reroute(self) -> bool:
        """Reroute within the nominal ODD around the edges of the obstacles ahead.

        SUMO's router avoids the blocked edges (their travel time set very high for the ego);
        True when the new route no longer uses them. From the blocked edge itself there is
        no nominal way out (turning is not nominal): False.
        """
        ego = self.state()
        blocked = {lane_edge(o.lane) for o in self.seen.obstacles()}
        route = self.session.reroute_avoiding(self.vid, blocked)
        current = self.segment_map[ego.lane].edge if ego.lane in self.segment_map.segments else ""
        ahead = route[route.index(current) + 1 :] if current in route else route
        if current in blocked or blocked & set(ahead):
            return False
        self.seen.route = tuple(route)
        return True

    # --- planning ----------------------------------------------------------------------------

    def find_candidates(self, scale: RetryScale | None = None) -> CandidateSet:
        """:func:`dcpp_sumo.cosim.replan.find_candidates` from where it is now."""
        return replan.find_candidates(self.seen, self.vehicle, self.seed,
                                      scale or RetryScale(), self.moved)  # fmt: skip

    def is_valid(self, candidate: Candidate) -> bool:
        return replan.is_valid(self.seen, self.vehicle, candidate)

    # --- the manoeuvre -----------------------------------------------------------------------

    def start(self, candidate: Candidate) -> None:
        """Begin executing ``candidate``: a speed profile from its speed now, capped by the O+
        parameters it uses, ending at the speed its lane allows. The first path starts the
        manoeuvre; until the vehicle has moved, a new one (a re-plan where it stands) sets the
        way back anew, after that the manoeuvre goes on along it."""
        m = self.manoeuvre
        if m is None or not m.moved:
            origin = self.seen.route_lane(self.state())
            behind = self.traffic.way_back(origin.segment if origin else None)
            if m is None:
                m = self.manoeuvre = Manoeuvre(self.seen, self.vehicle, self.dynamics)
            m.origin, m.behind = origin, behind
        self._driven(m.follow(candidate.path.poses))
        m.chosen = candidate

    def _driven(self, tracker: PathTracker) -> None:
        self.profiles.append((tracker.poses, tracker.speeds))

    def drive(self) -> Drive:
        """:meth:`Manoeuvre.drive`: one step of the manoeuvre."""
        return self.manoeuvre.drive()

    def situation(self) -> Situation:
        """Where the ego is (off its nominal lanes? in an oncoming lane? on its route?), whether
        it stands, and who is in its way."""
        m = self.manoeuvre
        t = m.tracker if m is not None else None
        moved = m is not None and m.moved
        ego = self.state()
        seg = self.segment_map.segments.get(ego.lane)
        heading_along = seg is not None and along(seg, ego.pos, ego.yaw)
        in_oncoming = m is not None and m.in_oncoming()
        nominal = seg is not None and self.seen.classes.get(seg.id) == odd.NOMINAL_CLASS
        speed = t.speed if t is not None and moved else ego.speed
        path_free = False
        if t is not None and moved and not m.driving and not t.done:
            path_free = m.conflict()[0] is None
        return Situation(
            moved=moved,
            standing=speed < STANDING_STILL,
            exposed=not (nominal and heading_along) or in_oncoming,
            oncoming=in_oncoming,
            in_the_way=m.in_the_way if m is not None else (),
            gap_wait=m is not None and m.gap_wait,
            on_route=heading_along and self.seen.on_route(ego.lane),
            path_free=path_free,
        )

    def stand(self) -> None:
        """One step standing where it is (:meth:`Manoeuvre.stand`)."""
        if self.manoeuvre is not None:
            self.manoeuvre.stand()

    def go_on(self) -> bool:
        """Continue the interrupted path from where the ego stands; False when there is none."""
        return self.manoeuvre is not None and self.manoeuvre.go_on()

    def reverse_out(self) -> bool:
        """Drive the path back to where it started; False when it has not moved yet."""
        tracker = self.manoeuvre.reverse_out() if self.manoeuvre is not None else None
        if tracker is not None:
            self._driven(tracker)
        return tracker is not None

    def minimal_risk(self) -> None:
        """Stop where it is (the simplest minimal-risk manoeuvre); under remote control the
        interrupted path is kept (to go on, or to reverse out along it)."""
        if self.session.present(self.vid):
            self.session.set_speed(self.vid, 0.0)
        m = self.manoeuvre
        if m is None:
            return
        if m.moved:
            m.stand()
        else:
            m.tracker, m.driving = None, False

    # --- the traffic around, and the hand-back -------------------------------------------------

    def hold_traffic(self) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """:meth:`TrafficHold.hold` for the manoeuvre: (newly held, released)."""
        if self.manoeuvre is None:
            return (), ()
        return self.traffic.hold(self.manoeuvre)

    def release_traffic(self) -> tuple[str, ...]:
        """Give the held drivers back to SUMO."""
        return self.traffic.release()

    def resume(self) -> Handback:
        """Hand the ego back to SUMO (:meth:`HandBack.resume`); the manoeuvre is over when it
        is. Never raises."""
        result = self.handback.resume(self.manoeuvre)
        if result.ok:
            self.manoeuvre = None
        return result
