"""An independent geometric safety check of the automated ego (pure: shapely and numpy).

SUMO's collision check is lane-based: once the ego is placed by ``moveToXY`` (off its lane's
centre, across lanes, angled), it misses overlaps and reports some that are not there. While the
ego is assisted, the runner gives :class:`ClearanceLog` the ego and the road users around it
every step; it keeps the minimum distance between the ego's footprint and theirs and the
contact episodes (distance 0), and :func:`merge_contacts` joins them with SUMO's own collision
records so that a contact both saw counts once.

Road users are rows ``x, y, angle, length, width`` as libsumo gives them: the front bumper's
centre [m] and SUMO's angle [deg, clockwise from north].
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely

CONTACT_GAP = 1.0
"""Contact times [s] with the same road user closer than this are one contact (SUMO reports
an overlap again every step; a geometric episode may flicker at the step it begins)."""


def _corners(x: float, y: float, angle: float, length: float, width: float) -> list:
    """The four corners [m] of a footprint (SUMO's front-bumper position and angle)."""
    yaw = math.radians(90.0 - angle)
    c, s = math.cos(yaw), math.sin(yaw)
    bx, by = x - length * c, y - length * s  # the rear bumper's centre
    hx, hy = -s * width / 2.0, c * width / 2.0  # half the width, to the left
    return [(x + hx, y + hy), (bx + hx, by + hy), (bx - hx, by - hy), (x - hx, y - hy)]


def footprints(rows: Sequence[Sequence[float]]) -> np.ndarray:
    """Rectangles [m] of road users, one per row ``x, y`` [m, SUMO's front-bumper position],
    ``angle`` [deg, SUMO's: clockwise from north], ``length``, ``width`` [m]; an array of
    shapely polygons."""
    corners = [_corners(*map(float, row)) for row in rows]
    return shapely.polygons(np.array(corners, dtype=float).reshape(-1, 4, 2))


def _circle(x: float, y: float, angle: float, length: float, width: float):
    """Centre [m] and radius [m] of the circle around a footprint."""
    yaw = math.radians(90.0 - angle)
    return (x - length / 2.0 * math.cos(yaw), y - length / 2.0 * math.sin(yaw),
            math.hypot(length, width) / 2.0)  # fmt: skip


def lower_bounds(ego: Sequence[float], rows: Sequence[Sequence[float]]) -> list[float]:
    """A lower bound [m] of each :func:`distances` value (centre distance less the two half
    diagonals, at least 0): cheap, no polygons."""
    ex, ey, er = _circle(*map(float, ego))
    out = []
    for row in rows:
        cx, cy, r = _circle(*map(float, row))
        out.append(max(math.hypot(cx - ex, cy - ey) - r - er, 0.0))
    return out


def distances(ego: Sequence[float], rows: Sequence[Sequence[float]]) -> np.ndarray:
    """Distance [m] between the footprint of ``ego`` and those of ``rows`` (rows as in
    :func:`footprints`; 0 where they touch or overlap), by shapely."""
    if not len(rows):
        return np.zeros(0)
    prints = footprints([ego, *rows])
    return shapely.distance(prints[0], prints[1:])


@dataclass(frozen=True)
class Contact:
    """The ego touched or overlapped road user ``other`` from ``begin`` to ``end`` [s].

    ``seen_by``: "geometric", "sumo" or both; ``clearance_m``: the smallest distance [m]
    between the real footprints around that time (0 for a geometric contact; for one only
    SUMO reported while the check ran, what the check measured; None when it did not run
    then, or measured more than :data:`NEAR`); ``counted``: in ``traffic.ego_collisions``
    (:func:`merge_contacts`)."""

    other: str
    begin: float
    end: float
    seen_by: frozenset[str]
    clearance_m: float | None = None
    counted: bool = True

    def as_dict(self) -> dict:
        return {"other": self.other, "begin": round(self.begin, 3), "end": round(self.end, 3),
                "seen_by": "+".join(sorted(self.seen_by)),
                "clearance_m": None if self.clearance_m is None else round(self.clearance_m, 3),
                "counted": self.counted}  # fmt: skip


NEAR = 5.0
"""Distances [m] below this are kept (road user, time) to judge SUMO's collision records."""


@dataclass
class ClearanceLog:
    """Minimum clearance and contact episodes of the ego, fed once per checked step; the spans
    of time it was checked and the distances below :data:`NEAR`."""

    min_clearance: float | None = None
    min_clearance_to: str | None = None
    min_clearance_at: float | None = None
    steps: int = 0
    contacts: list[Contact] = field(default_factory=list)
    coverage: list[list[float]] = field(default_factory=list)  # [first, last] checked step [s]
    near: dict[str, list[tuple[float, float]]] = field(default_factory=dict)
    _open: dict[str, tuple[float, float]] = field(default_factory=dict)  # id → (begin, last)
    _checking: bool = False

    def update(self, now: float, ego: Sequence[float], others: Sequence[str],
               rows: Sequence[Sequence[float]]) -> list[float]:  # fmt: skip
        """Distances [m] from the ego (``x, y, angle, length, width`` as in :func:`footprints`)
        to the road users ``others`` (``rows``, one each) at time ``now`` [s]; keeps the
        minimum, the distances below :data:`NEAR` and the contact episodes (distance 0:
        touching or overlapping). Exact (:func:`distances`) for the road users that can change
        these (their :func:`lower_bounds` below :data:`NEAR` or the minimum so far); the others
        get their lower bound (no polygons for them: most steps need none)."""
        self.steps += 1
        if self._checking:
            self.coverage[-1][1] = now
        else:
            self.coverage.append([now, now])
            self._checking = True
        dist = lower_bounds(ego, rows)
        low = self.min_clearance
        limit = NEAR if low is None else max(NEAR, low)
        exact = [i for i, d in enumerate(dist) if d < limit]
        if low is None and dist:  # no minimum yet: whoever may be the nearest, exactly
            self._measure(ego, rows, dist, exact)
            nearest = min((dist[i] for i in exact), default=math.inf)
            more = [i for i, d in enumerate(dist) if d < nearest and i not in exact]
            exact += self._measure(ego, rows, dist, more if exact else range(len(dist)))
        else:
            self._measure(ego, rows, dist, exact)
        if exact:
            i = min(exact, key=dist.__getitem__)
            if low is None or dist[i] < low:
                self.min_clearance = dist[i]
                self.min_clearance_to, self.min_clearance_at = others[i], now
        for i in exact:
            if dist[i] < NEAR:
                self.near.setdefault(others[i], []).append((now, dist[i]))
        touching = {others[i] for i in exact if dist[i] <= 0.0}
        for other in list(self._open):
            if other not in touching:
                self._end(other)
        for other in touching:
            begin, _ = self._open.get(other, (now, now))
            self._open[other] = (begin, now)
        return dist

    @staticmethod
    def _measure(ego, rows, dist: list[float], which) -> list[int]:
        """Replace the lower bounds of ``which`` in ``dist`` by the exact distances."""
        which = list(which)
        for i, d in zip(which, distances(ego, [rows[i] for i in which]).tolist(), strict=True):
            dist[i] = d
        return which

    def pause(self) -> None:
        """The check stops (the ego is not assisted any more): open contacts end."""
        for other in list(self._open):
            self._end(other)
        self._checking = False

    def _end(self, other: str) -> None:
        begin, last = self._open.pop(other)
        self.contacts.append(Contact(other, begin, last, frozenset({"geometric"}), 0.0))

    def checked(self, t: float) -> bool:
        """True when the check ran at time ``t`` [s]."""
        return any(a - 1e-6 <= t <= b + 1e-6 for a, b in self.coverage)

    def clearance_to(self, other: str, begin: float, end: float) -> float | None:
        """The smallest distance [m] to ``other`` measured from ``begin`` to ``end`` [s] (None:
        none below :data:`NEAR`)."""
        found = [d for t, d in self.near.get(other, ()) if begin - 1e-6 <= t <= end + 1e-6]
        return min(found) if found else None


def merge_contacts(log: ClearanceLog, sumo: Iterable[tuple[float, str]],
                   gap: float = CONTACT_GAP) -> list[Contact]:  # fmt: skip
    """The ego's distinct contacts, sorted by time.

    The geometric episodes of ``log`` and SUMO's collision records ``(time [s], other id)``
    with the same road user are joined where they overlap or are less than ``gap`` [s] apart:
    a contact both saw, or that SUMO reported every step, is one contact. Counted
    (``traffic.ego_collisions``): every contact the geometric check saw, and every one SUMO
    reported at a time the check did not run (the ego on its lane, driven by SUMO). Not
    counted: a contact only SUMO reported while the check ran and measured the real footprints
    apart (SUMO's boxes are lane-aligned: an angled ego beside a car can overlap its box).
    """
    spans: dict[str, list[Contact]] = {}
    for c in log.contacts:
        spans.setdefault(c.other, []).append(c)
    for t, other in sumo:
        spans.setdefault(other, []).append(Contact(other, t, t, frozenset({"sumo"})))
    out: list[Contact] = []
    for other, items in spans.items():
        items.sort(key=lambda c: (c.begin, c.end))
        merged = [items[0]]
        for c in items[1:]:
            last = merged[-1]
            if c.begin - last.end < gap:
                clearance = 0.0 if "geometric" in last.seen_by | c.seen_by else None
                merged[-1] = Contact(other, last.begin, max(last.end, c.end),
                                     last.seen_by | c.seen_by, clearance)  # fmt: skip
            else:
                merged.append(c)
        out += [_judged(log, c) for c in merged]
    return sorted(out, key=lambda c: (c.begin, c.other))


def _judged(log: ClearanceLog, c: Contact) -> Contact:
    if "geometric" in c.seen_by:
        return c
    if not (log.checked(c.begin) and log.checked(c.end)):
        return c  # SUMO's record outside the check: it counts
    return Contact(c.other, c.begin, c.end, c.seen_by, log.clearance_to(c.other, c.begin, c.end),
                   counted=False)  # fmt: skip
