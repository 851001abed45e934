"""Properties of the polyline helpers, checked against shapely."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString

from dcpp_sumo.network import geometry as geom

coords = st.floats(-500, 500, allow_nan=False)
polylines = (
    st.lists(st.tuples(coords, coords), min_size=2, max_size=8)
    .map(np.array)
    .filter(
        lambda p: (
            len(geom.dedupe(p)) >= 2 and np.all(np.linalg.norm(np.diff(p, axis=0), axis=1) > 1.0)
        )
    )
)


@settings(max_examples=200, deadline=None)
@given(polylines, st.floats(0.1, 5.0))
def test_offset_end_points_are_exactly_at_distance(points, d):
    for sign in (1.0, -1.0):
        off = geom.offset_polyline(points, sign * d)
        assert off.shape == points.shape
        assert np.isclose(np.linalg.norm(off[0] - points[0]), d)
        assert np.isclose(np.linalg.norm(off[-1] - points[-1]), d)


@settings(max_examples=200, deadline=None)
@given(polylines, st.floats(0.1, 5.0))
def test_offset_vertices_are_on_the_requested_side(points, d):
    line = LineString(points)
    left = geom.offset_polyline(points, d)
    dist = np.linalg.norm(left - points, axis=1)
    assert np.all(dist >= d - 1e-9)
    assert np.all(dist <= geom.MITER_LIMIT * d + 1e-9)
    first = points[1] - points[0]
    offset = left[0] - points[0]
    assert first[0] * offset[1] - first[1] * offset[0] > 0  # left of the first segment
    assert line.distance(LineString(left)) <= d + 1e-6


@settings(max_examples=200, deadline=None)
@given(polylines, st.floats(0, 1), st.floats(0, 1))
def test_substring_length(points, a, b):
    total = geom.cumulative_length(points)[-1]
    start, end = sorted((a * total, b * total))
    piece = geom.substring(points, start, end)
    assert np.isclose(LineString(piece).length if end > start else 0.0, end - start, atol=1e-6)
    assert np.allclose(piece[0], LineString(points).interpolate(start).coords[0], atol=1e-6)
