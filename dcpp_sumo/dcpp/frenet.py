"""The route's curvilinear (Frenet) frame and lateral profiles in it: a smoothed reference
line along the ego's lanes (arc length, heading, curvature; poses at a lateral offset), and
the quintic Hermite shifts of :mod:`~dcpp_sumo.dcpp.bypass` (zero lateral curvature at every
knot: no heading kink at a join)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.ndimage import gaussian_filter1d
from shapely.geometry import LineString

from dcpp_sumo.network.geometry import cumulative_length, dedupe, steps

REFERENCE_SPACING = 0.25
"""Spacing of the reference line's points [m]."""
SMOOTHING = 1.5
"""Gaussian smoothing of the lane centre lines, standard deviation [m]: removes the heading
kinks at the vertices of SUMO's lane shapes."""
EXTENSION = 15.0
"""The reference line is extended straight beyond both ends by this much [m]."""
QUINTIC_PEAK = 10.0 / math.sqrt(3.0)
"""Peak of the second derivative of the quintic shift of unit height over unit length."""


@dataclass(frozen=True, eq=False)
class ReferenceLine:
    """A smooth polyline: points [m], arc length [m], heading [rad], curvature [1/m]."""

    xy: np.ndarray
    s: np.ndarray
    heading: np.ndarray
    curvature: np.ndarray

    @classmethod
    def from_polyline(cls, points: np.ndarray, sigma: float = SMOOTHING) -> ReferenceLine:
        """Resample ``points`` (N, 2), extend both ends straight, smooth; ValueError when the
        polyline is degenerate."""
        pts = dedupe(np.asarray(points, dtype=float)[:, :2])
        if len(pts) < 2 or cumulative_length(pts)[-1] < 1.0:
            raise ValueError("reference polyline shorter than 1 m")
        pts = _extended(pts, EXTENSION)
        xy = _resampled(pts, REFERENCE_SPACING)
        smooth = gaussian_filter1d(xy, sigma / REFERENCE_SPACING, axis=0, mode="nearest")
        xy = _resampled(smooth, REFERENCE_SPACING)
        s = cumulative_length(xy)
        d = np.gradient(xy, axis=0)
        heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
        curvature = np.gradient(heading) / np.maximum(np.gradient(s), 1e-9)
        return cls(xy, s, heading, curvature)

    @property
    def length(self) -> float:
        return float(self.s[-1])

    @functools.cached_property
    def line(self) -> LineString:
        """The points as one line string (for projections)."""
        return LineString(self.xy)

    def frame(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Points (N, 2), headings and curvatures at arc lengths ``s``."""
        x = np.interp(s, self.s, self.xy[:, 0])
        y = np.interp(s, self.s, self.xy[:, 1])
        return (
            np.column_stack([x, y]),
            np.interp(s, self.s, self.heading),
            np.interp(s, self.s, self.curvature),
        )

    def project(self, x: float, y: float) -> tuple[float, float, float]:
        """Arc length [m], signed lateral offset [m, left positive] and heading there [rad]."""
        s = float(shapely.line_locate_point(self.line, shapely.Point(x, y)))
        (p,), (th,), _ = self.frame(np.array([s]))
        d = -(x - p[0]) * math.sin(th) + (y - p[1]) * math.cos(th)
        return s, float(d), float(th)

    def poses(self, s: np.ndarray, d: np.ndarray, slope: np.ndarray) -> np.ndarray:
        """Centre poses (N, 3) at offsets ``d`` [m] with ``slope`` = dd/ds."""
        p, th, k = self.frame(s)
        normal = np.column_stack([-np.sin(th), np.cos(th)])
        xy = p + d[:, None] * normal
        yaw = th + np.arctan2(slope, 1.0 - k * d)
        return np.column_stack([xy, np.angle(np.exp(1j * yaw))])


def _extended(pts: np.ndarray, distance: float) -> np.ndarray:
    head = pts[0] - _unit(pts[1] - pts[0]) * distance
    tail = pts[-1] + _unit(pts[-1] - pts[-2]) * distance
    return np.vstack([head, pts, tail])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-9)


def _resampled(pts: np.ndarray, spacing: float) -> np.ndarray:
    s = cumulative_length(pts)
    grid = np.linspace(0.0, s[-1], max(2, math.ceil(s[-1] / spacing) + 1))
    return np.column_stack([np.interp(grid, s, pts[:, 0]), np.interp(grid, s, pts[:, 1])])


@dataclass(frozen=True)
class Knot:
    """A point of the lateral profile: arc length [m], offset [m], slope dd/ds."""

    s: float
    d: float
    slope: float = 0.0


def profile(knots: list[Knot], s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Offset and slope at ``s`` of the quintic Hermite pieces between ``knots`` (second
    derivative zero at every knot); constant before the first and after the last."""
    at = np.array([k.s for k in knots])
    offset = np.array([k.d for k in knots])
    rate = np.array([k.slope for k in knots])
    piece = np.searchsorted(at, s, side="right") - 1  # at[piece] <= s < at[piece + 1]
    d = np.where(piece < 0, offset[0], offset[-1])
    slope = np.zeros(len(s))
    inside = (piece >= 0) & (piece < len(knots) - 1)
    if inside.any():
        i = piece[inside]
        h = at[i + 1] - at[i]
        t = (s[inside] - at[i]) / h
        t2 = t * t
        t3 = t2 * t
        t4, t5 = t3 * t, t3 * t2
        h0, h1 = 1 - 10 * t3 + 15 * t4 - 6 * t5, t - 6 * t3 + 8 * t4 - 3 * t5
        h4, h5 = 10 * t3 - 15 * t4 + 6 * t5, -4 * t3 + 7 * t4 - 3 * t5
        g0, g1 = -30 * t2 + 60 * t3 - 30 * t4, 1 - 18 * t2 + 32 * t3 - 15 * t4
        g4, g5 = 30 * t2 - 60 * t3 + 30 * t4, -12 * t2 + 28 * t3 - 15 * t4
        a, b, ma, mb = offset[i], offset[i + 1], h * rate[i], h * rate[i + 1]
        d[inside] = a * h0 + ma * h1 + b * h4 + mb * h5
        slope[inside] = (a * g0 + ma * g1 + b * g4 + mb * g5) / h
    return d, slope


def shift_length(shift: float, curvature: float) -> float:
    """Shortest quintic shift [m] of ``shift`` [m] whose lateral curvature stays ≤ ``curvature``."""
    return max(2.0, math.sqrt(QUINTIC_PEAK * abs(shift) / curvature))


def path_curvature(poses: np.ndarray) -> np.ndarray:
    """Heading change per metre between consecutive poses [1/m]."""
    ds = steps(poses)
    dyaw = np.abs(np.angle(np.exp(1j * np.diff(poses[:, 2]))))
    return dyaw / np.maximum(ds, 1e-6)
