"""Properties of the polyline helpers, checked against shapely."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point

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


@settings(max_examples=200, deadline=None)
@given(polylines, st.lists(st.tuples(coords, coords), min_size=1, max_size=6).map(np.array))
def test_locate_is_shapelys_line_locate_point(points, queries):
    """The nearest point's distance along the line, for many queries at once: shapely's, where
    the nearest point is unique (a tie may pick either segment, both at the same distance)."""
    line = LineString(points)
    expected = np.array([line.project(Point(q)) for q in queries])
    got = geom.locate(points, queries)
    on_line = [line.interpolate(s) for s in got]
    for q, s_got, s_exp, p in zip(queries, got, expected, on_line, strict=True):
        nearest = line.distance(Point(q))
        assert Point(q).distance(p) == pytest.approx(nearest, abs=1e-6)
        if abs(s_got - s_exp) > 1e-6:  # a tie: the other candidate is just as near
            assert Point(q).distance(line.interpolate(s_exp)) == pytest.approx(nearest, abs=1e-6)


def test_sumo_and_shape_lengths_convert_both_ways_on_a_real_lane() -> None:
    """A lane whose SUMO length differs from its drawn shape (the net's ``length`` attribute):
    a position converts to the drawn point at the same fraction of the lane, and back."""
    shape = LineString([(0.0, 0.0), (30.0, 0.0), (30.0, 10.0)])  # 40 m drawn
    length = 50.0  # SUMO metres
    here = shape.interpolate(25.0 * geom.shape_per_metre(length, shape.length))
    assert (here.x, here.y) == pytest.approx((20.0, 0.0))  # half-way: 20 of the 40 m drawn
    assert shape.project(Point(30.0, 5.0)) * geom.metres_per_shape(length, shape.length) == (
        pytest.approx(43.75)
    )
    assert geom.shape_per_metre(0.0, 3.0) == geom.metres_per_shape(3.0, 0.0) == 1.0
