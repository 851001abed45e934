"""Phase I exact at any distance: ``find_routes`` against an independent reference graph.

``find_routes`` (``routing.route_search``) searches the whole drivable area from the graph
cached per map and profile, the request's obstacles applied to copies of what they change,
with the sidetrack enumeration of ``dcpp_sumo.dcpp.ksp`` finished by scipy's Dijkstra. The
reference is the tests' own networkx graph of the whole drivable area
(``tests/cost_graph_oracle.py``, built from the map, overlay and profile by the documented
rules; one per net and profile for the pairs without obstacle) and networkx's Dijkstra on it.

Prints JSON lines (nothing else on stdout):

- ``{"bench": "phase1_exact", "network": ...}``: per shared network, over ``--pairs`` seeded
  random pairs per profile (``nominal``, ``urban``), split between ``near`` (lanes 30–300 m
  apart), ``far`` (any two lanes) and ``dcpp`` (an obstacle, the start a few metres behind it,
  the target 30 m past it): how many results of ``find_routes`` agree with the reference (same
  outcome, the cheapest path's cost, every route a path of the reference costing what it
  says), and the times;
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

from dcpp_sumo.errors import InputError  # noqa: E402
from tests import phase1_pairs as wp  # noqa: E402
from tests.cost_graph_oracle import oracle  # noqa: E402

PROFILES = ("nominal", "urban")
SHARES = {"near": 0.4, "far": 0.35, "dcpp": 0.25}  # of --pairs, per profile


def _p95(values: list[float]) -> float | None:
    if not values:
        return None
    return round(sorted(values)[min(len(values) - 1, int(0.95 * len(values)))], 3)


def _median(values: list[float]) -> float | None:
    return round(statistics.median(values), 3) if values else None


def _timed(fn, *args):
    """(result, [ms])."""
    t0 = time.perf_counter()
    out = fn(*args)
    return out, (time.perf_counter() - t0) * 1000.0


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
                    search, t_ours = _timed(wp.searched, pair)
                except InputError:
                    continue
                given = pair.graph is not None
                ref, t_ref = (pair.graph, 0.0) if given else _timed(oracle, pair.area)
                if ref.node_at(pair.start) is None or ref.node_at(pair.target) is None:
                    continue
                best = ref.k_shortest(pair.start, pair.target, 1)
                result = wp.compare_results(pair, search, None if best is None else best[0], ref)
                stats["pairs"] += 1
                stats[f"pairs_{profile_name}"] += 1
                stats["no_route"] += best is None
                if result.problems:
                    problems += [f"{profile_name} {pair.label}: {p}" for p in result.problems]
                else:
                    stats["equal"] += 1
                ms[kind].append(t_ours)
                if pair.graph is None:  # reference built for this pair (obstacle)
                    whole_ms.append(t_ref)
    return {
        "bench": "phase1_exact",
        "network": name,
        "pairs": stats["pairs"],
        "pairs_by_profile": {p: stats[f"pairs_{p}"] for p in PROFILES},
        "equal": stats["equal"],
        "no_route": stats["no_route"],
        "problems": problems[:5],
        "find_routes_ms_median": {k: _median(v) for k, v in ms.items()},
        "find_routes_ms_p95": {k: _p95(v) for k, v in ms.items()},
        "reference_with_obstacle_ms_median": _median(whole_ms),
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
        "min_pairs_per_network": min((x["pairs"] for x in lines), default=0),
    }
    summary["ok"] = bool(lines) and summary["equal"] == summary["pairs"]
    print(json.dumps(summary))
    return 0 if summary["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
