"""Start/target pairs on the shared networks, and Phase I on the whole graph to compare with.

Shared by ``tests/test_routing_window.py`` and ``benchmarks/bench_phase1_exact.py``:

- :func:`pairs`: seeded random pairs of one kind: ``near`` (lanes 30–300 m apart), ``far``
  (any two lanes) or ``dcpp`` (an obstacle on a driving lane, the start a few metres behind
  its blocked stretch, the target 30 m past its front straight ahead, as the CLI places it);
- :func:`whole_graph_routes`: the routes of the whole drivable area (one cost graph per net
  and profile for the pairs without obstacle, restored after each search);
- :func:`compare`: the windowed result (``find_routes``) against the whole graph's.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

from dcpp_sumo.dcpp import routing
from dcpp_sumo.dcpp.drivable import DrivableArea, calculate_drivable_area, lane_obstacle, update_map
from dcpp_sumo.dcpp.routing import CostGraph, Location, NoRoute, Route
from dcpp_sumo.errors import InputError
from dcpp_sumo.network.segments import SegmentMap, load_segment_map
from tests.conftest import SHARED_NETWORKS
from tests.conftest import bundled_profile as profile

SHARED = SHARED_NETWORKS
NETS = {
    "carla-town03": "carla-town03/Town03.net.xml",
    "bologna-acosta": "bologna/acosta/acosta_buslanes.net.xml",
    "bologna-pasubio": "bologna/pasubio/pasubio_buslanes.net.xml",
    "doerpfeldstr": "Doerpfeldstr/net.net.xml.gz",
    "tavf-hamburg": "TAVF-Hamburg/network.net.xml.gz",
}
KINDS = ("near", "far", "dcpp")
NEAR = (30.0, 300.0)  # [m] between the lanes' midpoints
COST_TOLERANCE = 1e-9  # relative


@cache
def segment_map(name: str, shared: Path = SHARED) -> SegmentMap:
    return load_segment_map(shared / NETS[name])


@cache
def free_area(name: str, profile_name: str, shared: Path = SHARED) -> DrivableArea:
    m = segment_map(name, shared)
    return calculate_drivable_area(m, update_map(m, []), profile(profile_name))


@cache
def whole_graph(name: str, profile_name: str, shared: Path = SHARED) -> CostGraph:
    return routing.build_cost_graph(free_area(name, profile_name, shared))


@dataclass(frozen=True)
class Pair:
    kind: str
    area: DrivableArea
    start: Location
    target: Location
    graph: CostGraph | None = field(default=None, compare=False)  # the whole graph, if shared

    @property
    def label(self) -> str:
        s, t = self.start, self.target
        return f"{self.kind} {s.segment}:{s.pos:.1f} -> {t.segment}:{t.pos:.1f}"


def _lanes(area: DrivableArea, driving: bool = False) -> list[str]:
    return sorted(
        s.id
        for s in area.segment_map
        if s.kind == "lane"
        and area.usable(s.id)
        and "junction" not in s.attributes
        and s.length > 10.0
        and (not driving or s.has("driving"))
    )


def pairs(
    name: str, profile_name: str, kind: str, count: int, seed: int, shared: Path = SHARED
) -> list[Pair]:
    """``count`` pairs of ``kind`` on net ``name`` under ``profile_name``, seeded."""
    rng = random.Random(f"{seed}:{name}:{profile_name}:{kind}")
    area = free_area(name, profile_name, shared)
    out: list[Pair] = []
    for _ in range(50 * count):
        if len(out) == count:
            break
        pair = _dcpp_pair(name, profile_name, rng, shared) if kind == "dcpp" else None
        if kind != "dcpp":
            pair = _free_pair(area, kind, rng, whole_graph(name, profile_name, shared))
        if pair is not None:
            out.append(pair)
    return out


def _free_pair(area: DrivableArea, kind: str, rng: random.Random, graph: CostGraph) -> Pair | None:
    m = area.segment_map
    lanes = _lanes(area)
    a = rng.choice(lanes)
    if kind == "near":
        mid = m[a].centerline.interpolate(0.5, normalized=True)
        lanes = [
            b
            for b in lanes
            if NEAR[0] <= m[b].centerline.interpolate(0.5, normalized=True).distance(mid) <= NEAR[1]
        ]
        if not lanes:
            return None
    b = rng.choice(lanes)
    if a == b:
        return None
    start = Location(a, round(rng.uniform(0.0, m[a].length), 2))
    target = Location(b, round(rng.uniform(0.0, m[b].length), 2))
    return Pair(kind, area, start, target, graph)


def _dcpp_pair(name: str, profile_name: str, rng: random.Random, shared: Path) -> Pair | None:
    m = segment_map(name, shared)
    lane = rng.choice(_lanes(free_area(name, profile_name, shared), driving=True))
    length = m[lane].length
    if length < 15.0:
        return None
    pos = rng.uniform(12.0, length)
    overlay = update_map(m, [lane_obstacle(m, lane, pos, 5.0)])
    area = calculate_drivable_area(m, overlay, profile(profile_name))
    start = Location(lane, overlay.blocked[lane][0] - rng.uniform(0.5, 5.0))
    if start.pos < 0.0:
        return None
    ahead = routing.straight_ahead(m, lane, pos + 40.0)
    target = routing.target_past(m, ahead, lane, pos, area.profile.target_distance)
    return Pair("dcpp", area, start, target)


def windowed(pair: Pair, k: int | None = None) -> routing.RouteSearch | None:
    """``route_search`` as ``find_routes`` runs it (None: NoRoute)."""
    try:
        return routing.route_search(pair.area, pair.start, pair.target, k=k)
    except NoRoute:
        return None


def whole_graph_routes(pair: Pair, k: int | None = None) -> list[Route] | None:
    """The whole drivable area's routes (None: NoRoute)."""
    cg = pair.graph if pair.graph is not None else routing.build_cost_graph(pair.area)
    source = cg.node_at(pair.start)
    saved = {  # search_routes re-weights the start node's moves in place
        v: (d["d"], d["weight"])
        for v, d in cg.graph.succ[source].items()
        if d["move"] == "successor"
    }
    try:
        return routing.search_routes(cg, pair.start, pair.target, k=k)
    except NoRoute:
        return None
    finally:
        for v, (d, w) in saved.items():
            cg.graph.succ[source][v].update(d=d, weight=w)


@dataclass
class Comparison:
    pair: Pair
    search: routing.RouteSearch | None
    whole: list[Route] | None
    problems: list[str]
    ties: int = 0  # routes whose nodes differ between two equal-cost options


def compare(pair: Pair, k: int | None = None) -> Comparison | None:
    """Windowed against whole graph: the same outcome, costs, and nodes (up to equal-cost
    ties). None when the pair's start or target is not drivable."""
    try:
        search, whole = windowed(pair, k), whole_graph_routes(pair, k)
    except InputError:
        return None
    return compare_results(pair, search, whole)


def compare_results(
    pair: Pair, search: routing.RouteSearch | None, whole: list[Route] | None
) -> Comparison:
    """:func:`compare` on results computed already."""
    out = Comparison(pair, search, whole, [])
    if (search is None) != (whole is None):
        out.problems.append(f"windowed {'none' if search is None else 'routes'}, whole "
                            f"{'none' if whole is None else 'routes'}")  # fmt: skip
        return out
    if search is None:
        return out
    mine, theirs = list(search.routes), whole
    costs_a, costs_b = [r.cost for r in mine], [r.cost for r in theirs]
    if len(mine) != len(theirs) or any(
        abs(a - b) > COST_TOLERANCE * max(abs(b), 1.0)
        for a, b in zip(costs_a, costs_b, strict=True)
    ):
        out.problems.append(f"costs {costs_a} != whole graph {costs_b}")
        return out
    inside = search.graph.graph
    for a, b in zip(mine, theirs, strict=True):
        if a.nodes != b.nodes:
            # the same cost (checked above): two equal options the enumeration may order either
            # way, provided the whole graph's one is in the window too
            if not all(n in inside for n in b.nodes):
                out.problems.append(f"rank {a.rank}: the whole graph's route leaves the window")
            out.ties += 1
    return out
