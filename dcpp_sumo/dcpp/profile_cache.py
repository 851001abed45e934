"""The disk cache of what a segment map and an ODD profile make: the profile's view of the map
(the drivable area without obstacles: usable segments, their O+ parameters and preferences)
and Phase I's cost graph over it without obstacles, built and ready for the search, with the
map's sideways neighbours that a request's obstacles are applied with
(:func:`dcpp_sumo.dcpp.graph_cache.beside`).

:func:`prepare` puts both into the in-memory caches that every request on that map and
profile reads (:func:`dcpp_sumo.dcpp.drivable.profile_view`,
:func:`dcpp_sumo.dcpp.graph_cache.free_graph`), from the cache folder when an entry there has
their key, else built and stored there, so that a one-shot ``dcpp-sumo plan`` on a city pays
only its request. The key (:func:`cache_key`) is the map's own key (the content of its net
and additional files, its options and the code that builds maps:
:func:`dcpp_sumo.network.segment_cache.map_key`), every value of the profile that decides the
view and the graph (:func:`profile_text`) and the source of the code that builds them; the
entry is plain data (dicts, tuples, frozensets, strings, numbers), sealed, verified before it is
unpickled and bounded as every entry of :mod:`dcpp_sumo.cache` is.
"""

from __future__ import annotations

import functools
import logging
import sys
from collections.abc import Mapping
from dataclasses import fields, is_dataclass
from pathlib import Path
from types import MappingProxyType

from shapely.geometry.base import BaseGeometry

from dcpp_sumo import cache
from dcpp_sumo.dcpp import cost_graph, drivable, graph_cache, odd
from dcpp_sumo.dcpp.cost_graph import CostGraph
from dcpp_sumo.dcpp.drivable import DrivableArea, calculate_drivable_area, update_map
from dcpp_sumo.dcpp.odd import OddProfile
from dcpp_sumo.network import segment_cache
from dcpp_sumo.network.segments import SegmentMap

log = logging.getLogger(__name__)

CACHE_FORMAT = 1
"""Version of the entries' layout (part of the key)."""
CACHE_MAGIC = b"dcpp_sumo profile graph\n"
MAX_CACHED_BYTES = 256 * 1024 * 1024
"""An entry larger than this [bytes] is neither written nor read (docs/guarantees.md)."""
_GRAPH_FIELDS = ("node", "data", "succ", "pred", "pieces", "segment", "params_at",
                 "transitions", "special", "spans", "built")  # fmt: skip


@functools.cache
def code_digest() -> bytes:
    """Hash of the code that makes a view and a graph from a map and a profile."""
    modules = (drivable, cost_graph, graph_cache, odd, cache, sys.modules[__name__])
    return cache.code_digest(modules, f"{CACHE_FORMAT}")


_UNKEYED = frozenset({"name", "source", "description"})
"""The fields of a profile that decide neither its view of a map nor its graph."""


def profile_text(profile: OddProfile) -> str:
    """Every value of ``profile`` that decides its view of a map and its cost graph (every
    field but its name, source and description, a field added later included), as one
    canonical text: sets sorted, mappings by key, shapes as WKB."""
    return repr([(f.name, _canonical(getattr(profile, f.name)))
                 for f in fields(profile) if f.name not in _UNKEYED])  # fmt: skip


def _canonical(value):
    """``value`` as nested tuples of plain values whose repr is exact (floats round-trip)."""
    if isinstance(value, BaseGeometry):
        return ("wkb", value.wkb_hex)
    if is_dataclass(value) and not isinstance(value, type):
        parts = tuple((f.name, _canonical(getattr(value, f.name))) for f in fields(value))
        return (type(value).__name__, parts)
    if isinstance(value, Mapping):
        return ("map", tuple(sorted((repr(k), _canonical(v)) for k, v in value.items())))
    if isinstance(value, (set, frozenset)):
        return ("set", tuple(sorted(repr(_canonical(v)) for v in value)))
    if isinstance(value, (list, tuple)):
        return ("seq", tuple(_canonical(v) for v in value))
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    raise TypeError(f"{type(value).__name__}: no canonical text for the profile cache's key")


def cache_key(segment_map: SegmentMap, profile: OddProfile) -> str | None:
    """The key of ``segment_map`` (its :func:`~dcpp_sumo.network.segment_cache.map_key`) under
    ``profile``; None when the map has no key (it was not loaded through the map cache)."""
    map_key = segment_cache.map_key(segment_map)
    if map_key is None:
        return None
    return cache.content_key((), code_digest(), f"{map_key} {profile_text(profile)}", 0)


def prepare(segment_map: SegmentMap, profile: OddProfile, folder: Path | None) -> DrivableArea:
    """The drivable area of ``segment_map`` under ``profile`` without obstacles, its view and
    its cost graph in memory for every later request (read from ``folder`` when an entry there
    has their key, else built and stored there; ``folder`` None or a map without a key: built)."""
    key = cache_key(segment_map, profile)
    if folder is None or key is None:
        return _build(segment_map, profile)
    stem = f"{Path(segment_map.source).name.split('.')[0]}.{profile.name}"
    return cache.Cache(folder, "profile-graph", MAX_CACHED_BYTES, log).cached(
        cache.entry_name(stem, key, ".graph"), key, lambda: _build(segment_map, profile),
        lambda area: encode(area, key), lambda data: decode(data, key, segment_map, profile),
    )  # fmt: skip


def _build(segment_map: SegmentMap, profile: OddProfile) -> DrivableArea:
    area = calculate_drivable_area(segment_map, update_map(segment_map, ()), profile)
    graph_cache.free_graph(area)
    return area


def encode(area: DrivableArea, key: str) -> bytes:
    """The entry of ``area``'s view and graph without obstacles (built) under ``key``."""
    graph = graph_cache.free_graph(area)
    state = {
        "view": (dict(area.params), dict(area.preference), area.nominal),
        "fields": _GRAPH_FIELDS,
        "graph": tuple(_plain(getattr(graph, name)) for name in _GRAPH_FIELDS),
        "beside": dict(graph_cache.beside(area.segment_map)),
    }
    return cache.encode(CACHE_MAGIC, key, state)


def _plain(value):
    return dict(value) if isinstance(value, MappingProxyType) else value


def decode(data: bytes, key: str, segment_map: SegmentMap, profile: OddProfile) -> DrivableArea:
    """The drivable area of an entry made by :func:`encode` under ``key``, its view and graph
    adopted for ``segment_map`` and ``profile``. ValueError (or another exception of the
    decoder) when the entry is not that: another key or layout, a damaged payload."""
    state = cache.decode(CACHE_MAGIC, data, key)
    if tuple(state["fields"]) != _GRAPH_FIELDS:
        raise ValueError("another layout")
    params, preference, nominal = state["view"]
    if not set(preference) <= segment_map.segments.keys() or params.keys() != preference.keys():
        raise ValueError("not a view of this map")
    parts = dict(zip(_GRAPH_FIELDS, state["graph"], strict=True))
    if not set(parts["segment"].values()) <= preference.keys():
        raise ValueError("not a graph of this view")
    beside = state["beside"]
    if not set(beside) <= segment_map.segments.keys():
        raise ValueError("not the sideways neighbours of this map")
    graph = CostGraph(**parts, free=True)
    graph_cache.adopt_beside(segment_map, beside)
    drivable.adopt_view(segment_map, profile, (params, preference, nominal))
    area = calculate_drivable_area(segment_map, update_map(segment_map, ()), profile)
    graph_cache.adopt_free_graph(area, graph)
    return area
