"""Writing a SegmentMap as GeoJSON (lon/lat when the net is projected, else net XY)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import shapely
from shapely.geometry import mapping

from dcpp_sumo.network.segments import Segment, SegmentMap

SCHEMA = 1


def _properties(seg: Segment, segment_map: SegmentMap) -> dict[str, Any]:
    left = segment_map.left.get(seg.id)
    right = segment_map.right.get(seg.id)
    return {
        "id": seg.id,
        "kind": seg.kind,
        "source": seg.source,
        "edge": seg.edge,
        "index": seg.index,
        "attributes": sorted(seg.attributes),
        "allowed": sorted(seg.allowed),
        "length_m": round(seg.length, 3),
        "width_m": round(seg.width, 3),
        "speed_mps": round(seg.speed, 3),
        "lane_type": seg.lane_type,
        "successors": list(segment_map.successors.get(seg.id, ())),
        "left": left.segment if left else None,
        "left_can_change": left.can_change if left else None,
        "right": right.segment if right else None,
        "right_can_change": right.can_change if right else None,
        "opposite": segment_map.opposite.get(seg.id),
        "host_lane": seg.host_lane,
    }


def to_geojson(segment_map: SegmentMap) -> dict[str, Any]:
    """The map as a GeoJSON FeatureCollection; ``dcpp_sumo`` says which coordinates are used."""
    projection = segment_map.projection
    segments = list(segment_map)
    polygons = [s.polygon for s in segments]
    if projection is not None:
        polygons = list(shapely.transform(np.array(polygons, dtype=object), projection.to_lonlat))
    features = [
        {"type": "Feature", "geometry": mapping(poly), "properties": _properties(seg, segment_map)}
        for seg, poly in zip(segments, polygons, strict=True)
    ]
    loc = segment_map.location
    return {
        "type": "FeatureCollection",
        "dcpp_sumo": {
            "schema": SCHEMA,
            "net": segment_map.source,
            "coordinates": "lonlat" if projection is not None else "net_xy",
            "net_offset": list(loc.net_offset),
            "proj": loc.proj,
        },
        "features": features,
    }


def write_geojson(segment_map: SegmentMap, path: str | Path) -> Path:
    """Write :func:`to_geojson` to ``path`` (compact, atomic)."""
    from dcpp_sumo.fileio import write_text

    return write_text(path, json.dumps(to_geojson(segment_map), separators=(",", ":")))
