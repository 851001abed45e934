"""Holding the traffic around a vehicle under remote control: proceeding with priority.

Oncoming drivers who would reach the vehicle's oncoming stretch before it has left it (all
who come, while it stands) and the drivers behind who would take the place it started from
(its way back) or drive into its body on a lane it covers are slowed, step by step, to stop
short of that point (:func:`dcpp_sumo.cosim.gap.hold_cap`); the drivers close to it change no
lane. Everyone is given back to SUMO when they no longer come its way, or at the hand-back.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from operator import attrgetter
from typing import TYPE_CHECKING

from dcpp_sumo.cosim import gap
from dcpp_sumo.cosim.gap import HOLD_STAND_OFF, ONCOMING_RANGE, ONCOMING_SLACK
from dcpp_sumo.cosim.lane_users import LaneUser
from dcpp_sumo.cosim.perception import Perception
from dcpp_sumo.cosim.session import VehicleState

if TYPE_CHECKING:
    from dcpp_sumo.cosim.manoeuvre import Manoeuvre
    from dcpp_sumo.dcpp.planning import Vehicle

KEEP_LANE_RADIUS = 15.0
"""Drivers whose front is this close [m] to the ego's change no lane while it is under remote
control."""
FOLLOW_GAP = 2.5
"""Drivers behind are held this far [m] behind where the ego stood before its manoeuvre."""
FOLLOW_RANGE = 100.0
"""Drivers behind are looked for this far [m] upstream of where the ego stood."""


@dataclass
class TrafficHold:
    """The drivers held for one automated vehicle: ``held`` (driver → its speed cap [m/s])
    and ``kept_in_lane`` (driver → its lane-change mode before)."""

    seen: Perception
    vehicle: Vehicle
    held: dict[str, float] = field(default_factory=dict)
    kept_in_lane: dict[str, int] = field(default_factory=dict)

    def way_back(self, origin_lane: str | None) -> dict[str, float]:
        """The lanes leading to ``origin_lane`` (where the vehicle stood) within FOLLOW_RANGE
        → their distance [m] from their end to its start: where drivers behind are held."""
        lanes = self.seen.upstream(origin_lane) if origin_lane else {}
        return {k: v for k, v in lanes.items() if k != origin_lane and v < FOLLOW_RANGE}

    def hold(self, m: Manoeuvre) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """One step of priority for manoeuvre ``m``: each driver who would meet it is slowed
        to stop HOLD_STAND_OFF m short of its oncoming stretch (or FOLLOW_GAP behind the place
        it started from, or behind its body on a lane the body covers) braking at HOLD_DECEL,
        or as hard as SUMO lets it where it is too close for that. Returns the newly held and
        the released (drivers who no longer come its way)."""
        t = m.tracker
        if t is None:
            return (), ()
        ego = self.seen.state()
        under = self.seen.lanes_under(ego) if m.moved else {}
        lanes = {lane for st in m.oncoming.values() for lane in st.upstream} | under.keys()
        if m.origin is not None:
            lanes |= {m.origin.segment, *m.behind}
        reach = ONCOMING_RANGE + ONCOMING_SLACK  # (no one else can meet it: read only these,
        # in the order of SUMO's ids, the order the drivers are held and released in)
        others = sorted(self.seen.on_lanes(ego, reach, lanes), key=attrgetter("id"))
        rooms: dict[str, tuple[float, float]] = {}  # id → (room to its stop point [m], speed)
        for lane, st in m.oncoming.items():
            if st.path_exit <= t.s or not m.entered_oncoming:  # before: gap acceptance
                continue
            leave = gap.leave_time(t.time_to(st.path_exit)) if m.driving else math.inf
            top = self.seen.segment_map[lane].speed
            for v in others:
                meets = partial(gap.meets_ego, speed=v.speed, top=top, leave=leave,
                                held=v.id in self.held)  # fmt: skip
                to_exit = self.seen.to_exit(v, lane, st, meets)
                if to_exit is not None and meets(to_exit):
                    _closest(rooms, v, to_exit - HOLD_STAND_OFF)
        for v in others:
            for room in (self._behind_origin(m, v), self._behind_body(v, under)):
                if room is not None:
                    _closest(rooms, v, room)
        self.keep_in_lane(ego, self.seen.others(ego, KEEP_LANE_RADIUS))
        return self._cap(rooms)

    def keep_in_lane(self, ego: VehicleState, others: Sequence[VehicleState]) -> None:
        """The drivers among ``others`` within KEEP_LANE_RADIUS of ``ego`` change no lane
        (lane-change mode 0) while it is under remote control; those farther away get their
        mode back (SUMO's lane change is a jump sideways, blind to a vehicle off its lane: one
        cut back from the oncoming lane into a vehicle passing an obstacle)."""
        near = {v.id for v in others if math.hypot(v.x - ego.x, v.y - ego.y) <= KEEP_LANE_RADIUS}
        for vid in [v for v in self.kept_in_lane if v not in near]:
            self._free_lanes(vid)
        for vid in near - self.kept_in_lane.keys():
            self.kept_in_lane[vid] = self.seen.session.set_lane_change_mode(vid, 0)

    def release(self) -> tuple[str, ...]:
        """Give the held drivers back to SUMO (their speed and lane changes); returns those
        that were held."""
        session = self.seen.session
        released = tuple(self.held)
        for vid in released:
            if session.present(vid):
                session.set_speed(vid, -1)
        self.held.clear()
        for vid in list(self.kept_in_lane):
            self._free_lanes(vid)
        return released

    def _free_lanes(self, vid: str) -> None:
        mode = self.kept_in_lane.pop(vid)
        if self.seen.session.present(vid):
            self.seen.session.set_lane_change_mode(vid, mode)

    def _cap(
        self, rooms: dict[str, tuple[float, float]]
    ) -> tuple[tuple[str, ...], tuple[str, ...]]:
        session = self.seen.session
        released = tuple(vid for vid in self.held if vid not in rooms)  # gone by, turned away
        for vid in released:
            if session.present(vid):
                session.set_speed(vid, -1)
            del self.held[vid]
        new = []
        for vid, (room, speed) in rooms.items():
            cap, limited = gap.hold_cap(room, speed)
            if vid in self.held or limited:
                session.set_speed(vid, cap if limited else -1)
                if vid not in self.held:
                    new.append(vid)
                self.held[vid] = cap
        return tuple(new), released

    def _behind_origin(self, m: Manoeuvre, v: LaneUser) -> float | None:
        """Room [m] a driver behind has up to a gap behind where the ego started (None: not
        behind it, or already past that point)."""
        if m.origin is None:
            return None
        lane, pos = m.origin.segment, m.origin.pos
        stop = pos - self.vehicle.length - FOLLOW_GAP
        if v.lane == lane:
            room = stop - v.pos
        elif v.lane in m.behind:
            room = m.behind[v.lane] + (self.seen.segment_map[v.lane].length - v.pos) + stop
        else:
            return None
        return self._unless_past(v, room)

    def _behind_body(self, v: LaneUser, under: Mapping[str, float]) -> float | None:
        """Room [m] a driver has up to FOLLOW_GAP behind the ego's body on a lane the body
        covers (None: not on one, or level with the body or past it)."""
        rear = under.get(v.lane)
        if rear is None:
            return None
        return self._unless_past(v, rear - FOLLOW_GAP - v.pos)

    def _unless_past(self, v: LaneUser, room: float) -> float | None:
        """``room`` [m], or None when the driver is past its mark (a held one a vehicle's
        length past it: no flapping at the mark)."""
        slack = self.vehicle.length if v.id in self.held else 1.0
        return room if room > -slack else None


def _closest(rooms: dict[str, tuple[float, float]], v: LaneUser, room: float) -> None:
    """Keep the smallest room [m] found for driver ``v`` (with its speed)."""
    rooms[v.id] = (min(room, rooms.get(v.id, (math.inf, 0.0))[0]), v.speed)
