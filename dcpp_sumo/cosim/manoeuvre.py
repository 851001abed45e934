"""One manoeuvre under remote control: the path (or paths: a re-plan, the way back) driven by
``moveToXY`` at a speed profile within the vehicle's acceleration and deceleration, reporting
the speed it drives to SUMO (``setSpeed``) so that the drivers around see it; gap checks that
look as far ahead as it needs to stop; before it enters an oncoming lane, gap acceptance.

A :class:`Manoeuvre` is created when the vehicle starts a path from where SUMO left it and
dropped when it is handed back: all that a manoeuvre changes lives in it.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from functools import partial
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.geometry import Polygon

from dcpp_sumo.cosim import gap
from dcpp_sumo.cosim.assistance import Drive
from dcpp_sumo.cosim.caps import oncoming_stretches, speed_caps
from dcpp_sumo.cosim.controller import PathTracker, speed_profile
from dcpp_sumo.cosim.gap import (
    COMING_SPEED,
    ONCOMING_RANGE,
    ONCOMING_SLACK,
    OTHERS_DECEL,
    REACTION_TIME,
    OncomingStretch,
)
from dcpp_sumo.cosim.perception import USER_MARGIN, Perception, footprints
from dcpp_sumo.cosim.session import VehicleState
from dcpp_sumo.dcpp import vehicle_defaults as vd
from dcpp_sumo.dcpp.oncoming import ONCOMING_ANGLE, turn

if TYPE_CHECKING:
    from dcpp_sumo.dcpp import routing
    from dcpp_sumo.dcpp.candidates import Candidate
    from dcpp_sumo.dcpp.planning import Vehicle

log = logging.getLogger(__name__)

LOOKAHEAD = 8.0
"""Path length [m] beyond the distance the ego needs to stop that must be free of road users."""
SEARCH_MARGIN = 20.0
"""The gap check looks for road users this much farther [m] from the ego than the path it
checks reaches (a road user's centre may lie beyond that while its footprint reaches it)."""
START_DRIFT = 1.0
"""[m] A manoeuvre whose vehicle SUMO has moved this far from the path's start before it began
is moot (the obstacle left and SUMO drove it on)."""
PERSON_MARGIN = 1.0
"""The ego keeps this far [m] from persons on its path (it waits for them to pass)."""
STANDING_STILL = 0.2
"""Below this speed [m/s] the ego stands under remote control (the deadlock detection counts
from then); a path ending at a speed above it is handed back to SUMO moving."""


@dataclass(frozen=True)
class Dynamics:
    """The vehicle type's ``accel``, ``decel`` [m/s²] and ``max_speed`` [m/s], and the
    simulation's ``step_length`` [s]."""

    accel: float = vd.ACCEL
    decel: float = vd.DECEL
    max_speed: float = vd.MAX_SPEED
    step_length: float = 0.1


@dataclass
class Manoeuvre:
    """The state of one manoeuvre and the driving of its paths.

    ``origin``: where the vehicle stood (its front on its route) before it, and ``behind``:
    the lanes leading there → their distance [m] to its lane (the way back, kept free by the
    holds); ``tracker`` and ``oncoming``: the path driven now and its oncoming stretches;
    ``moved``: away from where it stood; ``driving``: the tracker drives it (False: standing,
    minimal risk or deadlock); ``entered_oncoming``: past the gap acceptance;
    ``in_the_way``, ``gap_wait``: who the last gap check waited for (of the oncoming traffic
    the first vehicle found), and whether only the gap acceptance did; ``pose``: where it
    stands; ``against``: its front is on a lane against its heading; ``speed_mode``: SUMO's
    speed mode before it was taken over.
    """

    seen: Perception
    vehicle: Vehicle
    dynamics: Dynamics
    origin: routing.Location | None = None
    behind: dict[str, float] = field(default_factory=dict)
    tracker: PathTracker | None = None
    chosen: Candidate | None = None
    oncoming: dict[str, OncomingStretch] = field(default_factory=dict)
    moved: bool = False
    driving: bool = False
    entered_oncoming: bool = False
    in_the_way: tuple[str, ...] = ()
    gap_wait: bool = False
    pose: tuple[float, float, float] | None = None
    against: bool = False
    speed_mode: int | None = None

    def follow(self, poses: np.ndarray, end_speed: float | None = None) -> PathTracker:
        """Drive ``poses`` from here: a speed profile from the speed now (0 when it has not
        moved), capped by :func:`~dcpp_sumo.cosim.caps.speed_caps`, ending at ``end_speed``
        (default: the last pose's cap)."""
        seen = self.seen
        self.oncoming = oncoming_stretches(poses, seen.segment_map, self.vehicle, seen.upstream)
        caps = speed_caps(
            poses, seen.segment_map, seen.profile, classes=seen.classes, stretches=self.oncoming,
            obstacles=[o.footprint() for o in seen.obstacles()], vehicle=self.vehicle,
            max_speed=self.dynamics.max_speed, zones=seen.zone_caps,
        )  # fmt: skip
        end = float(caps[-1]) if end_speed is None else end_speed
        start_speed = self.tracker.speed if self.tracker is not None and self.moved else 0.0
        dyn = self.dynamics
        profile = speed_profile(poses, caps, dyn.accel, dyn.decel, end, start_speed)
        self.tracker = PathTracker(poses, profile, dyn.accel, dyn.decel)
        self.entered_oncoming = any(st.path_entry <= 0.5 for st in self.oncoming.values())
        self.driving = True
        self.in_the_way = ()
        return self.tracker

    def drive(self) -> Drive:
        """One step: ``DONE`` at the end (SUMO drives the last step itself at the hand-back
        speed); ``HOLD`` while a gap check holds it (before it moves: SUMO keeps it standing
        behind the obstacle; under way: it brakes to stand before the road user, as far as it
        can within its deceleration); ``VOID`` when SUMO drove it away from the path's start
        before it moved (the obstacle left: the manoeuvre is moot)."""
        t = self.tracker
        assert t is not None
        dt = self.dynamics.step_length
        ego = self.seen.state()
        if not self.moved and math.dist(ego.centre, t.poses[0][:2]) > START_DRIFT:
            self.tracker, self.driving = None, False  # SUMO drove it on: the way cleared
            return Drive.VOID
        self.driving = True
        if t.done or (self.moved and t.end_speed > STANDING_STILL and t.remaining < t.speed * dt):
            return Drive.DONE
        stop_at, self.in_the_way = self.conflict()
        self.against = self.seen.against_lane(ego)
        if stop_at is not None and not self.moved and t.speed <= STANDING_STILL:
            # not moved yet: SUMO keeps it standing behind the obstacle (setSpeed(0) together
            # with moveToXY makes SUMO flip the ego's angle and later drive it backwards)
            return Drive.HOLD
        x, y, yaw, _ = t.advance(dt, stop_at=stop_at)
        self.moved = self.moved or t.s > 0.0
        self.place(x, y, yaw, t.speed)
        if any(st.path_entry - 0.5 <= t.s for st in self.oncoming.values()):
            self.entered_oncoming = True
        return Drive.HOLD if stop_at is not None else Drive.RUNNING

    def place(self, x: float, y: float, yaw: float, speed: float) -> None:
        """moveToXY, and SUMO reports the path's speed as it is (speed mode 0: no clipping to
        a safe speed behind the obstacle), also in an oncoming lane, whose drivers take it as
        going their way: they are held (:mod:`dcpp_sumo.cosim.holds`) instead."""
        session, vid = self.seen.session, self.seen.vid
        if self.speed_mode is None:
            self.speed_mode = session.set_speed_mode(vid, 0)
        session.move_centre(vid, x, y, yaw, self.vehicle.length)
        session.set_speed(vid, speed)
        self.pose = (x, y, yaw)

    def stand(self) -> None:
        """One step standing where it is; once moved it is kept at its pose (left alone, SUMO
        would drive it on along the lane it is mapped onto, an oncoming one too)."""
        if self.moved and self.pose is not None:
            self.place(*self.pose, 0.0)
        if self.tracker is not None:
            self.tracker.speed = 0.0
        self.driving = False

    def go_on(self) -> bool:
        """Continue the interrupted path from where it stands; False when there is none."""
        t = self.tracker
        if t is None or t.done or not self.moved:
            return False
        self.driving = True
        return True

    def reverse_out(self) -> PathTracker | None:
        """Drive the path back from here to where it started (reversing, at most
        REVERSE_SPEED); None when it has not moved yet."""
        t = self.tracker
        if t is None or not self.moved or t.s < 0.5:
            return None
        x, y, yaw, _ = t.pose()
        back = t.poses[t.along < t.s][::-1].copy()
        poses = np.vstack([[x, y, yaw, -1.0], back])
        poses[:, 3] = -1.0
        self.tracker = None
        tracker = self.follow(poses, end_speed=0.0)
        self.entered_oncoming = True  # it leaves the oncoming lane: no gap acceptance
        return tracker

    def in_oncoming(self) -> bool:
        """Its path is in an oncoming stretch now."""
        t = self.tracker
        return t is not None and any(
            st.path_entry - 0.5 <= t.s <= st.path_exit for st in self.oncoming.values()
        )

    def conflict(self) -> tuple[float | None, tuple[str, ...]]:
        """The arc length [m] before which the ego must stand (None: the way is free) and who
        is in the way: a vehicle or person on the path within the distance the ego needs to
        stop plus LOOKAHEAD (beyond the path's end along its last heading, where SUMO drives it
        on), or oncoming traffic before it enters an oncoming lane (then ``gap_wait`` is True
        when only that holds it)."""
        t = self.tracker
        reach = LOOKAHEAD + t.stopping_distance()
        poses, s_of = self._ahead(t, reach)
        if not len(poses):
            return None, ()
        prints = footprints(poses, self.vehicle)
        ego = self.seen.state()
        first, who = math.inf, []
        here = footprints(np.array([t.pose()[:3]]), self.vehicle)[0]
        for name, shape in self._users(ego, reach + SEARCH_MARGIN):
            hits = np.flatnonzero(shapely.intersects(prints, shape))
            if not len(hits):
                continue
            if here.intersects(shape):  # next to it already: a conflict only when it gets closer
                now = here.intersection(shape).area
                later = shapely.area(shapely.intersection(prints[hits[:3]], shape))
                if later.max() <= now + 1e-6:
                    continue
            keep = 0.5 + (self.vehicle.length if self.against else 0.0)  # (against its lane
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

    @staticmethod
    def _ahead(t: PathTracker, reach: float) -> tuple[np.ndarray, np.ndarray]:
        """The poses within ``reach`` [m] ahead and their arc lengths [m], beyond the path's
        end along its last heading when it ends moving."""
        ahead = (t.along > t.s) & (t.along <= t.s + reach)
        poses, s_of = t.poses[ahead], t.along[ahead]
        beyond = t.s + reach - t.length
        if beyond > 0 and t.end_speed > STANDING_STILL:
            x, y, yaw = t.poses[-1, :3]
            d = np.arange(0.5, beyond + 0.5, 0.5)
            ext = np.column_stack([x + d * math.cos(yaw), y + d * math.sin(yaw),
                                   np.full(len(d), yaw), np.ones(len(d))])  # fmt: skip
            poses, s_of = np.vstack([poses, ext]), np.concatenate([s_of, t.length + d])
        return poses, s_of

    def _users(self, ego: VehicleState, radius: float) -> list[tuple[str, Polygon]]:
        """(name, shape with its margin) of the vehicles and persons within ``radius`` [m]."""
        seen = self.seen
        around = seen.others(ego, radius)
        shapes = [(v.id, _coming(v, ego.yaw).buffer(USER_MARGIN)) for v in around]
        persons = seen.session.persons((ego.x, ego.y), radius)
        return shapes + [("person", p.buffer(PERSON_MARGIN)) for p in persons]

    def _oncoming_traffic(self, t: PathTracker, ego: VehicleState) -> tuple[float, list[str]]:
        """Gap acceptance before the ego enters an oncoming lane: where it waits (the arc
        length of the first oncoming stretch) and a vehicle that reaches a stretch's exit point
        less than ONCOMING_MARGIN after the ego would have left it, or is in it (the first one
        found: one is enough to wait; none, the gap is accepted).

        The upstream lanes are read nearest first (the stretch's own lane, then the lanes into
        it), so a step that waits reads mostly the lane that holds it."""
        reach = LOOKAHEAD + t.stopping_distance()
        near = {lane: st for lane, st in self.oncoming.items() if st.path_entry <= t.s + reach}
        if not near:
            return math.inf, []
        wait = min(st.path_entry for st in near.values()) - 0.5
        gaps = [(lane, st, gap.leave_time(t.time_to(st.path_exit)),
                 self.seen.segment_map[lane].speed) for lane, st in near.items()]  # fmt: skip
        ahead = {}  # upstream lane → its distance [m] from the nearest stretch (else no way there)
        for st in near.values():
            for lane, dist in st.upstream.items():
                ahead[lane] = min(dist, ahead.get(lane, math.inf))
        order = sorted(ahead, key=lambda lane: (ahead[lane], lane))
        for vehicle in self.seen.on_lanes(ego, ONCOMING_RANGE + reach + ONCOMING_SLACK, order):
            for lane, st, need, top in gaps:
                rejects = partial(gap.rejects_gap, speed=vehicle.speed, top=top, need=need)
                to_exit = self.seen.to_exit(vehicle, lane, st, rejects)  # (the route: asked
                if to_exit is not None and rejects(to_exit):  # only when it would count)
                    log.debug("hold: %s reaches the oncoming stretch of %s", vehicle.id, lane)
                    return wait, [vehicle.id]
        return wait, []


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
