"""The disk cache of built segment maps: the key (the content of the net and additional files,
the options and the code that builds a map) and the file format (plain data and WKB, sealed by
:mod:`dcpp_sumo.cache`)."""

from __future__ import annotations

import functools
import logging
import weakref
from collections.abc import Callable, Iterable
from dataclasses import fields
from pathlib import Path
from types import MappingProxyType

import numpy as np
import shapely

from dcpp_sumo import cache
from dcpp_sumo.errors import InputError
from dcpp_sumo.network import geo, lane_attributes, segment_build, sumo_reader
from dcpp_sumo.network import geometry as geom
from dcpp_sumo.network import segment_map as model
from dcpp_sumo.network.segment_map import Neighbour, Segment, SegmentMap
from dcpp_sumo.network.sumo_reader import ALL_CLASSES, GeoReference

log = logging.getLogger(__name__)

CACHE_FORMAT = 1
"""Version of the cache files' layout (part of the key)."""
CACHE_MAGIC = b"dcpp_sumo segment map\n"
MAX_CACHED_BYTES = 256 * 1024 * 1024
"""A cached map larger than this [bytes] is neither written nor read (docs/guarantees.md)."""
_GEOMETRY_FIELDS = ("centerline", "left", "right", "polygon")
_SEGMENT_FIELDS = tuple(f.name for f in fields(Segment))
_KEYS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""SegmentMap → the key of the files it was made from (:func:`cached_segment_map`)."""


@functools.cache
def code_digest() -> bytes:
    """Hash of what a map is made by (part of its cache key): the source of the modules that
    build it, the vehicle classes sumolib knows and the geometry library's versions (GEOS
    decides buffers and repairs)."""
    extra = " ".join(sorted(ALL_CLASSES))
    extra += f"{shapely.__version__} {shapely.geos_version_string}"
    modules = (model, lane_attributes, segment_build, sumo_reader, geom, geo, cache)
    return cache.code_digest(modules, extra)


def cache_key(net_path: Path, additional: Iterable[Path], off_road_width: float) -> str:
    """The key a map is cached under: the content of the net and of each additional file (in
    order), ``off_road_width`` and :func:`code_digest` (hex). InputError when a file cannot
    be read."""
    return cache.content_key((net_path, *additional), code_digest(),
                             f"{CACHE_FORMAT} {off_road_width!r}",
                             sumo_reader.MAX_XML_BYTES)  # fmt: skip


def cached_segment_map(net_path: Path, additional: list[Path], off_road_width: float,
                       folder: Path, build: Callable[[], SegmentMap]) -> SegmentMap:  # fmt: skip
    """The map from ``folder`` when an entry there has its key; else ``build()`` and stored
    there (:meth:`dcpp_sumo.cache.Cache.cached`). Either way the map's key is remembered
    (:func:`map_key`)."""
    try:
        key = cache_key(net_path, additional, off_road_width)
    except InputError:  # the reader names the file and the problem
        return build()
    segment_map = cache.Cache(folder, "segment-map", MAX_CACHED_BYTES, log).cached(
        cache.entry_name(net_path.name.split(".")[0], key, ".segments"), key, build,
        lambda segment_map: encode_segment_map(segment_map, key),
        lambda data: decode_segment_map(data, key, str(net_path)),
    )  # fmt: skip
    _KEYS[segment_map] = key
    return segment_map


def map_key(segment_map: SegmentMap) -> str | None:
    """The key (:func:`cache_key`) of the files and options ``segment_map`` was made from, when
    it came through :func:`cached_segment_map`; None otherwise (built in memory). What is
    cached of a map's use (the cost graph per profile) is keyed on it."""
    return _KEYS.get(segment_map)


def encode_segment_map(segment_map: SegmentMap, key: str) -> bytes:
    """The cache file of ``segment_map`` under ``key``: :data:`CACHE_MAGIC`, the key, a
    SHA-256 of the payload, and the payload: the map as plain data (tuples, dicts, strings,
    numbers, frozensets; every geometry as WKB), pickled."""
    shared: dict[frozenset, frozenset] = {}  # equal sets stored once
    rows, shapes = [], []
    for seg in segment_map.segments.values():
        row = []
        for name in _SEGMENT_FIELDS:
            value = getattr(seg, name)
            if name in _GEOMETRY_FIELDS:
                shapes.append(value)
                value = None
            elif isinstance(value, frozenset):
                value = shared.setdefault(value, value)
            row.append(value)
        rows.append(tuple(row))
    loc = segment_map.location
    state = {
        "fields": _SEGMENT_FIELDS,
        "segments": rows,
        "wkb": list(shapely.to_wkb(np.array(shapes, dtype=object))),
        "successors": dict(segment_map.successors),
        "left": {k: (n.segment, n.can_change) for k, n in segment_map.left.items()},
        "right": {k: (n.segment, n.can_change) for k, n in segment_map.right.items()},
        "opposite": dict(segment_map.opposite),
        "skipped": segment_map.skipped,
        "location": (loc.net_offset, loc.conv_boundary, loc.proj),
    }
    return cache.encode(CACHE_MAGIC, key, state)


def decode_segment_map(data: bytes, key: str, source: str) -> SegmentMap:
    """The map of a cache file made by :func:`encode_segment_map` under ``key`` (its net now
    read from ``source``). ValueError (or another exception of the decoder) when the file is
    not that: another key, a damaged payload, another layout."""
    state = cache.decode(CACHE_MAGIC, data, key)
    if tuple(state["fields"]) != _SEGMENT_FIELDS:
        raise ValueError("another layout")
    shapes = shapely.from_wkb(state["wkb"])
    at = {name: i for i, name in enumerate(_SEGMENT_FIELDS)}
    n_geom = len(_GEOMETRY_FIELDS)
    segments: dict[str, Segment] = {}
    for i, row in enumerate(state["segments"]):
        values = dict(zip(_SEGMENT_FIELDS, row, strict=True))
        for j, name in enumerate(_GEOMETRY_FIELDS):
            values[name] = shapes[i * n_geom + j]
        segments[row[at["id"]]] = Segment(**values)
    offset, boundary, proj = state["location"]
    return SegmentMap(
        source=source,
        segments=MappingProxyType(segments),
        successors=MappingProxyType(state["successors"]),
        left=MappingProxyType({k: Neighbour(*v) for k, v in state["left"].items()}),
        right=MappingProxyType({k: Neighbour(*v) for k, v in state["right"].items()}),
        opposite=MappingProxyType(state["opposite"]),
        skipped=tuple(state["skipped"]),
        location=GeoReference(tuple(offset), tuple(boundary), proj),
    )
