"""The positions' grid answers radius queries as a scan over every position does."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dcpp_sumo.cosim.nearby import PointGrid


def _scan(positions, around, radius):
    return [i for i, (_, (x, y)) in enumerate(positions)
            if math.hypot(x - around[0], y - around[1]) <= radius]  # fmt: skip


def test_the_grid_finds_what_a_scan_finds_in_the_same_order():
    rng = np.random.default_rng(3)
    xy = rng.uniform(-800.0, 1200.0, size=(3000, 2))
    xy[:40] = xy[0] + rng.uniform(-1.0, 1.0, size=(40, 2))  # a dense knot
    positions = [(f"v{i}", (float(x), float(y))) for i, (x, y) in enumerate(xy)]
    grid = PointGrid(positions)
    queries = [(tuple(xy[0]), 0.5), (tuple(xy[0]), 12.0), ((0.0, 0.0), 330.0),
               ((200.0, 200.0), 5000.0), ((-2000.0, -2000.0), 10.0)]  # fmt: skip
    queries += [(tuple(rng.uniform(-900.0, 1300.0, 2)), float(r))
                for r in rng.uniform(0.0, 400.0, 60)]  # fmt: skip
    found = 0
    for around, radius in queries:
        expected = _scan(positions, around, radius)
        assert grid.within(around, radius) == expected
        found += len(expected)
    assert found > 1000  # the queries are not all empty


def test_a_point_on_the_radius_and_on_a_cell_border_is_found():
    positions = [("a", (50.0, 0.0)), ("b", (100.0, 0.0)), ("c", (100.0001, 0.0))]
    grid = PointGrid(positions, cell=50.0)
    assert grid.within((0.0, 0.0), 100.0) == [0, 1]
    assert grid.within((150.0, 0.0), 50.0) == [1, 2]
    assert PointGrid([]).within((0.0, 0.0), 1e6) == []


_coordinate = st.floats(-5000.0, 5000.0, allow_nan=False, allow_infinity=False)
_point = st.tuples(_coordinate, _coordinate)


@st.composite
def _knotted_points(draw):
    """Points spread out, some of them on cell borders and in knots (cells of 50 m)."""
    free = draw(st.lists(_point, max_size=60))
    borders = draw(st.lists(st.tuples(st.integers(-100, 100), st.integers(-100, 100)),
                            max_size=10))  # fmt: skip
    on_border = [(50.0 * i, 50.0 * j) for i, j in borders]
    knot = draw(st.lists(_point, max_size=1))
    near = [(knot[0][0] + dx, knot[0][1] + dy) for dx, dy in
            draw(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), max_size=20))
            ] if knot else []  # fmt: skip
    return [(f"v{i}", p) for i, p in enumerate(free + on_border + knot + near)]


@settings(max_examples=300, deadline=None)
@given(_knotted_points(), st.lists(st.tuples(_point, st.floats(0.0, 3000.0)), min_size=1,
                                   max_size=8),
       st.sampled_from([1.0, 7.5, 50.0, 333.3]))  # fmt: skip
def test_the_grid_answers_as_the_scan_does(positions, queries, cell):
    grid = PointGrid(positions, cell=cell)
    for around, radius in queries:
        assert grid.within(around, radius) == _scan(positions, around, radius)


@settings(max_examples=300, deadline=None)
@given(_knotted_points(), st.data())
def test_points_exactly_on_the_radius_are_found(positions, data):
    """A query centred on one point with the radius of another's distance: the other is on
    the circle (the test's own rounding decides, as in the scan)."""
    if len(positions) < 2:
        return
    i = data.draw(st.integers(0, len(positions) - 1))
    j = data.draw(st.integers(0, len(positions) - 1))
    (xi, yi), (xj, yj) = positions[i][1], positions[j][1]
    radius = math.hypot(xj - xi, yj - yi)
    grid = PointGrid(positions)
    found = grid.within((xi, yi), radius)
    assert found == _scan(positions, (xi, yi), radius)
    assert j in found and i in found
