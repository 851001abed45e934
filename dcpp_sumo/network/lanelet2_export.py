"""Export a :class:`~dcpp_sumo.network.segments.SegmentMap` to a Lanelet2 ``.osm`` map.

Primitives
----------
- One **lanelet** per ``lane`` segment that is not a walking area: bounds are the
  segment's ``left``/``right`` lines (lane shape offset by ± width/2).
- One **area** (``type=multipolygon``) per walking area, ``parking_area``, ``bus_stop``,
  ``parking_poly`` and (with ``include_off_road``) ``off_road`` segment, from the exterior of
  its polygon (a MultiPolygon contributes its largest part; holes become inner bounds).
  Areas share no line strings with lanelets, so they do not enter the routing topology.

Topology
--------
- Lateral neighbours on one edge (``segment_map.left``) share one line string: the left bound
  of lane *i* is the right bound of lane *i + 1* (lanelet2's condition for a lane change),
  placed at the mean of the two facing bounds. Facing bounds that lie apart (sideways more
  than :data:`SHARE_TOLERANCE`: junction lanes that diverge; lengthways more than a quarter of
  the lane: staggered lane stubs of OpenDRIVE imports) keep a line each, with the same tags,
  and lanelet2 sees no neighbours there (:attr:`Lanelet2Export.unshared`).
- Successors share points: the end points of a lanelet's bounds are the start points of its
  successors' bounds. End points linked by ``segment_map.successors`` are merged, best-aligned
  links first, when both pairs (left–left, right–right) lie within :data:`SNAP_TOLERANCE`; the
  merged point keeps the position of the normal (non-junction) lanes in it, so junction
  lanelets are the ones bent. Links that are farther apart (across a junction in nets without
  internal lanes, U-turns over a skipped stub) or whose merge would shrink a lanelet end to one
  point (one lane feeding two side-by-side lanes) stay unlinked
  (:attr:`Lanelet2Export.unlinked`).
- lanelet2's loader re-orients a bound when the middle point of the other bound lies on its
  wrong side (``geometry::align``), which breaks the topology. The inner bound of a tight
  junction turn loops back and triggers this; such junction bounds lose their interior points
  or, when shorter than :data:`COLLAPSE_LENGTH`, shrink to a single point (which moves the
  two normal-lane end points it joins by up to half that length). Lanelets that still fail
  are listed in :attr:`Lanelet2Export.misaligned`.
- Normal-lane points therefore stay where the net has them, except on shared lines (mean of
  the two bounds), at direct normal-to-normal links (mean of both end points) and at shrunk
  inner corners.

Tags
----
Lanelets: ``type=lanelet``, ``subtype`` from :func:`lanelet_subtype`, ``location=urban``,
``one_way=yes`` (``no`` for the pedestrian subtypes, which SUMO walks both ways),
``speed_limit`` (``"<v> km/h"``), ``sumo:id``, ``sumo:edge``; restricted roads and closed
lanes also the ``participant:*`` whitelist of :func:`participant_tags` and ``sumo:allow``.
Areas: ``subtype`` from
:data:`AREA_SUBTYPE` (walking areas ``walkway``), ``location``, ``sumo:id``, ``sumo:kind``,
``sumo:edge``.

Lines: between two neighbours ``line_thin`` with ``solid`` (no change), ``dashed`` (both
ways), ``solid_dashed`` (only from the right lane to the left one: lanelet2's ``ToLeft`` for a
line drawn in the driving direction) or ``dashed_solid`` (only from left to right), from the
passenger-car flags ``segment_map.left[lo].can_change`` / ``segment_map.right[hi].can_change``;
``curbstone``/``high`` between a pedestrian and a non-pedestrian lanelet. Outer bounds:
``line_thin``/``solid``, ``virtual`` on junction lanelets; area outlines ``virtual``.

Coordinates
-----------
lanelet2 stores lat/lon and works in the local metric frame of a projector. For a projected
net the origin is the lon/lat of the centre of the map's bounds and every point is placed at
``UtmProjector(origin).forward(projection.to_lonlat(net_xy))``, so the written lat/lon of a
node is the net's own geo-reference of that point. For a net without projection the origin is
:data:`DEFAULT_ORIGIN` and local XY = net XY [m]; loading with ``export.projector()`` gives
the net coordinates back.
"""

from __future__ import annotations

import itertools
import logging
import math
import re
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np
from shapely.geometry import LineString, MultiPolygon, Polygon
from shapely.geometry.polygon import orient

from dcpp_sumo.errors import InputError, ToolError
from dcpp_sumo.network import geometry as geom
from dcpp_sumo.network.segments import Segment, SegmentMap

log = logging.getLogger(__name__)

DEFAULT_ORIGIN = (49.0, 8.4)
"""(lat, lon) [deg] of the lanelet2 origin for nets without projection (local XY = net XY)."""
SNAP_TOLERANCE = 2.5
"""Largest distance [m] between a lane's bound end point and its successor's start point that
are merged into one lanelet2 point."""
SHARE_TOLERANCE = 0.5
"""Largest sideways distance [m] between the facing bounds of two neighbours that become one
line (lengthways they may differ by up to :data:`SNAP_TOLERANCE` and a quarter of the lane)."""
COLLAPSE_LENGTH = 1.5
"""A junction lanelet's bound shorter than this [m] may shrink to one point (inner corner)."""
ALIGN_MARGIN = 1e-3
"""Least side distance [m] of a bound's middle point in the orientation check."""
TIE_DISTANCE = 0.05
"""Segments this much [m] farther than the nearest one may be lanelet2's nearest after the
rounding of the .osm; if they see the point on another side, the check fails."""
WALKING_AREA_EDGE = re.compile(r"^:.+_w\d+$")
CROSSING_EDGE = re.compile(r"^:.+_c\d+$")
PEDESTRIAN_SUBTYPES = frozenset({"walkway", "shared_walkway", "crosswalk"})
AREA_SUBTYPE = {
    "lane": "walkway",  # walking areas
    "parking_area": "parking",
    "parking_poly": "parking",
    "bus_stop": "bus_stop",  # lanelet2 has no value for a bus stop
    "off_road": "freespace",
}
CHANGE_SUBTYPE = {
    (False, False): "solid",
    (True, True): "dashed",
    (True, False): "solid_dashed",  # right lane → left lane only
    (False, True): "dashed_solid",  # left lane → right lane only
}
"""Line subtype by (lower lane may change left, upper lane may change right)."""
PARTICIPANTS = {
    "bus": "vehicle:bus",
    "coach": "vehicle:bus",
    "public_transport": "vehicle:bus",
    "taxi": "vehicle:taxi",
    "delivery": "vehicle:truck",
    "truck": "vehicle:truck",
    "trailer": "vehicle:truck",
    "transport": "vehicle:truck",
    "motorcycle": "vehicle:motorcycle",
    "moped": "vehicle:motorcycle",
    "emergency": "vehicle:emergency",
    "public_emergency": "vehicle:emergency",
    "bicycle": "bicycle",
    "pedestrian": "pedestrian",
}
"""SUMO vehicle class → lanelet2 participant, for the participant tags of restricted roads."""


@dataclass(frozen=True)
class Lanelet2Export:
    """What :func:`export_lanelet2` wrote.

    Attributes
    ----------
    path
        The ``.osm`` file.
    n_lanelets, n_areas, n_line_strings, n_points
        Number of primitives written.
    origin
        (lat, lon) [deg] of the ``UtmProjector`` origin the map was written with.
    projected
        True: local XY is UTM around ``origin`` (the net's geo-reference);
        False: local XY = net XY [m] (the net has no projection).
    lanelet_ids, area_ids
        Segment id → lanelet2 id of its lanelet / area.
    unlinked
        Successor pairs (from, to) of the segment map that are no lanelet2 successors.
    unshared
        Neighbour pairs (right lane, left lane) without a shared line (no lane change).
    misaligned
        Lanelets whose bounds lanelet2's loader will re-orient (topology lost there).
    seconds
        Wall time of the export [s].
    """

    path: Path
    n_lanelets: int
    n_areas: int
    n_line_strings: int
    n_points: int
    origin: tuple[float, float]
    projected: bool
    lanelet_ids: Mapping[str, int]
    area_ids: Mapping[str, int]
    unlinked: tuple[tuple[str, str], ...]
    unshared: tuple[tuple[str, str], ...]
    misaligned: tuple[str, ...]
    seconds: float

    def projector(self):
        """The ``lanelet2.projection.UtmProjector`` to load the file with."""
        from lanelet2.io import Origin
        from lanelet2.projection import UtmProjector

        return UtmProjector(Origin(*self.origin))


# --- tags ----------------------------------------------------------------------------------


def is_walking_area(segment: Segment) -> bool:
    """True for a SUMO walking area (exported as an area, not a lanelet)."""
    return (
        segment.kind == "lane"
        and segment.has("junction")
        and bool(WALKING_AREA_EDGE.match(segment.edge or ""))
    )


def lanelet_subtype(segment: Segment) -> str:
    """The lanelet2 ``subtype`` of a lane segment.

    ``road`` (driving; also restricted roads and closed lanes, whose participant tags say who
    may pass: :func:`participant_tags`), ``crosswalk`` (sidewalk on a crossing edge),
    ``shared_walkway`` (sidewalk + bike lane), ``walkway``, ``bus_lane``, ``bicycle_lane``,
    ``rail`` (not a lanelet2 value; no vehicle may pass), ``parking``, ``emergency_lane``
    (shoulder open to emergency vehicles) and ``road_shoulder`` (Autoware's value; other
    shoulders).
    """
    attrs = segment.attributes
    if "driving" in attrs:
        return "road"
    if "sidewalk" in attrs:
        if CROSSING_EDGE.match(segment.edge or ""):
            return "crosswalk"
        return "shared_walkway" if "bike_lane" in attrs else "walkway"
    for attribute, subtype in (
        ("bus_lane", "bus_lane"),
        ("bike_lane", "bicycle_lane"),
        ("rail", "rail"),
        ("parking", "parking"),
        ("restricted_road", "road"),
    ):
        if attribute in attrs:
            return subtype
    if "shoulder" in attrs:
        return "emergency_lane" if "emergency" in segment.allowed else "road_shoulder"
    return "road"  # a closed lane: participant:vehicle=no


def participant_tags(segment: Segment) -> dict[str, str]:
    """lanelet2 participant overrides of a restricted road or closed lane (else none).

    lanelet2 reads any ``participant:*`` tag as a whitelist: only the participants tagged
    ``yes`` may pass. A restricted road lists the lanelet2 participants of its SUMO classes
    (:data:`PARTICIPANTS`; never ``vehicle:car``, since the passenger car may not use it) and
    keeps every class in ``sumo:allow``; a closed lane (no attribute), or a restricted road
    whose classes lanelet2 does not know, gets ``participant:vehicle=no``: nobody passes.
    """
    attrs = segment.attributes - {"junction"}
    if attrs and "restricted_road" not in attrs:
        return {}
    known = sorted(c for c in segment.allowed if c in PARTICIPANTS)
    tags = {f"participant:{PARTICIPANTS[c]}": "yes" for c in known}
    if not tags:
        tags = {"participant:vehicle": "no"}
    if segment.allowed:
        tags["sumo:allow"] = " ".join(sorted(segment.allowed))
    return tags


def _speed_tag(speed: float) -> str:
    """SUMO speed [m/s] as a lanelet2 velocity string [km/h]."""
    return f"{round(speed * 3.6, 1):g} km/h"


def _lanelet_tags(segment: Segment, subtype: str) -> dict[str, str]:
    tags = {
        "type": "lanelet",
        "subtype": subtype,
        "location": "urban",
        "one_way": "no" if subtype in PEDESTRIAN_SUBTYPES else "yes",
        "speed_limit": _speed_tag(segment.speed),
        "sumo:id": segment.id,
    }
    if segment.edge:
        tags["sumo:edge"] = segment.edge
    tags.update(participant_tags(segment))
    return tags


def _area_tags(segment: Segment) -> dict[str, str]:
    tags = {
        "type": "multipolygon",
        "subtype": AREA_SUBTYPE[segment.kind],
        "location": "urban",
        "sumo:id": segment.id,
        "sumo:kind": "walking_area" if segment.kind == "lane" else segment.kind,
    }
    if segment.edge:
        tags["sumo:edge"] = segment.edge
    return tags


def _shared_tags(sub_lo: str, sub_hi: str, to_left: bool, to_right: bool) -> dict[str, str]:
    """Tags of the line between a lane (``lo``) and its left neighbour (``hi``)."""
    if (sub_lo in PEDESTRIAN_SUBTYPES) != (sub_hi in PEDESTRIAN_SUBTYPES):
        return {"type": "curbstone", "subtype": "high"}
    return {"type": "line_thin", "subtype": CHANGE_SUBTYPE[(to_left, to_right)]}


def _outer_tags(segment: Segment) -> dict[str, str]:
    if segment.has("junction"):
        return {"type": "virtual"}
    return {"type": "line_thin", "subtype": "solid"}


# --- geometry plan: lines, merged end points -----------------------------------------------


@dataclass
class _Line:
    """A bound line in net XY: (N, 2) coordinates [m], tags, and whether it is on a junction.

    ``single``: the line was shrunk to one point (its end points are merged).
    """

    xy: np.ndarray
    tags: dict[str, str]
    junction: bool
    single: bool = False


class _Points:
    """Union-find over line end points (slot ``2 * line + end``, end 0 = start, 1 = end).

    ``partners`` holds, per root, the slots on the other bound of the same lanelet end:
    merging a root with one of them would shrink a lanelet's width to a point.
    """

    def __init__(self, n_lines: int) -> None:
        self.parent = list(range(2 * n_lines))
        self.partners: dict[int, list[int]] = {}

    def find(self, slot: int) -> int:
        root = slot
        while self.parent[root] != root:
            root = self.parent[root]
        while self.parent[slot] != root:
            self.parent[slot], slot = root, self.parent[slot]
        return root

    def add_partners(self, a: int, b: int) -> None:
        self.partners.setdefault(self.find(a), []).append(b)
        self.partners.setdefault(self.find(b), []).append(a)

    def conflict(self, a: int, b: int) -> bool:
        """True when merging the clusters of ``a`` and ``b`` collapses a lanelet end."""
        ra, rb = self.find(a), self.find(b)
        return ra != rb and any(self.find(p) == rb for p in self.partners.get(ra, ()))

    def union(self, a: int, b: int) -> None:
        ra, rb = self.find(a), self.find(b)
        if ra != rb:
            self.parent[ra] = rb
            self.partners.setdefault(rb, []).extend(self.partners.pop(ra, []))


@dataclass
class _Plan:
    """Lines, per lane id its [left, right] line indices, and the merged end points."""

    lines: list[_Line]
    bounds: dict[str, list[int]]
    points: _Points = field(init=False)
    end_xy: np.ndarray = field(init=False)
    pos: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.points = _Points(len(self.lines))
        for left, right in self.bounds.values():
            self.points.add_partners(2 * left, 2 * right)
            self.points.add_partners(2 * left + 1, 2 * right + 1)
        ends = [xy for line in self.lines for xy in (line.xy[0], line.xy[-1])]
        self.end_xy = np.asarray(ends, dtype=float).reshape(-1, 2)
        self.pos = self.end_xy.copy()

    def slot_xy(self, slot: int) -> np.ndarray:
        """The line's own coordinates of an end point [m] (before merging)."""
        return self.end_xy[slot]

    def roots(self) -> np.ndarray:
        """Root slot of every slot."""
        find = self.points.find
        return np.fromiter((find(s) for s in range(len(self.end_xy))), int, len(self.end_xy))

    def refresh(self) -> None:
        """Position of every merged end point (indexed by root slot): the mean of its
        normal-lane members, else of all members."""
        roots = self.roots()
        anchor = np.repeat([not line.junction for line in self.lines], 2)
        has_anchor = np.zeros(len(roots), dtype=bool)
        np.logical_or.at(has_anchor, roots, anchor)
        weight = (anchor | ~has_anchor[roots]).astype(float)
        total = np.zeros_like(self.end_xy)
        np.add.at(total, roots, self.end_xy * weight[:, None])
        count = np.zeros(len(roots))
        np.add.at(count, roots, weight)
        self.pos = total / np.maximum(count, 1.0)[:, None]

    def ends(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """Current start and end position of line ``k`` [m]."""
        find = self.points.find
        return self.pos[find(2 * k)], self.pos[find(2 * k + 1)]

    def line_xy(self, k: int, change: str | None = None) -> np.ndarray:
        """Current coordinates of line ``k``; ``change``: as if ``straight`` or ``single``."""
        start, end = self.ends(k)
        if self.lines[k].single or change == "single":
            return ((start + end) / 2.0)[None]
        inner = self.lines[k].xy[1:-1] if change != "straight" else np.empty((0, 2))
        return np.vstack([start, inner, end])


def _coords(line: LineString) -> np.ndarray:
    return np.asarray(line.coords, dtype=float)[:, :2]


def _resample(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """``b`` at the relative arc lengths of the points of ``a``."""
    sa, sb = geom.cumulative_length(a), geom.cumulative_length(b)
    if sa[-1] <= 0 or sb[-1] <= 0:
        return np.repeat(b[:1], len(a), axis=0)
    at = sa / sa[-1] * sb[-1]
    return np.column_stack([np.interp(at, sb, b[:, 0]), np.interp(at, sb, b[:, 1])])


def _shared_xy(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """One line for two facing bounds (their mean), or None when they lie apart.

    Apart: sideways more than :data:`SHARE_TOLERANCE`, or lengthways more than
    :data:`SNAP_TOLERANCE` or a quarter of the line's length.
    """
    if a.shape != b.shape:
        b = _resample(b, a)
    tangent = np.gradient(a, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    d = b - a
    along = np.abs(np.einsum("ij,ij->i", d, tangent))
    across = np.abs(tangent[:, 0] * d[:, 1] - tangent[:, 1] * d[:, 0])
    length = geom.cumulative_length(a)[-1]
    if across.max() > SHARE_TOLERANCE or along.max() > min(SNAP_TOLERANCE, length / 4.0):
        return None
    return (a + b) / 2.0


def _plan_lines(
    segment_map: SegmentMap, lanes: Mapping[str, Segment], subtypes: Mapping[str, str]
) -> tuple[_Plan, list[tuple[str, str]]]:
    """The bound lines (neighbours share one) and the neighbour pairs that share none."""
    lines: list[_Line] = []
    bounds: dict[str, list[int]] = {sid: [-1, -1] for sid in lanes}
    unshared: list[tuple[str, str]] = []
    for lo, neighbour in segment_map.left.items():
        hi = neighbour.segment
        if lo not in lanes or hi not in lanes:
            continue
        back = segment_map.right.get(hi)
        to_right = back is not None and back.segment == lo and back.can_change
        tags = _shared_tags(subtypes[lo], subtypes[hi], neighbour.can_change, to_right)
        xy = _shared_xy(_coords(lanes[lo].left), _coords(lanes[hi].right))
        if xy is None:
            unshared.append((lo, hi))
            continue  # both get outer lines below, with this marking's tags
        bounds[lo][0] = bounds[hi][1] = len(lines)
        lines.append(_Line(xy, tags, lanes[lo].has("junction")))
    for sid, seg in lanes.items():
        for side, geometry in ((0, seg.left), (1, seg.right)):
            if bounds[sid][side] < 0:
                bounds[sid][side] = len(lines)
                lines.append(_Line(_coords(geometry), _outer_tags(seg), seg.has("junction")))
    return _Plan(lines, bounds), unshared


def _snap(plan: _Plan, links: Sequence[tuple[str, str]]) -> list[tuple[str, str]]:
    """Merge the end points of linked lanelets, best-aligned first; return unlinked pairs."""
    bounds = plan.bounds
    candidates = [[(2 * bounds[a][i] + 1, 2 * bounds[b][i]) for i in (0, 1)] for a, b in links]
    gaps = [_gap(plan, pairs) for pairs in candidates]
    unlinked = []
    for k in np.argsort(gaps, kind="stable"):
        pairs = candidates[k]
        if gaps[k] <= SNAP_TOLERANCE and _can_link(plan.points, pairs):
            for s, t in pairs:
                plan.points.union(s, t)
        else:
            unlinked.append(links[k])
    return unlinked


def _gap(plan: _Plan, pairs: list[tuple[int, int]]) -> float:
    """Largest end-point distance [m] of a link; infinite when crossing the points over
    (left to right and right to left) would be shorter (a U-turn over a skipped stub)."""
    (l1, l2), (r1, r2) = pairs
    xy = plan.end_xy
    straight = np.hypot(*(xy[l1] - xy[l2])), np.hypot(*(xy[r1] - xy[r2]))
    crossed = np.hypot(*(xy[l1] - xy[r2])), np.hypot(*(xy[r1] - xy[l2]))
    return float(max(straight)) if sum(straight) <= sum(crossed) else math.inf


def _can_link(points: _Points, pairs: list[tuple[int, int]]) -> bool:
    """Merging both end-point pairs leaves every lanelet end with two distinct points."""
    (l1, l2), (r1, r2) = pairs
    if any(points.conflict(s, t) for s, t in pairs):
        return False
    return not {points.find(l1), points.find(l2)} & {points.find(r1), points.find(r2)}


# --- lanelet2's load-time orientation check ------------------------------------------------


def _is_left(a: Sequence[float], b: Sequence[float], p: Sequence[float]) -> bool:
    return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) > 0


def _side(line: Sequence[Sequence[float]], p: Sequence[float], i: int, t: float) -> bool:
    """lanelet2's side of ``p`` (True: left) seen from segment ``i`` (projection at ``t``)."""
    left = _is_left(line[i], line[i + 1], p)
    if t >= 1.0 and i + 2 < len(line):  # nearest at a vertex: lanelet2's corner rule
        c = line[i + 2]
        if left != _is_left(line[i + 1], c, p) and left == _is_left(line[i], line[i + 1], c):
            left = not left
    return left


def _signed_distance(line: np.ndarray, p: np.ndarray) -> float:
    """lanelet2's ``geometry::signedDistance`` of ``p`` to ``line`` (positive: left) [m].

    0 when segments of another side are within :data:`TIE_DISTANCE` of the nearest one.
    """
    pts, (px, py) = line.tolist(), p.tolist()
    if len(pts) == 1:
        return math.hypot(px - pts[0][0], py - pts[0][1])
    dist, ts = [], []
    for (ax, ay), (bx, by) in itertools.pairwise(pts):
        dx, dy = bx - ax, by - ay
        norm = dx * dx + dy * dy
        t = min(max(((px - ax) * dx + (py - ay) * dy) / norm, 0.0), 1.0) if norm > 0 else 0.0
        dist.append(math.hypot(px - ax - t * dx, py - ay - t * dy))
        ts.append(t)
    i = dist.index(min(dist))
    left = _side(pts, (px, py), i, ts[i])
    near = [j for j, d in enumerate(dist) if d <= dist[i] + TIE_DISTANCE and j not in (i, i + 1)]
    if any(_side(pts, (px, py), j, ts[j]) != left for j in near):
        return 0.0
    return dist[i] if left else -dist[i]


def _middle(line: np.ndarray) -> np.ndarray:
    return line[len(line) // 2] if len(line) > 2 else (line[0] + line[-1]) / 2.0


def _aligned(left: np.ndarray, right: np.ndarray) -> bool:
    """True when lanelet2's loader (``geometry::align``) keeps both bounds as written."""
    if len(left) > 1 and _signed_distance(left, _middle(right)) > -ALIGN_MARGIN:
        return False
    return len(right) <= 1 or _signed_distance(right, _middle(left)) >= ALIGN_MARGIN


def _misaligned(plan: _Plan, ids: Iterable[str]) -> set[str]:
    plan.refresh()
    return {
        sid
        for sid in ids
        if not _aligned(plan.line_xy(plan.bounds[sid][0]), plan.line_xy(plan.bounds[sid][1]))
    }


def _align(plan: _Plan, passes: int = 3) -> list[str]:
    """Reshape junction lanelets that lanelet2's loader would re-orient; return the rest.

    Per failing lanelet the first fix that works: drop the interior points of one or both
    bounds, or shrink a bound shorter than :data:`COLLAPSE_LENGTH` to a single point.
    Later passes recheck only the lanelets the fixes touched.
    """
    users: dict[int, list[str]] = {}
    for sid, bound in plan.bounds.items():
        for k in bound:
            users.setdefault(k, []).append(sid)
    bad = _misaligned(plan, plan.bounds)
    for _ in range(passes):
        changed = {k for sid in sorted(bad) for k in _fix(plan, plan.bounds[sid])}
        if not changed:
            break
        touched = _touched(plan, changed, users)
        bad = (bad - touched) | _misaligned(plan, touched)
    return sorted(bad)


def _touched(plan: _Plan, changed: set[int], users: Mapping[int, list[str]]) -> set[str]:
    """Lanelets using a changed line or a line ending in a point that moved."""
    roots = plan.roots()
    moved = set(roots[[2 * k for k in changed] + [2 * k + 1 for k in changed]].tolist())
    hit = np.flatnonzero(np.isin(roots, list(moved))) // 2
    return {sid for k in {*changed, *hit.tolist()} for sid in users.get(k, ())}


_TRIALS = (
    ("straight",),
    ("", "straight"),
    ("straight", "straight"),
    ("single",),
    ("", "single"),
    ("single", "straight"),
    ("straight", "single"),
)


def _fix(plan: _Plan, bound: Sequence[int]) -> set[int]:
    """Apply the first reshaping of junction lines that makes the lanelet pass; return the
    changed lines."""
    for trial in _TRIALS:
        changes = {k: c for k, c in zip(bound, trial, strict=False) if c}
        if not all(_applicable(plan, k, c) for k, c in changes.items()):
            continue
        if _aligned(*(plan.line_xy(k, changes.get(k)) for k in bound)):
            for k, change in changes.items():
                _apply(plan, k, change)
            return set(changes)
    return set()


def _applicable(plan: _Plan, k: int, change: str) -> bool:
    line = plan.lines[k]
    if not line.junction or line.single:
        return False
    if change == "straight":
        return len(line.xy) > 2
    start, end = plan.ends(k)
    short = float(np.hypot(*(end - start))) < COLLAPSE_LENGTH
    return short and not plan.points.conflict(2 * k, 2 * k + 1)


def _apply(plan: _Plan, k: int, change: str) -> None:
    if change == "straight":
        plan.lines[k].xy = plan.lines[k].xy[[0, -1]]
    else:
        plan.points.union(2 * k, 2 * k + 1)
        plan.lines[k].single = True


def _point_table(plan: _Plan) -> tuple[np.ndarray, list[list[int]]]:
    """All distinct point positions (net XY) and, per line, its point indices."""
    plan.refresh()
    roots = np.unique(plan.roots()).tolist()
    index = {root: i for i, root in enumerate(roots)}
    table = list(plan.pos[roots])
    refs = []
    find = plan.points.find
    for k, line in enumerate(plan.lines):
        if line.single:
            refs.append([index[find(2 * k)]])
            continue
        inner = list(range(len(table), len(table) + len(line.xy) - 2))
        table.extend(line.xy[1:-1])
        refs.append([index[find(2 * k)], *inner, index[find(2 * k + 1)]])
    return np.asarray(table, dtype=float).reshape(-1, 2), refs


# --- lanelet2 objects ----------------------------------------------------------------------


class _Frame:
    """Net XY [m] → lanelet2 local XY [m] for a ``UtmProjector`` at ``origin``."""

    def __init__(self, segment_map: SegmentMap) -> None:
        from lanelet2.io import Origin
        from lanelet2.projection import UtmProjector

        self.projection = segment_map.projection
        if self.projection is None:
            self.origin = DEFAULT_ORIGIN
        else:
            xmin, ymin, xmax, ymax = segment_map.bounds
            centre = [[(xmin + xmax) / 2.0, (ymin + ymax) / 2.0]]
            lon, lat = self.projection.to_lonlat(centre)[0]
            self.origin = (float(lat), float(lon))
        self.projector = UtmProjector(Origin(*self.origin))

    def to_local(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) net XY [m] → (N, 2) local XY [m]."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if self.projection is None or len(xy) == 0:
            return xy
        from lanelet2.core import GPSPoint

        forward = self.projector.forward
        local = [forward(GPSPoint(lat, lon)) for lon, lat in self.projection.to_lonlat(xy)]
        return np.array([(p.x, p.y) for p in local], dtype=float)


class _Builder:
    """Creates lanelet2 primitives with consecutive ids (points, lines, lanelets, areas)."""

    def __init__(self, frame: _Frame) -> None:
        import lanelet2.core as core

        self.core = core
        self.frame = frame
        self.map = core.LaneletMap()
        self.next_id = 1
        self.n_lines = 0
        self.n_points = 0

    def new_id(self) -> int:
        self.next_id += 1
        return self.next_id - 1

    def points(self, xy: np.ndarray) -> list:
        self.n_points += len(xy)
        point = self.core.Point3d
        return [point(self.new_id(), x, y, 0.0) for x, y in self.frame.to_local(xy)]

    def line(self, pts: list, tags: Mapping[str, str]):
        self.n_lines += 1
        return self.core.LineString3d(self.new_id(), pts, self.core.AttributeMap(dict(tags)))

    def lanelet(self, left, right, tags: Mapping[str, str]) -> int:
        lanelet = self.core.Lanelet(self.new_id(), left, right, self.core.AttributeMap(dict(tags)))
        self.map.add(lanelet)
        return lanelet.id

    def area(self, polygon: Polygon, tags: Mapping[str, str]) -> int:
        poly = orient(polygon, sign=-1.0)  # lanelet2: outer ring clockwise, holes ccw
        outer = self.ring(poly.exterior.coords)
        inner = [[self.ring(ring.coords)] for ring in poly.interiors]
        area = self.core.Area(self.new_id(), [outer], inner, self.core.AttributeMap(dict(tags)))
        self.map.add(area)
        return area.id

    def ring(self, coords) -> object:
        """A closed line (the loader needs the first point repeated at the end)."""
        pts = self.points(np.asarray(coords, dtype=float)[:-1, :2])
        return self.line([*pts, pts[0]], {"type": "virtual"})


def _largest_part(polygon: Polygon | MultiPolygon) -> Polygon | None:
    parts = list(polygon.geoms) if isinstance(polygon, MultiPolygon) else [polygon]
    parts = [p for p in parts if not p.is_empty and p.area > 0 and len(p.exterior.coords) >= 4]
    return max(parts, key=lambda p: p.area) if parts else None


def _select(
    segment_map: SegmentMap, include_off_road: bool
) -> tuple[dict[str, Segment], list[Segment]]:
    """Lane segments for lanelets, and segments for areas."""
    lanes, areas = {}, []
    for seg in segment_map:
        if seg.kind == "lane" and not is_walking_area(seg):
            lanes[seg.id] = seg
        elif seg.kind != "off_road" or include_off_road:
            areas.append(seg)
    return lanes, areas


def _write_lanelets(
    builder: _Builder, lanes: Mapping[str, Segment], segment_map: SegmentMap
) -> tuple[dict[str, int], dict[str, tuple]]:
    """Add the lanelets; return segment id → lanelet id and the topology diagnostics."""
    subtypes = {sid: lanelet_subtype(seg) for sid, seg in lanes.items()}
    plan, unshared = _plan_lines(segment_map, lanes, subtypes)
    links = [
        (a, b)
        for a, succ in segment_map.successors.items()
        if a in lanes
        for b in succ
        if b in lanes
    ]
    unlinked = _snap(plan, links)
    misaligned = _align(plan)
    table, refs = _point_table(plan)
    objects = builder.points(table)
    pairs = zip(refs, plan.lines, strict=True)
    ls = [builder.line([objects[i] for i in ref], line.tags) for ref, line in pairs]
    ids = {
        sid: builder.lanelet(ls[left], ls[right], _lanelet_tags(lanes[sid], subtypes[sid]))
        for sid, (left, right) in plan.bounds.items()
    }
    diagnostics = {
        "unlinked": tuple(unlinked),
        "unshared": tuple(unshared),
        "misaligned": tuple(misaligned),
    }
    return ids, diagnostics


def _write_areas(builder: _Builder, areas: Iterable[Segment]) -> dict[str, int]:
    ids = {}
    for seg in areas:
        polygon = _largest_part(seg.polygon)
        if polygon is None:
            log.debug("%s: empty polygon, no area", seg.id)
            continue
        ids[seg.id] = builder.area(polygon, _area_tags(seg))
    return ids


def export_lanelet2(
    segment_map: SegmentMap, path: str | Path, include_off_road: bool = True
) -> Lanelet2Export:
    """Write ``segment_map`` as a Lanelet2 map (rules in the module docstring).

    Parameters
    ----------
    segment_map
        The map to export.
    path
        Output file; must end with ``.osm``.
    include_off_road
        Also write the ``off_road`` strips as ``freespace`` areas.

    Returns
    -------
    Lanelet2Export
        Counts, the projector origin (lat, lon) [deg], the segment → lanelet2 id mappings and
        the topology that could not be mapped.

    Raises
    ------
    InputError
        ``path`` does not end with ``.osm``.
    ToolError
        lanelet2 reported errors while writing.
    """
    import lanelet2.io

    start = time.perf_counter()
    path = Path(path)
    if path.suffix != ".osm":
        raise InputError(f"{path}: a lanelet2 map must be written as .osm")
    lanes, areas = _select(segment_map, include_off_road)
    frame = _Frame(segment_map)
    builder = _Builder(frame)
    lanelet_ids, diagnostics = _write_lanelets(builder, lanes, segment_map)
    area_ids = _write_areas(builder, areas)
    errors = lanelet2.io.writeRobust(str(path), builder.map, frame.projector)
    if errors:
        raise ToolError(f"{path}: lanelet2 could not write the map: {' | '.join(errors)}")
    seconds = time.perf_counter() - start
    log.info(
        "%s: %d lanelets, %d areas in %.2f s; unlinked %d, unshared %d, misaligned %d",
        path,
        len(lanelet_ids),
        len(area_ids),
        seconds,
        *(len(v) for v in diagnostics.values()),
    )
    return Lanelet2Export(
        path=path,
        n_lanelets=len(lanelet_ids),
        n_areas=len(area_ids),
        n_line_strings=builder.n_lines,
        n_points=builder.n_points,
        origin=frame.origin,
        projected=frame.projection is not None,
        lanelet_ids=MappingProxyType(lanelet_ids),
        area_ids=MappingProxyType(area_ids),
        seconds=seconds,
        **diagnostics,
    )
