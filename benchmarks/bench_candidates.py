"""Candidate generation speed and path quality, printed as JSON lines.

- ``{"bench": "occupancy", ...}``: building the local grid for a 100 m × 30 m window;
- ``{"bench": "candidates", "scene": ...}``: per scene, ``--repeat`` runs of the whole
  FindPathCandidates (map update + Phase I + Phase II, k = 3): median and p95 [ms], the number
  of candidates, and the quality ratio: the recommended path's length over the best length
  found for that route with a 10× larger RRT* budget (RRT* alone, no analytic curves);
- ``{"bench": "candidates_summary", ...}``: median and p95 over all runs of all scenes.

    python benchmarks/bench_candidates.py [--networks DIR] [--repeat 10]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from shapely.geometry import box  # noqa: E402

from dcpp_sumo.dcpp import candidates, odd  # noqa: E402
from dcpp_sumo.dcpp.drivable import calculate_drivable_area, lane_obstacle, update_map  # noqa: E402
from dcpp_sumo.dcpp.occupancy import build_occupancy  # noqa: E402
from dcpp_sumo.dcpp.planning import PlannerSettings  # noqa: E402
from dcpp_sumo.dcpp.routing import Location  # noqa: E402
from dcpp_sumo.errors import NoCandidates  # noqa: E402
from dcpp_sumo.network.segments import load_segment_map  # noqa: E402

BUNDLED = [
    ("urban_street", "urban", "E2_1", 60.0),
    ("urban_street", "paper", "E0_1", 80.0),
    ("urban_street", "paper", "E1_2", 80.0),
    ("two_way_single", "urban", "E0_1", 100.0),
    ("grid_town", "urban", "A0B0_1", 80.0),
]
REAL = {
    "carla-town03": "carla-town03/Town03.net.xml",
    "bologna-acosta": "bologna/acosta/acosta_buslanes.net.xml",
    "doerpfeldstr": "Doerpfeldstr/net.net.xml.gz",
    "tavf-hamburg": "TAVF-Hamburg/network.net.xml.gz",
}


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1000.0


def _p95(values: list[float]) -> float:
    return sorted(values)[min(len(values) - 1, int(0.95 * len(values)))]


def _scene_lane(segment_map) -> str | None:
    """The first (by id) straight driving lane over 70 m with a driving lane on its left."""
    for seg in sorted(segment_map, key=lambda s: s.id):
        nb = segment_map.left.get(seg.id)
        if not (seg.kind == "lane" and "driving" in seg.attributes and seg.length > 70.0):
            continue
        if "junction" in seg.attributes or nb is None:
            continue
        (x0, y0), (x1, y1) = seg.centerline.coords[0], seg.centerline.coords[-1]
        straight = ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5 > 0.98 * seg.centerline.length
        if straight and "driving" in segment_map[nb.segment].attributes:
            return seg.id
    return None


def _run(segment_map, profile, lane, pos, settings=None, seed=1):
    obstacle = lane_obstacle(segment_map, lane, pos, 5.0)
    ego = Location(lane, pos - 7.5)
    target = Location(lane, min(pos + 30.0, segment_map[lane].length))
    return candidates.find_path_candidates(
        segment_map, [obstacle], profile, ego, target, settings=settings, seed=seed
    )


def bench_scene(name: str, segment_map, profile, lane: str, pos: float, repeat: int) -> dict:
    times, counts = [], []
    result = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        try:
            result = _run(segment_map, profile, lane, pos)
            counts.append(len(result.candidates))
        except NoCandidates:
            counts.append(0)
        times.append(_ms(t0))
    line = {
        "bench": "candidates",
        "scene": name,
        "profile": profile.name,
        "lane": lane,
        "pos": pos,
        "runs": repeat,
        "median_ms": round(statistics.median(times), 2),
        "p95_ms": round(_p95(times), 2),
        "candidates_min": min(counts),
        "candidates_max": max(counts),
    }
    if result is not None:
        line["quality_ratio"] = _quality(segment_map, profile, lane, pos, result)
    return line, times


def _quality(segment_map, profile, lane, pos, result) -> float | None:
    """Recommended length / best length of the same route with 10× the RRT* budget."""
    base = PlannerSettings()
    big = replace(
        base,
        analytic=False,
        iterations=10 * base.iterations,
        max_iterations=10 * base.max_iterations,
        time_cap_s=20.0,
    )
    best = result.recommended.cost_terms["length"]
    try:
        big_result = _run(segment_map, profile, lane, pos, settings=big)
    except NoCandidates:
        return round(1.0, 4)
    same = [
        c for c in big_result.candidates if c.route.segments == result.recommended.route.segments
    ]
    if same:
        best = min(best, same[0].cost_terms["length"])
    return round(result.recommended.cost_terms["length"] / best, 4)


def bench_occupancy(repeat: int = 50) -> dict:
    folder = ROOT / "networks" / "urban_street"
    segment_map = load_segment_map(folder / "net.net.xml", [folder / "urban_street.add.xml"])
    profile = odd.load_profile(ROOT / "odd_profiles" / "urban.toml")
    overlay = update_map(segment_map, [lane_obstacle(segment_map, "E2_1", 60.0, 5.0)])
    area = calculate_drivable_area(segment_map, overlay, profile)
    window = box(280.0, -15.0, 380.0, 15.0)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        grid = build_occupancy(area, window)
        times.append(_ms(t0))
    return {
        "bench": "occupancy",
        "window_m": [100, 30],
        "cells": grid.frame.shape[0] * grid.frame.shape[1],
        "layers": 2 + len(grid.free),
        "median_ms": round(statistics.median(times), 3),
        "target_ms": 10,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--networks", type=Path, default=ROOT.parent / "shared" / "networks")
    parser.add_argument("--repeat", type=int, default=10)
    args = parser.parse_args()
    print(json.dumps(bench_occupancy()), flush=True)
    everything: list[float] = []
    for net, profile_name, lane, pos in BUNDLED:
        folder = ROOT / "networks" / net
        segment_map = load_segment_map(folder / "net.net.xml", sorted(folder.glob("*.add.xml")))
        profile = odd.load_profile(ROOT / "odd_profiles" / f"{profile_name}.toml")
        line, times = bench_scene(
            f"{net}:{lane}@{pos:g}", segment_map, profile, lane, pos, args.repeat
        )
        everything += times
        print(json.dumps(line), flush=True)
    profile = odd.load_profile(ROOT / "odd_profiles" / "urban.toml")
    for name, relative in REAL.items():
        path = args.networks / relative
        if not path.exists():
            print(f"skipping {name}: {path} not found", file=sys.stderr)
            continue
        segment_map = load_segment_map(path)
        lane = _scene_lane(segment_map)
        if lane is None:
            continue
        line, times = bench_scene(
            f"{name}:{lane}@40", segment_map, profile, lane, 40.0, args.repeat
        )
        everything += times
        print(json.dumps(line), flush=True)
    print(
        json.dumps(
            {
                "bench": "candidates_summary",
                "runs": len(everything),
                "median_ms": round(statistics.median(everything), 2),
                "p95_ms": round(_p95(everything), 2),
                "target_median_ms": 60,
                "target_p95_ms": 150,
            }
        ),
        flush=True,
    )
    sys.stdout.flush()
    os._exit(0)  # skip nanobind's reference-leak report at interpreter exit


if __name__ == "__main__":
    main()
