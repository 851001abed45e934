"""Imported lanelets that are areas beside a lane, as our segment map has them.

Our segment map ties an off-road strip, a parking area and a bus stop to the lane beside (or
under) it (``host_lane``, ``host_range``): the planner reaches them sideways from that lane
and back, never along successors. CommonRoad has no such relation; a lanelet is a lane of its
own. So on import a lanelet is an area when

- its types are all area types (:data:`AREA_KINDS`; ``intersection`` aside): ``border``
  (what our export writes for an off-road strip), ``parking``, ``busStop``, ``shoulder``;
- it is nobody's lane: no predecessor, no successor, no same-direction neighbour (neither its
  own ``adjacentLeft``/``adjacentRight`` nor another lanelet's naming it);
- it lies beside (or on) a lane: its outline grown by :data:`TOUCH` overlaps that lane by at
  least :data:`MIN_SHARED` m² (a strip shares its lane's outer bound, a bus stop lies on its
  lane). The lane with the largest overlap is its host, one heading the area's way before
  the others (a strip between a lane and a parallel lane the other way is its own lane's); an
  area drawn the other way than its host is turned to the host's direction (as our areas
  run); the host range is where the area's centre line begins and ends along the host's.

This needs no marker: our export writes a strip's facing bound as its lane's bound (shared
vertices, docs/commonroad.md), and a scenario made elsewhere gets the same reading. A
``parking``/``busStop``/``shoulder``/``border`` lanelet with a predecessor, successor or
neighbour stays a lane (a parking lane, a hard shoulder), as does one beside no lane.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping

import shapely
from commonroad.scenario.lanelet import Lanelet, LaneletType

from dcpp_sumo.network.segments import Segment

AREA_KINDS = {
    LaneletType.BORDER: "off_road",
    LaneletType.SHOULDER: "off_road",
    LaneletType.PARKING: "parking_area",
    LaneletType.BUS_STOP: "bus_stop",
}
"""Area lanelet type → the kind of the imported area (a strip beside a lane: ``off_road``)."""
TOUCH = 0.2
"""[m] an area's outline grown by this overlaps the lane it lies beside."""
MIN_SHARED = 0.4
"""[m²] least overlap of the grown area with its host (2 m of shared bound)."""


def _is_area_type(lanelet: Lanelet) -> bool:
    types = set(lanelet.lanelet_type) - {LaneletType.INTERSECTION}
    return bool(types) and types <= set(AREA_KINDS)


def _neighbours(lanelets: Iterable[Lanelet]) -> set[int]:
    """Ids of every lanelet that is, or has, a same-direction neighbour."""
    out: set[int] = set()
    for ll in lanelets:
        for adj, same in ((ll.adj_left, ll.adj_left_same_direction),
                          (ll.adj_right, ll.adj_right_same_direction)):  # fmt: skip
            if adj is not None and same:
                out |= {ll.lanelet_id, adj}
    return out


def area_candidates(lanelets: Iterable[Lanelet]) -> dict[int, str]:
    """Lanelet id → area kind, for the lanelets that may be areas (the first two rules)."""
    lanelets = list(lanelets)
    linked = _neighbours(lanelets)
    out = {}
    for ll in lanelets:
        if not _is_area_type(ll) or ll.predecessor or ll.successor or ll.lanelet_id in linked:
            continue
        types = set(ll.lanelet_type)
        kinds = {AREA_KINDS[t] for t in types if t in AREA_KINDS}
        out[ll.lanelet_id] = "off_road" if "off_road" in kinds else min(kinds)
    return out


def _heading(line: shapely.LineString, s: float) -> float:
    a = line.interpolate(max(s - 0.5, 0.0))
    b = line.interpolate(min(s + 0.5, line.length))
    return math.atan2(b.y - a.y, b.x - a.x)


def _same_way(area: Segment, lane: Segment) -> bool:
    mid = area.centerline.interpolate(0.5, normalized=True)
    d = _heading(area.centerline, area.centerline.project(mid)) - _heading(
        lane.centerline, lane.centerline.project(mid)
    )
    return math.cos(d) > 0.0


def _reversed(area: Segment) -> Segment:
    """The area seen the other way (its centre line reversed, left and right swapped)."""
    return dataclasses.replace(
        area,
        centerline=area.centerline.reverse(),
        left=area.right.reverse(),
        right=area.left.reverse(),
    )


def host_of(area: Segment, lanes: list[Segment], tree: shapely.STRtree) -> Segment | None:
    """The lane ``area`` lies beside or on (largest overlap of the grown outline; one heading
    its way first: a strip between two lanes of opposite directions is its own lane's), or
    None."""
    grown = area.polygon.buffer(TOUCH)
    best, best_key = None, (False, MIN_SHARED)
    for i in tree.query(grown, predicate="intersects").tolist():
        lane = lanes[i]
        shared = lane.polygon.intersection(grown).area
        key = (_same_way(area, lane), shared)
        if shared >= MIN_SHARED and key >= best_key:
            best, best_key = lane, key
    return best


def hosted(segments: Mapping[str, Segment], kinds: Mapping[str, str]) -> dict[str, Segment]:
    """``segments`` with each of ``kinds`` (segment id → area kind) that lies beside a lane
    made that area: kind, ``host_lane``, ``host_range`` (the others unchanged)."""
    lanes = [s for sid, s in sorted(segments.items()) if sid not in kinds]
    tree = shapely.STRtree([s.polygon for s in lanes])
    out = dict(segments)
    for sid in sorted(kinds):
        area = segments[sid]
        host = host_of(area, lanes, tree)
        if host is None:
            continue
        if not _same_way(area, host):
            area = _reversed(area)
        first, last = shapely.points([area.centerline.coords[0], area.centerline.coords[-1]])
        h0, h1 = sorted((host.centerline.project(first), host.centerline.project(last)))
        out[sid] = dataclasses.replace(
            area, kind=kinds[sid], host_lane=host.id, host_range=(h0, max(h1, h0 + 1e-3))
        )
    return out
