"""The lanelet-like segment map built from a SUMO network: the entry point.

A :class:`~dcpp_sumo.network.segment_map.Segment` is a piece of space a vehicle could in
principle occupy; the :class:`~dcpp_sumo.network.segment_map.SegmentMap` holds the segments
and their relations (:mod:`~dcpp_sumo.network.segment_map`), their attributes follow the rules
of :mod:`~dcpp_sumo.network.lane_attributes`. :func:`build_segment_map` is pure
(:mod:`~dcpp_sumo.network.segment_build`); :func:`load_segment_map` is the thin shell that
reads the files; given a cache folder, it keeps each map built there, by the content of the
net and additional files, the options and the code that builds it, and loads it from there
the next time (a 3,000-lane net: ~50 ms instead of ~0.6 s; :mod:`~dcpp_sumo.network.segment_cache`).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from dcpp_sumo.network import segment_cache
from dcpp_sumo.network.lane_attributes import lane_attributes
from dcpp_sumo.network.segment_build import DEFAULT_OFF_ROAD_WIDTH, build_segment_map, polygonal
from dcpp_sumo.network.segment_map import ATTRIBUTES, KINDS, Neighbour, Segment, SegmentMap
from dcpp_sumo.network.sumo_reader import read_additional, read_net

__all__ = [
    "ATTRIBUTES",
    "DEFAULT_OFF_ROAD_WIDTH",
    "KINDS",
    "Neighbour",
    "Segment",
    "SegmentMap",
    "build_segment_map",
    "lane_attributes",
    "load_segment_map",
    "polygonal",
]


def load_segment_map(
    net_path: str | Path,
    additional: Iterable[str | Path] = (),
    off_road_width: float = DEFAULT_OFF_ROAD_WIDTH,
    cache: str | Path | None = None,
) -> SegmentMap:
    """Read a SUMO net (``.net.xml[.gz]``) and additional files into a :class:`SegmentMap`.

    Parameters
    ----------
    net_path
        The network file.
    additional
        Additional files with ``parkingArea``, ``busStop`` and ``poly`` elements
        (``type`` containing ``building`` cuts off-road strips; ``parking`` adds a segment).
    off_road_width
        Width of the off-road strips [m]; 0 disables them.
    cache
        A folder for built maps (None: build every time). A map is kept there under the hash
        of the net's and the additional files' content, ``off_road_width`` and the code that
        builds it (:func:`~dcpp_sumo.network.segment_cache.cache_key`), and loaded from there
        while they are unchanged; a cache file that cannot be read is rebuilt.

    Raises
    ------
    NetworkFileError
        A missing, malformed or inconsistent file (the message names file and problem).
    """
    additional = [Path(p) for p in additional]
    if cache is not None:
        return segment_cache.cached_segment_map(
            Path(net_path), additional, off_road_width, Path(cache),
            lambda: load_segment_map(net_path, additional, off_road_width),
        )  # fmt: skip
    net = read_net(net_path)
    extra = read_additional(additional, net)
    return build_segment_map(net, extra, off_road_width)
