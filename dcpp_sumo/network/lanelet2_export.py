"""Export a :class:`~dcpp_sumo.network.segments.SegmentMap` to a Lanelet2 ``.osm`` map.

The tags are made by :mod:`~dcpp_sumo.network.lanelet2_tags`, the lines and points (and the
tolerances below) by :mod:`~dcpp_sumo.network.lanelet2_geometry`; this module creates the
lanelet2 objects and writes the file.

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

import logging
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.polygon import orient

from dcpp_sumo.errors import InputError, ToolError
from dcpp_sumo.network.lanelet2_geometry import align, plan_lines, point_table, snap
from dcpp_sumo.network.lanelet2_tags import (
    area_tags,
    is_walking_area,
    lanelet_subtype,
    lanelet_tags,
)
from dcpp_sumo.network.segments import Segment, SegmentMap

log = logging.getLogger(__name__)

DEFAULT_ORIGIN = (49.0, 8.4)
"""(lat, lon) [deg] of the lanelet2 origin for nets without projection (local XY = net XY)."""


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
    plan, unshared = plan_lines(segment_map, lanes, subtypes)
    links = [
        (a, b)
        for a, succ in segment_map.successors.items()
        if a in lanes
        for b in succ
        if b in lanes
    ]
    unlinked = snap(plan, links)
    misaligned = align(plan)
    table, refs = point_table(plan)
    objects = builder.points(table)
    pairs = zip(refs, plan.lines, strict=True)
    ls = [builder.line([objects[i] for i in ref], line.tags) for ref, line in pairs]
    ids = {
        sid: builder.lanelet(ls[left], ls[right], lanelet_tags(lanes[sid], subtypes[sid]))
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
        ids[seg.id] = builder.area(polygon, area_tags(seg))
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
