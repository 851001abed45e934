"""Exact radius queries over the vehicles' positions of one step: a uniform grid of square
cells, built once from the positions and asked many times (pure: no SUMO).

The points are sorted by cell (numpy: no Python work per point); a query looks at the cells
its circle's bounding box touches (one contiguous run of the sorted points per row of cells)
and keeps the points within the radius with the same test as a scan over all of them, in the
order of the positions given: the same answer as the scan, at a cost that grows with the
vehicles near the point, not with the network's. The box is widened by :data:`MARGIN`
(relative to the coordinates' size): a point the scan's floating-point test keeps lies in it
even where rounding puts it a hair outside the radius's box, so the widening only adds
candidates that the test then drops.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from itertools import chain

import numpy as np

CELL = 50.0
"""[m] Side of a cell: a 12 m contact check reads one to four cells, a 330 m gap check ~200."""
MARGIN = 1e-9
"""Widening of a query's box, relative to its coordinates and radius (rounding errors of the
test are ~1e-16 of them)."""
_ROW = 1 << 32  # a cell (i, j) sorts as i * _ROW + j + _COLUMN: rows apart, columns in order
_COLUMN = 1 << 31


class PointGrid:
    """The points ``(id, (x, y))`` [m] of ``positions`` in cells of ``cell`` [m]."""

    def __init__(self, positions: Sequence[tuple[str, tuple[float, float]]],
                 cell: float = CELL) -> None:  # fmt: skip
        self.positions, self.cell = positions, cell
        flat = chain.from_iterable(p for _, p in positions)
        xy = np.fromiter(flat, dtype=float, count=2 * len(positions)).reshape(-1, 2)
        cells = np.floor(xy / cell).astype(np.int64)  # as math.floor(x / cell), per point
        keys = cells[:, 0] * _ROW + (cells[:, 1] + _COLUMN)
        self._order = np.argsort(keys, kind="stable")
        self._keys = keys[self._order]
        self._rows = (int(cells[:, 0].min()), int(cells[:, 0].max())) if len(keys) else (0, -1)

    def within(self, around: tuple[float, float], radius: float) -> list[int]:
        """Indices into ``positions`` of the points at most ``radius`` [m] from ``around``,
        ascending."""
        ax, ay, cell, positions = around[0], around[1], self.cell, self.positions
        reach = radius + MARGIN * (abs(ax) + abs(ay) + abs(radius) + 1.0)
        i0 = max(math.floor((ax - reach) / cell), self._rows[0])
        i1 = min(math.floor((ax + reach) / cell), self._rows[1])
        if i1 < i0:
            return []
        j0 = max(math.floor((ay - reach) / cell), -_COLUMN)  # within the row's key range
        j1 = min(math.floor((ay + reach) / cell), _COLUMN - 1)
        rows = np.arange(i0, i1 + 1, dtype=np.int64) * _ROW
        starts = np.searchsorted(self._keys, rows + (j0 + _COLUMN), side="left")
        ends = np.searchsorted(self._keys, rows + (j1 + _COLUMN), side="right")
        found = []
        for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
            for k in self._order[s:e].tolist():
                x, y = positions[k][1]
                if math.hypot(x - ax, y - ay) <= radius:
                    found.append(k)
        found.sort()
        return found
