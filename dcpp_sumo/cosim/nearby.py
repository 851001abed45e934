"""Exact radius queries over the vehicles' positions of one step: a uniform grid of square
cells, built once from the positions and asked many times (pure: no SUMO).

A query looks at the cells its circle's bounding box touches and keeps the points within the
radius, with the same test as a scan over all of them, in the order of the positions given: the
same answer as the scan, at a cost that grows with the vehicles near the point, not with the
network's. The box is widened by :data:`MARGIN` (relative to the coordinates' size): a point
the scan's floating-point test keeps lies in it even where rounding puts it a hair outside the
radius's box, so the widening only adds candidates that the test then drops.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

CELL = 50.0
"""[m] Side of a cell: a 12 m contact check reads one to four cells, a 330 m gap check ~200."""
MARGIN = 1e-9
"""Widening of a query's box, relative to its coordinates and radius (rounding errors of the
test are ~1e-16 of them)."""


class PointGrid:
    """The points ``(id, (x, y))`` [m] of ``positions`` in cells of ``cell`` [m]."""

    def __init__(self, positions: Sequence[tuple[str, tuple[float, float]]],
                 cell: float = CELL) -> None:  # fmt: skip
        self.positions, self.cell = positions, cell
        self._cells: dict[tuple[int, int], list[int]] = {}
        for i, (_, (x, y)) in enumerate(positions):
            self._cells.setdefault((math.floor(x / cell), math.floor(y / cell)), []).append(i)

    def within(self, around: tuple[float, float], radius: float) -> list[int]:
        """Indices into ``positions`` of the points at most ``radius`` [m] from ``around``,
        ascending."""
        ax, ay, cell, positions = around[0], around[1], self.cell, self.positions
        reach = radius + MARGIN * (abs(ax) + abs(ay) + abs(radius) + 1.0)
        i0, i1 = math.floor((ax - reach) / cell), math.floor((ax + reach) / cell)
        j0, j1 = math.floor((ay - reach) / cell), math.floor((ay + reach) / cell)
        if (i1 - i0 + 1) * (j1 - j0 + 1) > len(self._cells):  # a circle wider than the grid
            keys = [k for k in self._cells if i0 <= k[0] <= i1 and j0 <= k[1] <= j1]
        else:
            keys = [(i, j) for i in range(i0, i1 + 1) for j in range(j0, j1 + 1)]
        found = []
        for key in keys:
            for k in self._cells.get(key, ()):
                x, y = positions[k][1]
                if math.hypot(x - ax, y - ay) <= radius:
                    found.append(k)
        found.sort()
        return found
