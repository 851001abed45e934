"""Phase I speed: k best routes between seeded random positions about 300 m apart.

Prints JSON lines (nothing else on stdout):

- ``{"bench": "cost_graph", ...}``: building the cost graph of the whole network (what the
  cache keeps per map and profile, built afresh here);
- ``{"bench": "routing", ...}``: per network, over ``--pairs`` start/target pairs: median and
  p95 of ``route_search`` (the cached graph, the whole drivable area) for k routes; medians of
  the k shortest loopless paths alone (``ksp`` on the same graph), and of one networkx
  Dijkstra on a networkx copy of that graph (the yardstick: one Dijkstra in Python); and the
  median ratios search / Dijkstra (``ratio_median``) and k paths / Dijkstra
  (``ratio_k_paths_median``).

    python benchmarks/bench_routing.py [--networks DIR] [--pairs 50] [--k 3] [--seed 1]
"""

from __future__ import annotations

import argparse
import itertools
import json
import random
import statistics
import sys
import time
from pathlib import Path

import networkx as nx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dcpp_sumo.dcpp import cost_graph, ksp, odd  # noqa: E402
from dcpp_sumo.dcpp.drivable import calculate_drivable_area, update_map  # noqa: E402
from dcpp_sumo.dcpp.routing import Location, NoRoute, find_routes, route_search  # noqa: E402
from dcpp_sumo.network.segments import load_segment_map  # noqa: E402

NETWORKS = {
    "tavf-hamburg": "TAVF-Hamburg/network.net.xml.gz",
    "doerpfeldstr": "Doerpfeldstr/net.net.xml.gz",
    "carla-town03": "carla-town03/Town03.net.xml",
}
PAIR_DISTANCE = (270.0, 330.0)  # straight-line distance of a pair [m]


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1000.0


def _p95(values: list[float]) -> float:
    return sorted(values)[min(len(values) - 1, int(0.95 * len(values)))]


def _pairs(segment_map, rng: random.Random, count: int, area) -> list[tuple[Location, Location]]:
    lanes = [
        s
        for s in segment_map
        if s.kind == "lane"
        and area.usable(s.id)
        and "junction" not in s.attributes
        and s.length > 10.0
    ]
    mids = [s.centerline.interpolate(0.5, normalized=True) for s in lanes]
    pairs: list[tuple[Location, Location]] = []
    for _ in range(200 * count):
        if len(pairs) == count:
            break
        i = rng.randrange(len(lanes))
        near = [
            j
            for j, p in enumerate(mids)
            if PAIR_DISTANCE[0] < p.distance(mids[i]) < PAIR_DISTANCE[1]
        ]
        if not near:
            continue
        j = rng.choice(near)
        pair = (
            Location(lanes[i].id, lanes[i].length / 2),
            Location(lanes[j].id, lanes[j].length / 2),
        )
        try:
            find_routes(area, *pair, k=1)
        except NoRoute:
            continue
        pairs.append(pair)
    return pairs


def bench(name: str, path: Path, args: argparse.Namespace) -> list[dict]:
    segment_map = load_segment_map(path)
    profile = odd.load_profile(ROOT / "odd_profiles" / "nominal.toml")
    area = calculate_drivable_area(segment_map, update_map(segment_map, []), profile)
    builds = []
    usable = {sid for sid in segment_map.segments if area.usable(sid)}
    for _ in range(3):
        t0 = time.perf_counter()
        graph = cost_graph.build(area, usable, free=True)
        builds.append(_ms(t0))
    twin = nx.DiGraph()
    twin.add_weighted_edges_from((u, v, e["weight"]) for u, v, e in graph.edges())
    graph_line = {
        "bench": "cost_graph",
        "network": name,
        "nodes": len(graph),
        "edges": twin.number_of_edges(),
        "build_ms": round(min(builds), 2),
        "target_ms": 500,
    }
    pairs = _pairs(segment_map, random.Random(args.seed), args.pairs, area)
    total, dijkstra, paths, ratio, ratio_paths = [], [], [], [], []
    for start, target in pairs:
        t0 = time.perf_counter()
        found = route_search(area, start, target, k=args.k)
        total.append(_ms(t0))
        g = found.graph
        source, sink = g.node_at(start), g.node_at(target)
        t0 = time.perf_counter()
        nx.dijkstra_path(twin, source, sink, weight="weight")
        dijkstra.append(_ms(t0))
        t0 = time.perf_counter()
        enumeration = ksp.shortest_simple_paths(ksp.Weighted(g.succ, g.pred), source, sink)
        list(itertools.islice(enumeration, args.k))
        paths.append(_ms(t0))
        ratio.append(total[-1] / dijkstra[-1])
        ratio_paths.append(paths[-1] / dijkstra[-1])
    route_line = {
        "bench": "routing",
        "network": name,
        "pairs": len(pairs),
        "k": args.k,
        "seed": args.seed,
        "median_ms": round(statistics.median(total), 3),
        "p95_ms": round(_p95(total), 3),
        "dijkstra_median_ms": round(statistics.median(dijkstra), 3),
        "k_paths_median_ms": round(statistics.median(paths), 3),
        "ratio_median": round(statistics.median(ratio), 2),
        "ratio_k_paths_median": round(statistics.median(ratio_paths), 2),
        "target_median_ms": 5,
        "target_p95_ms": 20,
        "target_ratio": 4,
    }
    return [graph_line, route_line]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--networks", type=Path, default=ROOT.parent / "shared" / "networks")
    parser.add_argument("--pairs", type=int, default=50)
    parser.add_argument("--k", type=int, default=3)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--only", nargs="+", choices=sorted(NETWORKS), default=sorted(NETWORKS))
    args = parser.parse_args()
    found = 0
    for name in args.only:
        path = args.networks / NETWORKS[name]
        if not path.exists():
            print(f"skipping {name}: {path} not found", file=sys.stderr)
            continue
        found += 1
        for line in bench(name, path, args):
            print(json.dumps(line), flush=True)
    return 0 if found else 2


if __name__ == "__main__":
    sys.exit(main())
