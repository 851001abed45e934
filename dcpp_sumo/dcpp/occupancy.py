"""The local occupancy grid around the ego, the obstacle and the target.

Cells are ``resolution`` metres square; row ``r``, column ``c`` cover net XY
``[x0 + c*res, x0 + (c+1)*res) × [y0 + r*res, y0 + (r+1)*res)``. Polygons are rasterised with
Pillow (C code, no Python loop per cell). Layers: ``free_nominal`` (nominal segments), one
``free[parameter]`` per O+ area parameter, and ``blocked`` (obstacles with a longitudinal
buffer, other road users with a margin). ``clearance`` turns a mask of allowed cells into the
distance [m] from every cell to the nearest cell that is not allowed (scipy's exact Euclidean
distance transform), which the planner's validity check reads.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import shapely
from PIL import Image, ImageDraw
from scipy import ndimage
from shapely import affinity
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from dcpp_sumo.dcpp.drivable import OBSTACLE_BUFFER, DrivableArea
from dcpp_sumo.dcpp.odd import AREA_PARAMETERS

DEFAULT_RESOLUTION = 0.2
"""Cell size [m]."""
ROAD_USER_MARGIN = 0.3
"""Margin around other road users' footprints [m]."""


@dataclass(frozen=True)
class GridFrame:
    """Placement of a grid in net XY: lower-left corner [m], cell size [m], (rows, cols)."""

    x0: float
    y0: float
    resolution: float
    shape: tuple[int, int]

    @classmethod
    def around(cls, bounds: tuple[float, float, float, float], resolution: float) -> GridFrame:
        """The grid covering ``bounds`` (x0, y0, x1, y1) [m]."""
        x0, y0, x1, y1 = bounds
        cols = max(1, math.ceil((x1 - x0) / resolution))
        rows = max(1, math.ceil((y1 - y0) / resolution))
        return cls(x0, y0, resolution, (rows, cols))

    def cells(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Row and column of points [m] (may be outside the grid)."""
        col = np.floor((np.asarray(x) - self.x0) / self.resolution).astype(int)
        row = np.floor((np.asarray(y) - self.y0) / self.resolution).astype(int)
        return row, col

    def rasterize(self, geometries: Iterable[BaseGeometry]) -> np.ndarray:
        """Boolean mask of the cells whose centre lies in any of the (multi)polygons."""
        rows, cols = self.shape
        image = Image.new("1", (cols, rows), 0)
        draw = ImageDraw.Draw(image)
        for geometry in geometries:
            for poly in _polygons(geometry):
                draw.polygon(self._pixels(poly.exterior.coords), fill=1)
                for hole in poly.interiors:
                    draw.polygon(self._pixels(hole.coords), fill=0)
        return np.asarray(image, dtype=bool)

    def _pixels(self, coords) -> list[tuple[float, float]]:
        xy = np.asarray(coords)[:, :2]
        px = (xy[:, 0] - self.x0) / self.resolution - 0.5  # PIL: pixel centres at integers
        py = (xy[:, 1] - self.y0) / self.resolution - 0.5
        return list(zip(px.tolist(), py.tolist(), strict=True))


def _polygons(geometry: BaseGeometry) -> list[Polygon]:
    if isinstance(geometry, Polygon):
        return [] if geometry.is_empty else [geometry]
    if isinstance(geometry, MultiPolygon):
        return list(geometry.geoms)
    return [g for g in getattr(geometry, "geoms", []) if isinstance(g, Polygon)]


def longitudinal_buffer(polygon: Polygon, distance: float = OBSTACLE_BUFFER) -> Polygon:
    """``polygon`` stretched by ``distance`` [m] forward and backward along its long axis."""
    rect = np.asarray(polygon.minimum_rotated_rectangle.exterior.coords)[:4]
    sides = rect[1:] - rect[:-1]
    axis = sides[int(np.argmax(np.linalg.norm(sides, axis=1)))]
    unit = axis / max(np.linalg.norm(axis), 1e-9)
    ahead = affinity.translate(polygon, *(unit * distance))
    behind = affinity.translate(polygon, *(-unit * distance))
    return shapely.union_all([polygon, ahead, behind]).convex_hull


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """The grid layers; every mask has ``frame.shape``."""

    frame: GridFrame
    free_nominal: np.ndarray
    free: Mapping[str, np.ndarray]
    blocked: np.ndarray
    blocked_geometry: BaseGeometry

    def clearance(self, allowed: np.ndarray, keep_free: Iterable[BaseGeometry] = ()) -> np.ndarray:
        """Distance [m] from each cell centre to the nearest cell not allowed (0 outside).

        ``keep_free``: areas that count as free whatever the layers say (the ego's own
        footprint where it stands). Cells outside the grid count as not allowed; the value is
        lowered by half a cell diagonal so that it never overstates the true distance.
        """
        mask = allowed & ~self.blocked
        keep = list(keep_free)
        if keep:
            mask |= self.frame.rasterize(keep)
        mask = np.pad(mask, 1, constant_values=False)
        dist = ndimage.distance_transform_edt(mask)[1:-1, 1:-1] * self.frame.resolution
        return np.maximum(dist - self.frame.resolution * math.sqrt(0.5), 0.0)


def build_occupancy(
    area: DrivableArea,
    window: BaseGeometry,
    resolution: float = DEFAULT_RESOLUTION,
    road_users: Iterable[BaseGeometry] = (),
    road_user_margin: float = ROAD_USER_MARGIN,
) -> OccupancyGrid:
    """Rasterise the drivable area, obstacles and road users inside ``window``.

    Obstacles get :data:`~dcpp_sumo.dcpp.drivable.OBSTACLE_BUFFER` in front and behind (SUMO's
    lane-aligned collision check needs it); road users get ``road_user_margin`` around.
    """
    frame = GridFrame.around(window.bounds, resolution)
    segments = [s for s in area.segment_map.query(window) if area.usable(s.id)]
    nominal = [s.polygon for s in segments if s.id in area.nominal]
    free = {
        p: frame.rasterize(s.polygon for s in segments if p in area.params[s.id])
        for p in AREA_PARAMETERS
        if area.profile.allows(p)
    }
    blockers = [longitudinal_buffer(o.polygon) for o in area.overlay.obstacles]
    blockers += [g.buffer(road_user_margin) for g in road_users]
    return OccupancyGrid(
        frame=frame,
        free_nominal=frame.rasterize(nominal),
        free=MappingProxyType(free),
        blocked=frame.rasterize(blockers),
        blocked_geometry=shapely.union_all(blockers) if blockers else Polygon(),
    )
