"""The geometry of the Lanelet2 export, in net XY: the bound lines (neighbours share one),
the end points merged between successors, and the reshaping of junction bounds that
lanelet2's loader would otherwise re-orient (its ``geometry::align`` check, reproduced here).
Rules in :mod:`dcpp_sumo.network.lanelet2_export`."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from shapely.geometry import LineString

from dcpp_sumo.network import geometry as geom
from dcpp_sumo.network.lanelet2_tags import outer_tags, shared_tags
from dcpp_sumo.network.segments import Segment, SegmentMap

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


# --- geometry plan: lines, merged end points -----------------------------------------------


@dataclass
class BoundLine:
    """A bound line in net XY: (N, 2) coordinates [m], tags, and whether it is on a junction.

    ``single``: the line was shrunk to one point (its end points are merged).
    """

    xy: np.ndarray
    tags: dict[str, str]
    junction: bool
    single: bool = False


class EndPoints:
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
class LinePlan:
    """Lines, per lane id its [left, right] line indices, and the merged end points."""

    lines: list[BoundLine]
    bounds: dict[str, list[int]]
    points: EndPoints = field(init=False)
    end_xy: np.ndarray = field(init=False)
    pos: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.points = EndPoints(len(self.lines))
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


def plan_lines(
    segment_map: SegmentMap, lanes: Mapping[str, Segment], subtypes: Mapping[str, str]
) -> tuple[LinePlan, list[tuple[str, str]]]:
    """The bound lines (neighbours share one) and the neighbour pairs that share none."""
    lines: list[BoundLine] = []
    bounds: dict[str, list[int]] = {sid: [-1, -1] for sid in lanes}
    unshared: list[tuple[str, str]] = []
    for lo, neighbour in segment_map.left.items():
        hi = neighbour.segment
        if lo not in lanes or hi not in lanes:
            continue
        back = segment_map.right.get(hi)
        to_right = back is not None and back.segment == lo and back.can_change
        tags = shared_tags(subtypes[lo], subtypes[hi], neighbour.can_change, to_right)
        xy = _shared_xy(_coords(lanes[lo].left), _coords(lanes[hi].right))
        if xy is None:
            unshared.append((lo, hi))
            continue  # both get outer lines below, with this marking's tags
        bounds[lo][0] = bounds[hi][1] = len(lines)
        lines.append(BoundLine(xy, tags, lanes[lo].has("junction")))
    for sid, seg in lanes.items():
        for side, geometry in ((0, seg.left), (1, seg.right)):
            if bounds[sid][side] < 0:
                bounds[sid][side] = len(lines)
                lines.append(BoundLine(_coords(geometry), outer_tags(seg), seg.has("junction")))
    return LinePlan(lines, bounds), unshared


def snap(plan: LinePlan, links: Sequence[tuple[str, str]]) -> list[tuple[str, str]]:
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


def _gap(plan: LinePlan, pairs: list[tuple[int, int]]) -> float:
    """Largest end-point distance [m] of a link; infinite when crossing the points over
    (left to right and right to left) would be shorter (a U-turn over a skipped stub)."""
    (l1, l2), (r1, r2) = pairs
    xy = plan.end_xy
    straight = np.hypot(*(xy[l1] - xy[l2])), np.hypot(*(xy[r1] - xy[r2]))
    crossed = np.hypot(*(xy[l1] - xy[r2])), np.hypot(*(xy[r1] - xy[l2]))
    return float(max(straight)) if sum(straight) <= sum(crossed) else math.inf


def _can_link(points: EndPoints, pairs: list[tuple[int, int]]) -> bool:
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


def _misaligned(plan: LinePlan, ids: Iterable[str]) -> set[str]:
    plan.refresh()
    return {
        sid
        for sid in ids
        if not _aligned(plan.line_xy(plan.bounds[sid][0]), plan.line_xy(plan.bounds[sid][1]))
    }


def align(plan: LinePlan, passes: int = 3) -> list[str]:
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


def _touched(plan: LinePlan, changed: set[int], users: Mapping[int, list[str]]) -> set[str]:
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


def _fix(plan: LinePlan, bound: Sequence[int]) -> set[int]:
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


def _applicable(plan: LinePlan, k: int, change: str) -> bool:
    line = plan.lines[k]
    if not line.junction or line.single:
        return False
    if change == "straight":
        return len(line.xy) > 2
    start, end = plan.ends(k)
    short = float(np.hypot(*(end - start))) < COLLAPSE_LENGTH
    return short and not plan.points.conflict(2 * k, 2 * k + 1)


def _apply(plan: LinePlan, k: int, change: str) -> None:
    if change == "straight":
        plan.lines[k].xy = plan.lines[k].xy[[0, -1]]
    else:
        plan.points.union(2 * k, 2 * k + 1)
        plan.lines[k].single = True


def point_table(plan: LinePlan) -> tuple[np.ndarray, list[list[int]]]:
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
