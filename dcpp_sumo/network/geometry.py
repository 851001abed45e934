"""Pure numpy polyline geometry in net coordinates [m]."""

from __future__ import annotations

import numpy as np

MITER_LIMIT = 3.0
"""Largest miter scale at a sharp vertex (as a multiple of the offset distance)."""


def dedupe(points: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """Drop consecutive duplicate points of an (N, 2) polyline."""
    if len(points) < 2:
        return points
    keep = np.ones(len(points), dtype=bool)
    keep[1:] = np.any(np.abs(np.diff(points, axis=0)) > tol, axis=1)
    return points[keep]


def offset_polyline(points: np.ndarray, distance: float) -> np.ndarray:
    """Offset a polyline sideways by ``distance`` [m], positive to the left.

    Miter joins (SUMO draws lane borders the same way), capped by :data:`MITER_LIMIT`;
    the result has as many points as the input, so two bounds pair up point by point.
    """
    seg = np.diff(points, axis=0)
    norm = np.linalg.norm(seg, axis=1, keepdims=True)
    norm[norm == 0] = 1.0
    unit = seg / norm
    left = np.column_stack([-unit[:, 1], unit[:, 0]])  # per segment
    vertex_normal = np.empty_like(points)
    vertex_normal[0] = left[0]
    vertex_normal[-1] = left[-1]
    if len(points) > 2:
        mid = left[:-1] + left[1:]
        mid_norm = np.linalg.norm(mid, axis=1, keepdims=True)
        reversal = mid_norm[:, 0] < 1e-9  # a U-turn: keep the next segment's normal
        mid[reversal] = left[1:][reversal]
        mid_norm[reversal] = 1.0
        mid = mid / mid_norm
        cos_half = np.clip(np.sum(mid * left[1:], axis=1, keepdims=True), 1.0 / MITER_LIMIT, 1.0)
        vertex_normal[1:-1] = mid / cos_half
    return points + distance * vertex_normal


def steps(points: np.ndarray) -> np.ndarray:
    """Lengths [m] of the polyline's pieces (N - 1): between consecutive points, from their
    first two columns (x, y; a pose's yaw and direction are ignored)."""
    return np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1)


def cumulative_length(points: np.ndarray) -> np.ndarray:
    """Distance along the polyline at each point [m], starting at 0 (x, y columns)."""
    return np.concatenate([[0.0], np.cumsum(steps(points))])


def locate(points: np.ndarray, queries: np.ndarray, along: np.ndarray | None = None) -> np.ndarray:
    """Distance [m] along the polyline ``points`` (N, 2) of the point on it nearest each of
    ``queries`` (Q, 2), as shapely's ``line_locate_point`` (the first segment on a tie), for
    many queries at once. ``along``: :func:`cumulative_length` of ``points`` when known."""
    along = cumulative_length(points) if along is None else along
    ax, ay = points[:-1, 0], points[:-1, 1]
    bx, by = np.diff(points[:, 0]), np.diff(points[:, 1])
    length2 = np.maximum(bx * bx + by * by, 1e-18)
    rx = queries[:, 0:1] - ax
    ry = queries[:, 1:2] - ay
    t = np.clip((rx * bx + ry * by) / length2, 0.0, 1.0)
    gx, gy = rx - t * bx, ry - t * by
    j = np.argmin(gx * gx + gy * gy, axis=1)
    q = np.arange(len(queries))
    return along[j] + t[q, j] * np.sqrt(length2[j])


def substring(points: np.ndarray, start: float, end: float) -> np.ndarray:
    """The piece of a polyline between distances ``start`` and ``end`` [m] along it."""
    s = cumulative_length(points)
    start, end = np.clip([start, end], 0.0, s[-1])
    inner = points[(s > start) & (s < end)]
    ends = np.column_stack(
        [np.interp([start, end], s, points[:, 0]), np.interp([start, end], s, points[:, 1])]
    )
    return np.vstack([ends[0], inner, ends[1]])


def shape_per_metre(length: float, shape_length: float) -> float:
    """Drawn-shape metres per SUMO metre of a lane: SUMO's ``length`` [m] (what positions are
    measured in) may differ from the length of its drawn ``shape`` [m]; 1 for a zero length."""
    return shape_length / length if length > 0 else 1.0


def metres_per_shape(length: float, shape_length: float) -> float:
    """SUMO metres per drawn-shape metre of a lane (the inverse of :func:`shape_per_metre`);
    1 for a zero-length shape."""
    return length / shape_length if shape_length > 0 else 1.0
