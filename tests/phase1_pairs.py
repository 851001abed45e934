"""Start/target pairs on the shared networks, and Phase I checked against the reference graph.

Shared by ``tests/test_routing_exact.py`` and ``benchmarks/bench_phase1_exact.py``:

- :func:`pairs`: seeded random pairs of one kind: ``near`` (lanes 30–300 m apart), ``far``
  (any two lanes) or ``dcpp`` (an obstacle on a driving lane, the start a few metres behind
  its blocked stretch, the target 30 m past its front straight ahead, as the CLI places it);
- :func:`compare`: ``route_search`` against networkx on the tests' own reference graph of the
  whole drivable area (``tests/cost_graph_oracle.py``; one per net and profile for the pairs
  without obstacle): the same outcome, the best route its Dijkstra's, every route a path of it
  costing what it says.
"""

from __future__ import annotations

import random
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

from dcpp_sumo.dcpp import routing
from dcpp_sumo.dcpp.drivable import DrivableArea, calculate_drivable_area, lane_obstacle, update_map
from dcpp_sumo.dcpp.routing import Location, NoRoute
from dcpp_sumo.errors import InputError
from dcpp_sumo.network.segments import SegmentMap, load_segment_map
from tests.conftest import SHARED_NETWORKS
from tests.conftest import bundled_profile as profile
from tests.cost_graph_oracle import Oracle, oracle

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
def whole_graph(name: str, profile_name: str, shared: Path = SHARED) -> Oracle:
    return oracle(free_area(name, profile_name, shared))


@dataclass(frozen=True)
class Pair:
    kind: str
    area: DrivableArea
    start: Location
    target: Location
    graph: Oracle | None = field(default=None, compare=False)  # the reference, if shared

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


def _free_pair(area: DrivableArea, kind: str, rng: random.Random, graph: Oracle) -> Pair | None:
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


def searched(pair: Pair, k: int | None = None) -> routing.RouteSearch | None:
    """``route_search`` as ``find_routes`` runs it (None: NoRoute)."""
    try:
        return routing.route_search(pair.area, pair.start, pair.target, k=k)
    except NoRoute:
        return None


@dataclass
class Comparison:
    pair: Pair
    search: routing.RouteSearch | None
    best: float | None  # the reference's cheapest path (edge costs), None: no route
    problems: list[str]


def compare(pair: Pair, k: int | None = None) -> Comparison | None:
    """Phase I against the reference: the same outcome, the cheapest path's cost among the
    routes, every route a path of the reference costing what it says. None when the pair's
    start or target is not drivable."""
    ref = pair.graph if pair.graph is not None else oracle(pair.area)
    if ref.node_at(pair.start) is None or ref.node_at(pair.target) is None:
        return None
    try:
        search = searched(pair, k)
    except InputError:
        return None
    best = ref.k_shortest(pair.start, pair.target, 1)
    return compare_results(pair, search, None if best is None else best[0], ref)


def compare_results(
    pair: Pair, search: routing.RouteSearch | None, best: float | None, ref: Oracle
) -> Comparison:
    """:func:`compare` on results computed already."""
    out = Comparison(pair, search, best, [])
    if (search is None) != (best is None):
        out.problems.append(f"ours {'none' if search is None else 'routes'}, reference "
                            f"{'none' if best is None else 'routes'}")  # fmt: skip
        return out
    if search is None:
        return out
    g = ref.started(pair.start)
    costs = []
    for r in search.routes:
        if not all(g.has_edge(u, v) for u, v in zip(r.nodes, r.nodes[1:], strict=False)):
            out.problems.append(f"rank {r.rank}: not a path of the reference graph")
            return out
        costs.append(ref.edge_cost(g, r.nodes))
        expected = ref.route_cost(g, r)
        if abs(r.cost - expected) > ref.cost_tolerance():
            out.problems.append(f"rank {r.rank}: cost {r.cost} != reference {expected}")
    if abs(min(costs) - best) > COST_TOLERANCE * max(abs(best), 1.0):
        out.problems.append(f"cheapest path {min(costs)} != reference {best}")
    return out
