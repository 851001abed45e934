"""Handing an automated vehicle back to SUMO after a manoeuvre: at the speed the lane allows,
on the rest of its route or the best continuation it finds (:meth:`HandBack.resume` never
raises)."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from shapely.geometry import Point

from dcpp_sumo.cosim.assistance import Handback
from dcpp_sumo.cosim.perception import Perception, along
from dcpp_sumo.cosim.session import SimulationError, VehicleState
from dcpp_sumo.ids import lane_edge, lane_index

if TYPE_CHECKING:
    from dcpp_sumo.cosim.manoeuvre import Manoeuvre

log = logging.getLogger(__name__)


@dataclass
class HandBack:
    """The hand-back of the vehicle ``seen`` watches (``length`` [m], ``step_length`` [s]);
    ``remapped``: it was mapped onto its route's lane in the step before (pending)."""

    seen: Perception
    length: float
    step_length: float
    remapped: bool = False

    def resume(self, m: Manoeuvre | None) -> Handback:
        """Hand the vehicle back to SUMO after manoeuvre ``m``; autonomous again. Never raises.

        In order: the rest of its route from the edge it is on (a junction lane: from the edge
        it leads to); mapped onto the route's lane its front is on when SUMO mapped it onto
        another (pending: the route is set in the next step); SUMO's route to each later edge
        of the route, the destination first (the longest continuation of the mission; the
        route being connected, a later edge is only reachable when the ones after it are too
        unless the ego's class may not use them); SUMO's findRoute from the edge it is on; else
        it stands where it is (``ok`` False), also on a lane against its heading (an oncoming
        one: SUMO would turn it round there), from where it plans its way back first.
        """
        seen, session, vid = self.seen, self.seen.session, self.seen.vid
        if not session.present(vid):
            return Handback(False, "the ego is not in the network")
        ego = seen.state()
        seg = seen.segment_map.segments.get(ego.lane)
        edge = lane_edge(ego.lane) if ego.lane else ""
        tried: list[str] = []
        against = seg is not None and not along(seg, ego.pos, ego.yaw)
        if not against:
            for rest, how in self._route_rests(ego.lane, edge):
                if _try(tried, how, session.set_route, vid, rest):
                    return self._handed_back(how, m)
        if (seg is None or not seen.on_route(ego.lane)) and not self.remapped:
            placed = self._remap(ego, tried, m)
            if placed:
                return Handback(False, placed, pending=True)
        if against:
            tried.append("its front is on a lane against its heading (SUMO would turn it round)")
        elif edge:
            for target in reversed(self._later_edges(edge)):
                how = f"SUMO's route from {edge} to {target}"
                if _try(tried, how, session.change_target, vid, target):
                    return self._handed_back(how, m)
            found = self._find_route(edge, tried)
            if found:
                return self._handed_back(found, m)
        session.set_speed(vid, 0.0)
        self.remapped = False
        return Handback(False, f"no continuation from {ego.lane or 'off the network'}: "
                               + "; ".join(tried))  # fmt: skip

    def _route_rests(self, lane: str, edge: str) -> list[tuple[list[str], str]]:
        route = list(self.seen.route)
        if edge in route:
            return [(route[route.index(edge) :], f"rest of the route from {edge}")]
        out = []
        if edge.startswith(":"):
            m = self.seen.segment_map
            for nxt in m.successors.get(lane, ()):
                e = m[nxt].edge
                if e in route:
                    out.append((route[route.index(e) :], f"rest of the route from {e}"))
        return out

    def _later_edges(self, edge: str) -> list[str]:
        """The route's edges after where the ego is (the whole route when it is off it)."""
        route = list(self.seen.route)
        return route[route.index(edge) + 1 :] if edge in route else route

    def _find_route(self, edge: str, tried: list[str]) -> str | None:
        """SUMO's findRoute from ``edge`` to the route's later edges, destination first."""
        session, vid = self.seen.session, self.seen.vid
        try:
            vtype = session.type_of(vid)
        except Exception:
            return None
        for target in reversed(self._later_edges(edge)):
            how = f"findRoute from {edge} to {target}"
            try:
                found = session.find_route(edge, target, vtype)
            except Exception as exc:  # libsumo's own exception types
                tried.append(f"{how}: {exc}")
                continue
            if found and _try(tried, how, session.set_route, vid, found):
                return how
            tried.append(f"{how}: none")
        return None

    def _remap(self, ego: VehicleState, tried: list[str], m: Manoeuvre | None) -> str | None:
        """Map the ego onto the lane of its route its front is on, heading its way (SUMO mapped
        it onto another one, e.g. a junction lane across); no sideways jump."""
        loc = self.seen.route_lane(ego)
        if loc is None or loc.segment == ego.lane:
            tried.append("no lane of the route under it")
            return None
        seg = self.seen.segment_map[loc.segment]
        if not seg.polygon.contains(Point(ego.x, ego.y)):
            tried.append(f"its front is beside {loc.segment}, not on it")
            return None
        x, y = ego.centre
        speed = m.tracker.speed if m is not None and m.tracker is not None else 0.0
        step = speed * self.step_length
        x, y = x + step * math.cos(ego.yaw), y + step * math.sin(ego.yaw)
        index = lane_index(loc.segment)
        how = f"mapped onto {loc.segment}"
        session, vid = self.seen.session, self.seen.vid
        if not _try(tried, how, session.place_on, vid, seg.edge, index, x, y, ego.yaw,
                    self.length):  # fmt: skip
            return None
        session.set_speed(vid, speed)
        self.remapped = True
        return how

    def _handed_back(self, how: str, m: Manoeuvre | None) -> Handback:
        session, vid = self.seen.session, self.seen.vid
        try:  # sorted in among its lane's vehicles again (it may have passed one on its lane)
            session.reinsert(vid)
        except SimulationError as exc:
            log.warning("%s", exc)
        session.set_speed(vid, -1)  # the car-following model goes on from its speed
        if m is not None and m.speed_mode is not None:
            session.set_speed_mode(vid, m.speed_mode)
        self.remapped = False
        return Handback(True, how)


def _try(tried: list[str], how: str, call, *args) -> bool:
    try:
        call(*args)
    except SimulationError as exc:
        tried.append(f"{how}: {exc}")
        return False
    return True
