"""The segment map's data: :class:`Segment`, a lanelet-like piece of space a vehicle could in
principle occupy (a lane, internal, crossing and walking-area lanes included; a
``parkingArea``; a bus stop; an off-road strip along a road; a parking polygon), and
:class:`SegmentMap`, the segments with their relations (successors, left/right neighbours
with the lane-change flag, opposite lanes). Built by :mod:`dcpp_sumo.network.segment_build`,
loaded by :func:`dcpp_sumo.network.segments.load_segment_map`.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from functools import cached_property
from types import MappingProxyType

import shapely
from shapely.geometry import LineString, MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from dcpp_sumo.network.geo import NetProjection, projection_of
from dcpp_sumo.network.sumo_reader import GeoReference

ATTRIBUTES = (
    "driving",
    "sidewalk",
    "bus_lane",
    "bus_stop",
    "bike_lane",
    "parking",
    "shoulder",
    "restricted_road",
    "off_road",
    "junction",
    "rail",
)
KINDS = ("lane", "parking_area", "bus_stop", "off_road", "parking_poly")


@dataclass(frozen=True, eq=False)
class Segment:
    """A lanelet-like piece of space. Geometry in net XY [m], speed [m/s].

    ``left``/``right`` are the bounds seen in the driving direction of ``centerline``;
    ``host_lane`` and ``host_range`` [m along it] tie area segments (parking, bus stop,
    off-road) to the lane beside or under them.
    """

    id: str
    kind: str
    source: str
    edge: str | None
    index: int | None
    attributes: frozenset[str]
    allowed: frozenset[str]
    length: float
    width: float
    speed: float
    centerline: LineString
    left: LineString
    right: LineString
    polygon: Polygon | MultiPolygon
    lane_type: str | None = None
    host_lane: str | None = None
    host_range: tuple[float, float] | None = None

    def has(self, attribute: str) -> bool:
        """True when the segment carries ``attribute``."""
        return attribute in self.attributes


@dataclass(frozen=True)
class Neighbour:
    """A lateral neighbour; ``can_change``: a passenger car may change onto it (dashed line)."""

    segment: str
    can_change: bool


@dataclass(frozen=True, eq=False)
class SegmentMap:
    """Segments and their relations; read-only mappings keyed by segment id."""

    source: str
    segments: Mapping[str, Segment]
    successors: Mapping[str, tuple[str, ...]]
    left: Mapping[str, Neighbour]
    right: Mapping[str, Neighbour]
    opposite: Mapping[str, str]
    skipped: tuple[str, ...]
    location: GeoReference

    def __len__(self) -> int:
        return len(self.segments)

    def __iter__(self) -> Iterator[Segment]:
        return iter(self.segments.values())

    def __getitem__(self, segment_id: str) -> Segment:
        return self.segments[segment_id]

    def with_attribute(self, attribute: str) -> list[Segment]:
        """Segments carrying ``attribute``."""
        return [s for s in self.segments.values() if attribute in s.attributes]

    def count_by_attribute(self) -> dict[str, int]:
        """Number of segments per attribute (every attribute of :data:`ATTRIBUTES`)."""
        counts = dict.fromkeys(ATTRIBUTES, 0)
        for seg in self.segments.values():
            for attribute in seg.attributes:
                counts[attribute] += 1
        return counts

    def count_by_kind(self) -> dict[str, int]:
        """Number of segments per kind (:data:`KINDS`)."""
        counts = dict.fromkeys(KINDS, 0)
        for seg in self.segments.values():
            counts[seg.kind] += 1
        return counts

    @property
    def solid_line_sides(self) -> int:
        """Lane sides with a neighbour that a passenger car may not change onto."""
        return sum(not n.can_change for side in (self.left, self.right) for n in side.values())

    @cached_property
    def predecessors(self) -> Mapping[str, tuple[str, ...]]:
        """Inverse of :attr:`successors`."""
        pred: dict[str, list[str]] = defaultdict(list)
        for src, dsts in self.successors.items():
            for dst in dsts:
                pred[dst].append(src)
        return MappingProxyType({k: tuple(v) for k, v in pred.items()})

    @cached_property
    def _tree(self) -> tuple[shapely.STRtree, tuple[str, ...]]:
        ids = tuple(self.segments)
        return shapely.STRtree([self.segments[i].polygon for i in ids]), ids

    def query(self, geometry: BaseGeometry, predicate: str = "intersects") -> list[Segment]:
        """Segments whose polygon satisfies ``predicate`` with ``geometry`` (STRtree)."""
        tree, ids = self._tree
        return [self.segments[ids[i]] for i in tree.query(geometry, predicate=predicate)]

    @cached_property
    def projection(self) -> NetProjection | None:
        """The net's projection, or None for nets in plain XY."""
        return projection_of(self.location, self.source)

    @cached_property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of all segments [m]."""
        polys = [s.polygon for s in self.segments.values()]
        return tuple(shapely.total_bounds(polys))  # type: ignore[return-value]
