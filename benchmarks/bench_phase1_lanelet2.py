"""Phase I against Lanelet2: our k = 3 distinct routes vs Lanelet2's one ``shortestPath``.

On four shared networks (the two largest, TAVF-Hamburg and Doerpfeldstr, and two smaller
Bologna ones), each net's segment map is exported with our exporter
(``dcpp_sumo.network.lanelet2_export``) to a temporary ``.osm``, loaded with the real lanelet2
(``UtmProjector`` at the export's origin, German traffic rules for a vehicle, ``RoutingGraph``)
and both tools are timed side by side in this process, interleaved pair by pair (the order
alternating), on the same seeded random start/target lanes: ``dcpp_sumo.dcpp.routing.find_routes``
with k = 3 under the nominal profile (as ``bench_routing.py``), from the middle of the start
lane to the middle of the target lane, and ``RoutingGraph.shortestPath`` between the two
lanes' lanelets (found by their ``sumo:id``). Pairs where either tool finds no route are
drawn again.

Prints JSON lines (nothing else on stdout):

- ``{"bench": "phase1_lanelet2", "network": ...}``: per network, its lane count, medians and
  p95 of both, the ratio of the medians, and the one-time costs (our first call, which builds
  the cached graph; lanelet2's map load and routing graph);
- ``{"bench": "phase1_lanelet2_summary", ...}``: every network's ratio and the worst overall;
  ``ok`` judged as issue 12 sets the goal, on the largest networks only (the
  :data:`JUDGED` measured ones with the most lanes: Hamburg and Doerpfeldstr): their worst
  ratio at most ``target_ratio`` 1.5. The smaller nets' ratios stay in the line, unjudged.

    python benchmarks/bench_phase1_lanelet2.py [--pairs 200] [--seed 1] [--networks DIR]
"""

from __future__ import annotations

import argparse
import gc
import json
import random
import statistics
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dcpp_sumo.dcpp import odd  # noqa: E402
from dcpp_sumo.dcpp.drivable import calculate_drivable_area, update_map  # noqa: E402
from dcpp_sumo.dcpp.routing import Location, NoRoute, find_routes  # noqa: E402
from dcpp_sumo.network.lanelet2_export import export_lanelet2  # noqa: E402
from dcpp_sumo.network.segments import load_segment_map  # noqa: E402

NETWORKS = {
    "tavf-hamburg": "TAVF-Hamburg/network.net.xml.gz",
    "doerpfeldstr": "Doerpfeldstr/net.net.xml.gz",
    "bologna-acosta": "bologna/acosta/acosta_buslanes.net.xml",
    "bologna-pasubio": "bologna/pasubio/pasubio_buslanes.net.xml",
}
K = 3
PROFILE = "nominal"
TARGET_RATIO = 1.5
JUDGED = 2
"""The networks ``ok`` is judged on: this many of the measured ones, those with the most lanes."""
MIN_LENGTH = 10.0  # [m] start and target lanes at least this long


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1000.0


def _p95(values: list[float]) -> float:
    return round(sorted(values)[min(len(values) - 1, int(0.95 * len(values)))], 3)


def _lanelet2_graph(segment_map, directory: Path):
    """(lanelet map, routing graph, export, parse errors, load seconds, graph ms)."""
    import lanelet2
    from lanelet2 import routing, traffic_rules

    export = export_lanelet2(segment_map, directory / "map.osm")
    t0 = time.perf_counter()
    lanelet_map, errors = lanelet2.io.loadRobust(str(export.path), export.projector())
    load_s = time.perf_counter() - t0
    rules = traffic_rules.create(
        traffic_rules.Locations.Germany, traffic_rules.Participants.Vehicle
    )
    t0 = time.perf_counter()
    graph = routing.RoutingGraph(lanelet_map, rules)
    return lanelet_map, graph, export, list(errors), load_s, _ms(t0)


def _time_ours(area, start, target) -> tuple[float, list | None]:
    t0 = time.perf_counter()
    try:
        found = find_routes(area, start, target, k=K)
    except NoRoute:
        found = None
    return _ms(t0), found


def _time_lanelet2(graph, a, b) -> tuple[float, object]:
    t0 = time.perf_counter()
    found = graph.shortestPath(a, b)
    return _ms(t0), found


def measure(name: str, path: Path, pairs: int, seed: int, repeat: int = 3) -> dict:
    segment_map = load_segment_map(path)
    profile = odd.load_profile(ROOT / "odd_profiles" / f"{PROFILE}.toml")
    area = calculate_drivable_area(segment_map, update_map(segment_map, []), profile)
    with tempfile.TemporaryDirectory() as tmp:
        lanelet_map, graph, export, errors, load_s, graph_ms = _lanelet2_graph(
            segment_map, Path(tmp)
        )
    lanelets = {sid: lanelet_map.laneletLayer.get(lid) for sid, lid in export.lanelet_ids.items()}
    lanes = sorted(
        s.id
        for s in segment_map
        if s.kind == "lane"
        and s.id in lanelets
        and area.usable(s.id)
        and "junction" not in s.attributes
        and s.length > MIN_LENGTH
    )
    rng = random.Random(f"{seed}:{name}")
    ours: list[float] = []
    theirs: list[float] = []
    routes: Counter = Counter()
    skipped: Counter = Counter()
    a = lanes[0]
    # the first call builds the cached graph of the map and profile: timed apart
    first_call_ms = round(_time_ours(area, Location(a, 0.0), Location(a, 1.0))[0], 2)
    gc.collect()
    for attempt in range(50 * pairs):
        if len(ours) == pairs:
            break
        a, b = rng.sample(lanes, 2)
        start = Location(a, segment_map[a].length / 2.0)
        target = Location(b, segment_map[b].length / 2.0)
        runs = {
            "ours": lambda: _time_ours(area, start, target),  # noqa: B023 - called right away
            "lanelet2": lambda: _time_lanelet2(graph, lanelets[a], lanelets[b]),  # noqa: B023
        }
        timed: dict[str, list] = {"ours": [], "lanelet2": []}
        for r in range(repeat):  # interleaved, the order alternating
            for tool in ("ours", "lanelet2") if (attempt + r) % 2 == 0 else ("lanelet2", "ours"):
                timed[tool].append(runs[tool]())
            if timed["ours"][-1][1] is None or timed["lanelet2"][-1][1] is None:
                break
        if len(timed["ours"]) < repeat:
            skipped["no_route" if timed["ours"][-1][1] is None else "lanelet2_no_path"] += 1
            continue
        ours.append(min(ms for ms, _ in timed["ours"]))
        theirs.append(min(ms for ms, _ in timed["lanelet2"]))
        routes[len(timed["ours"][0][1])] += 1
    ours_median, theirs_median = statistics.median(ours), statistics.median(theirs)
    return {
        "bench": "phase1_lanelet2",
        "network": name,
        "lanes": sum(1 for s in segment_map if s.kind == "lane"),
        "candidate_lanes": len(lanes),
        "lanelets": len(lanelet_map.laneletLayer),
        "lanelet2_load_errors": len(errors),
        "pairs": len(ours),
        "skipped": dict(sorted(skipped.items())),
        "k": K,
        "profile": PROFILE,
        "seed": seed,
        "repeat": repeat,
        "routes_found": {str(n): routes[n] for n in sorted(routes)},
        "ours_median_ms": round(ours_median, 3),
        "ours_p95_ms": _p95(ours),
        "lanelet2_median_ms": round(theirs_median, 3),
        "lanelet2_p95_ms": _p95(theirs),
        "ratio_median": round(ours_median / theirs_median, 3),
        "pair_ratio_median": round(
            statistics.median(o / t for o, t in zip(ours, theirs, strict=True)), 3
        ),
        "ours_first_call_ms": first_call_ms,
        "lanelet2_load_s": round(load_s, 3),
        "lanelet2_graph_ms": round(graph_ms, 2),
        "export_s": round(export.seconds, 3),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--networks", type=Path, default=ROOT.parent / "shared" / "networks")
    parser.add_argument("--pairs", type=int, default=200, help="timed pairs per network")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=3, help="timings per pair and tool (min)")
    parser.add_argument("--only", nargs="+", choices=list(NETWORKS), default=list(NETWORKS))
    args = parser.parse_args(argv)
    lines = []
    for name in args.only:
        path = args.networks / NETWORKS[name]
        if not path.exists():
            print(f"{name}: {NETWORKS[name]} not found under --networks, skipped", file=sys.stderr)
            continue
        t0 = time.perf_counter()
        line = measure(name, path, args.pairs, args.seed, args.repeat)
        line["seconds"] = round(time.perf_counter() - t0, 1)
        lines.append(line)
        print(json.dumps(line), flush=True)
    print(json.dumps(summarise(lines)))
    return 0 if lines else 2


def summarise(lines: list[dict]) -> dict:
    """The summary line: every network's ratio, the worst overall, and ``ok`` on the
    :data:`JUDGED` largest by lane count."""
    worst = max(lines, key=lambda x: x["ratio_median"], default=None)
    judged = sorted(lines, key=lambda x: (-x["lanes"], x["network"]))[:JUDGED]
    judged_worst = max(judged, key=lambda x: x["ratio_median"], default=None)
    return {
        "bench": "phase1_lanelet2_summary",
        "networks": [x["network"] for x in lines],
        "lanes": {x["network"]: x["lanes"] for x in lines},
        "pairs": sum(x["pairs"] for x in lines),
        "ratio_median": {x["network"]: x["ratio_median"] for x in lines},
        "worst": worst["network"] if worst else None,
        "worst_ratio": worst["ratio_median"] if worst else None,
        "judged": [x["network"] for x in judged],
        "judged_worst": judged_worst["network"] if judged_worst else None,
        "judged_worst_ratio": judged_worst["ratio_median"] if judged_worst else None,
        "target_ratio": TARGET_RATIO,
        "ok": bool(judged) and judged_worst["ratio_median"] <= TARGET_RATIO,
    }


if __name__ == "__main__":
    sys.exit(main())
