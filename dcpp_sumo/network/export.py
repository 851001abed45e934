"""The files of ``network convert`` and the demo: ``segments.geojson``, ``info.json`` (the
summary ``network info --json`` prints, :func:`network_info`) and ``lanelet2.osm``."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from dcpp_sumo.network.segments import SegmentMap


def network_info(segment_map: SegmentMap) -> dict:
    """The summary printed by ``network info --json`` (documented in docs/network.md)."""
    return {
        "net": segment_map.source,
        "segments": len(segment_map),
        "by_kind": segment_map.count_by_kind(),
        "by_attribute": segment_map.count_by_attribute(),
        "solid_line_sides": segment_map.solid_line_sides,
        "opposite_lanes": len(segment_map.opposite),
        "skipped": len(segment_map.skipped),
        "projected": segment_map.projection is not None,
        "bounds": [round(v, 2) for v in segment_map.bounds],
    }


def convert(segment_map: SegmentMap, out_dir: Path, lanelet2: bool, force: bool) -> list[Path]:
    """Write segments.geojson, info.json (and lanelet2.osm) into ``out_dir``."""
    from dcpp_sumo.fileio import check_writable, write_json
    from dcpp_sumo.network.geojson import write_geojson

    names = ["segments.geojson", "info.json"] + (["lanelet2.osm"] if lanelet2 else [])
    for name in names:
        check_writable(out_dir / name, force)
    written = [write_geojson(segment_map, out_dir / "segments.geojson")]
    written.append(write_json(out_dir / "info.json", network_info(segment_map)))
    if lanelet2:
        from dcpp_sumo.network.lanelet2_export import export_lanelet2

        written.append(Path(export_lanelet2(segment_map, out_dir / "lanelet2.osm").path))
    return written
