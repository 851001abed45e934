"""The scene around the obstacles over time: an FCD-like record of the vehicles near each
obstacle (``fcd.parquet``), for the report's pictures of the blockage.

Every :data:`PERIOD` s from :data:`MARGIN` s before an obstacle appears to :data:`MARGIN` s
after it leaves (the run's end for one that stays), the vehicles within :data:`RADIUS` m of its
centre: their centre, heading, speed and size. SUMO collects them through a context
subscription on the obstacle's lane (opened for the window only), so the record costs no call
per vehicle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from dcpp_sumo.cosim.session import SumoSession
from dcpp_sumo.network.segments import SegmentMap

PERIOD = 0.5
"""Sampling period [s]."""
MARGIN = 30.0
"""Recorded before the obstacle appears and after it leaves [s]."""
RADIUS = 60.0
"""Vehicles within this distance [m] of an obstacle's centre are recorded."""
COLUMNS = ("time", "vehicle", "x", "y", "yaw", "speed", "length", "width", "obstacle")
"""``fcd.parquet``: time [s], vehicle id, centre x, y [m, net XY], yaw [rad, counter-clockwise
from east], speed [m/s], length, width [m], the nearest obstacle's id."""


@dataclass
class _Watch:
    obstacle: str
    lane: str
    centre: tuple[float, float]
    begin: float  # [s] the window
    end: float
    open: bool = False


@dataclass
class SceneRecorder:
    """Collects :data:`COLUMNS` rows; call :meth:`sample` after every step."""

    watches: list[_Watch]
    rows: list[tuple] = field(default_factory=list)
    _next: float = -math.inf

    @classmethod
    def for_obstacles(
        cls, segment_map: SegmentMap, obstacles: Sequence, end: float
    ) -> SceneRecorder:
        """A recorder for ``obstacles`` (``ObstacleSpec``: lane, pos, length, begin, ``end``
        (None: until the run's ``end`` [s]))."""
        watches = []
        for o in obstacles:
            seg = segment_map.segments.get(o.lane)
            if seg is None:
                continue
            p = seg.centerline.interpolate(max(o.pos - o.length / 2.0, 0.0))
            until = end if o.end is None else min(o.end + MARGIN, end)
            watches.append(_Watch(o.id, o.lane, (p.x, p.y), o.begin - MARGIN, until))
        return cls(watches)

    def sample(self, session: SumoSession, now: float) -> None:
        """Open and close the subscriptions of the windows; record every :data:`PERIOD`."""
        for w in self.watches:
            if not w.open and w.begin <= now < w.end:
                session.watch_lane(w.lane, RADIUS)
                w.open = True
            elif w.open and now >= w.end:
                session.unwatch_lane(w.lane, RADIUS)
                w.open = False
        if now < self._next - 1e-9:
            return
        self._next = now + PERIOD
        seen: dict[str, tuple] = {}
        for w in self.watches:
            if not w.open:
                continue
            for vid, x, y, angle, speed, length, width in session.around_lane(w.lane):
                yaw = math.radians(90.0 - angle)  # SUMO: degrees clockwise from north
                cx, cy = x - math.cos(yaw) * length / 2.0, y - math.sin(yaw) * length / 2.0
                d = math.hypot(cx - w.centre[0], cy - w.centre[1])
                if d <= RADIUS and (vid not in seen or d < seen[vid][0]):
                    seen[vid] = (d, (round(now, 3), vid, cx, cy, yaw, speed, length, width,
                                     w.obstacle))  # fmt: skip
        self.rows.extend(row for _, row in sorted(seen.values(), key=lambda item: item[1][1]))
