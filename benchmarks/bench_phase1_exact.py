"""Phase I exact at any distance: ``find_routes`` against an independent whole-graph search.

``find_routes`` (``routing.route_search``) searches the whole drivable area from the graph
cached per map and profile, the request's obstacles applied to copies of what they change,
with the sidetrack enumeration of ``dcpp_sumo.dcpp.ksp`` finished by scipy's Dijkstra. The
reference builds the networkx cost graph of the whole drivable area for the pair
(``routing.build_cost_graph``, one per net and profile for the pairs without obstacle) and
searches it with ``routing.search_routes`` (the reverse Dijkstra in Python, no cache).

Prints JSON lines (nothing else on stdout):

- ``{"bench": "phase1_exact", "network": ...}``: per shared network, over ``--pairs`` seeded
  random pairs per profile (``nominal``, ``urban``), split between ``near`` (lanes 30–300 m
  apart), ``far`` (any two lanes) and ``dcpp`` (an obstacle, the start a few metres behind it,
  the target 30 m past it): how many results of ``find_routes`` equal the reference's (same
  outcome, costs, nodes up to equal-cost ties), how many the single 150 m window that Phase I
  once searched would have got wrong, and the times;
- ``{"bench": "phase1_exact_summary", ...}``: totals, and whether every pair matched.

    python benchmarks/bench_phase1_exact.py [--pairs 120] [--seed 1] [--networks DIR]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dcpp_sumo.dcpp import routing  # noqa: E402
from dcpp_sumo.dcpp.routing import NoRoute  # noqa: E402
from dcpp_sumo.errors import InputError  # noqa: E402
from tests import window_pairs as wp  # noqa: E402

PROFILES = ("nominal", "urban")
SHARES = {"near": 0.4, "far": 0.35, "dcpp": 0.25}  # of --pairs, per profile


def _p95(values: list[float]) -> float | None:
    if not values:
        return None
    return round(sorted(values)[min(len(values) - 1, int(0.95 * len(values)))], 3)


def _median(values: list[float]) -> float | None:
    return round(statistics.median(values), 3) if values else None


def _single_window(pair: wp.Pair) -> list[float] | None:
    """Route costs from the one 150 m window of before (None: NoRoute)."""
    cg = routing.build_cost_graph(
        pair.area, routing.window_around(pair.area, pair.start, pair.target)
    )
    try:
        return [r.cost for r in routing.search_routes(cg, pair.start, pair.target)]
    except NoRoute:
        return None


def _timed(fn, *args):
    """(result, [ms], the NoRoute raised or None)."""
    t0 = time.perf_counter()
    try:
        out, error = fn(*args), None
    except NoRoute as exc:
        out, error = None, exc
    return out, (time.perf_counter() - t0) * 1000.0, error


def measure(name: str, count: int, seed: int, shared: Path) -> dict:
    stats: Counter = Counter()
    ms: dict[str, list[float]] = {"near": [], "far": [], "dcpp": []}
    whole_ms: list[float] = []
    problems: list[str] = []
    for profile_name in PROFILES:
        wp.whole_graph(name, profile_name, shared)  # built once per net and profile, untimed
        for kind, share in SHARES.items():
            for pair in wp.pairs(name, profile_name, kind, round(share * count), seed, shared):
                try:
                    search, t_ours, _ = _timed(
                        routing.route_search, pair.area, pair.start, pair.target
                    )
                    whole, t_whole, _ = _timed(wp.whole_graph_routes, pair)
                except InputError:
                    continue
                result = wp.compare_results(pair, search, whole)
                stats["pairs"] += 1
                stats[f"pairs_{profile_name}"] += 1
                stats["no_route"] += whole is None
                stats["ties"] += result.ties
                if result.problems:
                    problems += [f"{profile_name} {pair.label}: {p}" for p in result.problems]
                else:
                    stats["equal"] += 1
                old = _single_window(pair)
                stats["single_window_wrong"] += (old is None) != (whole is None) or (
                    old is not None
                    and [round(c, 6) for c in old] != [round(r.cost, 6) for r in whole]
                )
                ms[kind].append(t_ours)
                if pair.graph is None:  # whole graph built for this pair (obstacle)
                    whole_ms.append(t_whole)
    return {
        "bench": "phase1_exact",
        "network": name,
        "pairs": stats["pairs"],
        "pairs_by_profile": {p: stats[f"pairs_{p}"] for p in PROFILES},
        "equal": stats["equal"],
        "ties": stats["ties"],
        "no_route": stats["no_route"],
        "single_window_wrong": stats["single_window_wrong"],
        "problems": problems[:5],
        "find_routes_ms_median": {k: _median(v) for k, v in ms.items()},
        "find_routes_ms_p95": {k: _p95(v) for k, v in ms.items()},
        "whole_graph_with_obstacle_ms_median": _median(whole_ms),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--networks", type=Path, default=wp.SHARED)
    parser.add_argument("--pairs", type=int, default=120, help="pairs per net and profile")
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args(argv)
    lines = []
    for name, relative in wp.NETS.items():
        if not (args.networks / relative).exists():
            print(f"{name}: {args.networks / relative} not found, skipped", file=sys.stderr)
            continue
        t0 = time.perf_counter()
        line = measure(name, args.pairs, args.seed, args.networks)
        line["seconds"] = round(time.perf_counter() - t0, 1)
        lines.append(line)
        print(json.dumps(line), flush=True)
    summary = {
        "bench": "phase1_exact_summary",
        "networks": [x["network"] for x in lines],
        "pairs": sum(x["pairs"] for x in lines),
        "equal": sum(x["equal"] for x in lines),
        "single_window_wrong": sum(x["single_window_wrong"] for x in lines),
        "min_pairs_per_network": min((x["pairs"] for x in lines), default=0),
    }
    summary["ok"] = bool(lines) and summary["equal"] == summary["pairs"]
    print(json.dumps(summary))
    return 0 if summary["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
