"""Automated vehicles among the background traffic, each with its own Algorithm 1 loop.

A share (``[fleet] automated_share``) of the background trips of the ODD profile's vehicle
class is automated: a trip is chosen by a hash of the run's seed and its vehicle id
(:func:`is_automated`: the same trips in every strategy of a run, independent of the order in
which they depart), and when it departs it gets the automated class (:data:`AV_CLASS`: the
nominal ODD's lanes only) and no overtaking through the
oncoming lane of its own (on the lane of an obstacle it keeps the automated ego's standing gap
behind the vehicle ahead: room to manoeuvre; set there, not at departure, where it would brake
hard for the car it was inserted behind). A trip whose route leaves the lanes open to that
class stays a human driver. Each automated vehicle has an
:class:`~dcpp_sumo.cosim.ego.AutomatedEgo` (its planning footprint and dynamics from its
vehicle type) and an
:class:`~dcpp_sumo.cosim.assistance.AssistanceLoop` whose operator is a port of the run's
shared :class:`~dcpp_sumo.operators.control_centre.ControlCentre`.

Cost per step grows with the vehicles in assistance, not with the fleet: a loop is stepped
only while its vehicle is in assistance (any phase but ``nominal``) or while the vehicle is on
the lane of an obstacle in the network (read from the lanes' vehicle lists, one call per lane
with an obstacle). Nothing scans every vehicle. A member's ego and loop are made the first
time it is stepped, and its state is subscribed to only while it is stepped: an automated
vehicle that never meets an obstacle costs its departure (its class, colour and lane-change
setting) and nothing after it.
"""

from __future__ import annotations

import logging
import math
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from dcpp_sumo.cosim.assistance import AssistanceConfig, AssistanceLoop, Mode, Phase
from dcpp_sumo.cosim.ego import AV_CLASS, AutomatedEgo
from dcpp_sumo.cosim.session import SumoSession
from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.odd import OddProfile
from dcpp_sumo.events import Event, EventKind, spans
from dcpp_sumo.network.segments import SegmentMap

log = logging.getLogger(__name__)

AV_COLOUR = (200, 0, 255, 255)
"""Automated vehicles of the fleet in sumo-gui (the ego is magenta)."""
HASH_SPACE = 2**32


def is_automated(vid: str, seed: int, share: float) -> bool:
    """Whether the trip ``vid`` is driven automated in a run with ``seed``: a CRC-32 of both,
    as a fraction of its range, below ``share`` (so a larger share keeps the smaller share's
    vehicles automated)."""
    if share <= 0.0:
        return False
    return zlib.crc32(f"{seed}:{vid}".encode()) / HASH_SPACE < share


def automated_edges(segment_map: SegmentMap, classes: Mapping[str, str]) -> frozenset[str]:
    """The normal edges with a lane of the nominal ODD (open to :data:`AV_CLASS`)."""
    out = set()
    for lane, cls in classes.items():
        seg = segment_map.segments.get(lane)
        if cls != odd.NOMINAL_CLASS or seg is None or seg.kind != "lane" or not seg.edge:
            continue
        if not seg.edge.startswith(":"):
            out.add(seg.edge)
    return frozenset(out)


def queue_behind(session: SumoSession, vid: str, obstacles_on: Mapping[str, set[str]]) -> int:
    """How many vehicles ``vid`` holds up: the standing vehicles on its lane but itself and the
    obstacles there (SUMO's halting count of the lane; the queue behind a blocked vehicle)."""
    st = session.observed(vid)
    if st is None or not st.lane:
        return 0
    n = session.halting(st.lane) - 1 - len(obstacles_on.get(st.lane, ()))
    return max(n, 0)


@dataclass
class Member:
    """One automated vehicle of the fleet: its ``route`` when it departed; its ``ego`` and
    ``loop`` are made the first time it is stepped (None before)."""

    vid: str
    route: tuple[str, ...]
    ego: AutomatedEgo | None = None
    loop: AssistanceLoop | None = None
    arrived: float | None = None  # when it left the network [s]
    gap: float | None = None  # its own minimum gap [m] while it has the standing gap


class _NoOperator:
    """The operator of a loop that never asks (the observe and reroute modes)."""

    def request(self, candidate_set: Any, now: float) -> Any:
        raise RuntimeError("this loop has no operator")

    def poll(self, pending: Any, now: float) -> Any:
        return None

    def reset_case(self) -> None:
        return None


class Fleet:
    """The automated vehicles of a run besides the ego (the runner steps the ego itself).

    Parameters
    ----------
    session, segment_map, profile
        The live simulation, the net's segments and the ODD profile.
    config, mode
        The loops' ``[assistance]`` settings and mode (``assist`` asks the centre).
    share, seed
        ``[fleet] automated_share`` and the run's seed (:func:`is_automated`).
    step_length
        [s].
    turning_radius
        Minimum turning radius [m] of the planning footprint (SUMO's types have none: the
        ego's).
    centre
        The shared control centre (None: nobody asks).
    min_gap
        Standing gap [m] of the automated vehicles (the automated ego's).
    link
        The vehicle–centre link the loops watch (None: never down).
    """

    def __init__(self, session: SumoSession, segment_map: SegmentMap, profile: OddProfile,
                 config: AssistanceConfig, mode: Mode, share: float, seed: int,
                 step_length: float, turning_radius: float, centre: Any, min_gap: float,
                 link: Any = None) -> None:  # fmt: skip
        self.session, self.segment_map, self.profile = session, segment_map, profile
        self.config, self.mode, self.share, self.seed = config, mode, share, seed
        self.step_length, self.turning_radius = step_length, turning_radius
        self.centre, self.min_gap, self.link = centre, min_gap, link
        self.classes = odd.classify(segment_map, profile)
        self.edges = automated_edges(segment_map, self.classes)
        self.members: dict[str, Member] = {}
        self.active: dict[str, Member] = {}  # stepped: in assistance or on an obstacle's lane
        self.obstacles_on: dict[str, set[str]] = {}  # lane → obstacles in the network there
        self.obstacle_lane: dict[str, str] = {}
        self.kept_human = 0  # chosen, but the route leaves the automated class's lanes
        self.stepped = 0  # loop steps taken (the cost: grows with vehicles in assistance)
        self.running = self.peak = 0  # automated vehicles in the network now / at most
        self._service = (0.0, 0.0)  # automated vehicle-seconds in the network up to a time [s]
        self.contacts: dict[tuple[str, str], float] = {}  # (member, other) → first touch [s]
        self.min_clearance = math.inf  # [m] of a vehicle under remote control to anybody

    # --- the runner's notifications ------------------------------------------------------

    def _count(self, now: float, change: int) -> None:
        """The automated vehicles running change by ``change`` at ``now`` [s]."""
        total, since = self._service
        self._service = (total + self.running * (now - since), now)
        self.running += change
        self.peak = max(self.peak, self.running)

    def in_service_s(self, end: float) -> float:
        """Automated vehicle-seconds in the network over the run up to ``end`` [s]."""
        total, since = self._service
        return total + self.running * max(end - since, 0.0)

    def departed(self, vid: str, now: float) -> None:
        """A vehicle entered the network at ``now`` [s]: make it automated if it is one of the
        fleet's."""
        if vid in self.members or not is_automated(vid, self.seed, self.share):
            return
        if self.session.vehicle_class(vid) != self.profile.vehicle_class:
            return
        route = self.session.route(vid)
        if not set(route) <= self.edges:
            self.kept_human += 1
            return
        if not self.session.automate(vid, AV_CLASS, AV_COLOUR):
            self.kept_human += 1
            return
        self.members[vid] = Member(vid, tuple(route))
        self._count(now, +1)

    def _built(self, member: Member) -> AssistanceLoop:
        """The member's loop, made with its ego the first time it is asked for."""
        if member.loop is None:
            member.ego, member.loop = self._loop(member.vid, member.route)
        return member.loop

    def _loop(self, vid: str, route: Sequence[str]) -> tuple[AutomatedEgo, AssistanceLoop]:
        dyn = self.session.size_and_dynamics(vid)
        vehicle = None
        if self.mode == Mode.ASSIST:
            from dcpp_sumo.dcpp.planning import Vehicle

            vehicle = Vehicle(dyn["length"], dyn["width"], self.turning_radius)
        ego = AutomatedEgo(
            self.session, self.segment_map, self.profile, vehicle, [], route=tuple(route),
            step_length=self.step_length, accel=dyn["accel"], decel=dyn["decel"],
            max_speed=dyn["max_speed"], seed=self.seed + 1, vid=vid, known_classes=self.classes,
        )  # fmt: skip
        if self.centre is not None:
            port = self.centre.port(vid, lambda: queue_behind(self.session, vid, self.obstacles_on))
        else:
            port = _NoOperator()
        return ego, AssistanceLoop(ego, port, self.config, self.mode, link=self.link)

    def arrived(self, vid: str, now: float) -> None:
        member = self.members.get(vid)
        if member is not None:
            member.arrived = round(now, 3)
            self._count(now, -1)
            self.active.pop(vid, None)

    def obstacle_placed(self, oid: str, lane: str) -> None:
        self.obstacle_lane[oid] = lane
        self.obstacles_on.setdefault(lane, set()).add(oid)

    def obstacle_removed(self, oid: str) -> None:
        """Obstacle ``oid``'s time is over: traffic for everybody from now on (the vehicles
        in assistance see it as a road user, their gap checks included)."""
        for member in self.active.values():
            if member.ego is not None and oid in member.ego.obstacle_ids:
                member.ego.obstacle_ids = [o for o in member.ego.obstacle_ids if o != oid]
        lane = self.obstacle_lane.pop(oid, None)
        if lane is not None:
            self.obstacles_on.get(lane, set()).discard(oid)
            if not self.obstacles_on.get(lane):
                self.obstacles_on.pop(lane, None)

    # --- one step ------------------------------------------------------------------------

    def step(self, now: float) -> None:
        """Step the loops of the vehicles in assistance and of those on an obstacle's lane."""
        near: set[str] = set()
        for lane, ids in self.obstacles_on.items():
            for vid in self.session.lane_vehicles(lane):
                member = self.members.get(vid)
                if member is None:
                    continue
                near.add(vid)
                if vid not in self.active:  # its state from now; room to manoeuvre behind
                    self.session.follow(vid)
                    member.gap = self.session.set_min_gap(vid, self.min_gap)
                if self._built(member).phase == Phase.NOMINAL:
                    member.ego.obstacle_ids = sorted(ids)  # what may block it here
                self.active[vid] = member
        self.check_contacts(now)
        for vid, member in list(self.active.items()):
            phase = member.loop.step(now)
            self.stepped += 1
            if phase == Phase.NOMINAL and vid not in near:
                del self.active[vid]
                if member.arrived is None:
                    self.session.unfollow(vid)
                    if member.gap is not None:
                        self.session.set_min_gap(vid, member.gap)

    def check_contacts(self, now: float) -> None:
        """The geometric safety check of the vehicles under remote control (away from where
        they stood): their footprints against every vehicle around, as of this step (SUMO's
        collision records see their lane boxes, not where they are)."""
        for vid, member in self.active.items():
            if not member.ego.moved:
                continue
            me = self.session.observed(vid)
            if me is None:
                continue
            mine, mx, my = me.footprint(), *me.centre
            for other in self.session.neighbours((me.x, me.y), CONTACT_REACH, (vid,)):
                ox, oy = other.centre
                apart = math.hypot(ox - mx, oy - my) - 0.5 * (
                    math.hypot(me.length, me.width) + math.hypot(other.length, other.width)
                )  # a lower bound of the gap between the bodies [m]
                if apart >= self.min_clearance:
                    continue
                gap = mine.distance(other.footprint())
                self.min_clearance = min(self.min_clearance, gap)
                if gap <= 0.0:
                    self.contacts.setdefault((vid, other.id), round(now, 3))

    # --- outputs -------------------------------------------------------------------------

    def planning_s(self) -> float:
        """Wall time [s] the fleet's vehicles spent in FindPathCandidates (the ego's apart)."""
        return sum(r.timing_ms.get("total", 0.0) for m in self.members.values()
                   if m.loop is not None for r in m.loop.rounds) / 1000.0  # fmt: skip

    def events(self) -> dict[str, list[Event]]:
        """Vehicle id → its loop's events, in time order."""
        touched: dict[str, list[Event]] = {}
        for (vid, other), t in self.contacts.items():
            touched.setdefault(vid, []).append(Event(t, EventKind.CONTACT, vehicles=(other,)))
        out = {}
        for vid, m in self.members.items():
            evs = list(m.loop.events) if m.loop is not None else []
            if m.arrived is not None:
                evs.append(Event(m.arrived, EventKind.ARRIVED))
            out[vid] = sorted([*evs, *touched.get(vid, [])], key=lambda e: e.time)
        return out


CONTACT_REACH = 12.0
"""[m] Vehicles whose front is within this of a checked vehicle's front can touch it."""


def fleet_event_rows(events: Mapping[str, Iterable[Event]]) -> list[tuple]:
    """Rows of ``fleet_events.csv`` (time, vehicle, kind, details), by time then vehicle."""
    rows = [(e.time, vid, e.kind, e.details) for vid, evs in events.items() for e in evs]
    return sorted(rows, key=lambda r: (r[0], r[1]))


def fleet_summary(centre: Any, events: Mapping[str, Sequence[Event]], end: float,
                  automated: int) -> dict[str, Any]:  # fmt: skip
    """``summary.json`` → ``fleet``: the centre's figures (``ControlCentre.summary``), the
    assistance cases ``resolved`` (hand-backs), the minimal-risk manoeuvres ``mrm``, and the
    automated vehicles' blocked time [s] (the ``blocked`` span of
    :func:`dcpp_sumo.events.spans`: from ``blocked`` to the ``resumed``, ``cleared`` or
    ``arrived`` that ends it)."""
    out: dict[str, Any] = {"automated": automated}
    if centre is not None:
        out = centre.summary(end, automated)
    every = [e for evs in events.values() for e in evs]
    blocked = {vid: spans(evs, end).blocked for vid, evs in events.items()}
    hit = [b for b in blocked.values() if b > 0.0]
    out.update(
        resolved=sum(1 for e in every if e.kind == EventKind.RESUMED),
        mrm=sum(1 for e in every if e.kind == EventKind.MRM),
        link_outages=sum(1 for e in every if e.outage),
        blocked_vehicles=len(hit),
        blocked_s=round(sum(hit), 3),
        mean_blocked_s=round(sum(hit) / len(hit), 3) if hit else None,
    )
    return out
