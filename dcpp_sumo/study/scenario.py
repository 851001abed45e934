"""Scenario files: the network, demand, ego, obstacles, operator and strategies of a study.

A scenario (TOML, documented key by key in ``docs/scenario.md``) is loaded and validated once
by :func:`load_scenario` into an immutable :class:`Scenario`::

    [network]
    net = "../networks/urban_street/net.net.xml"   # paths relative to the scenario file
    [demand]
    random_trips = { period = 2.0, fringe_factor = 5 }
    [ego]
    from = "Wstub"
    to = "Estub"
    [[obstacle]]
    lane = "E0_1"
    pos = 100.0
    [odd]
    profile = "../odd_profiles/paper.toml"
    [operator]
    policy = "recommended"
    [simulation]
    end = 1200.0

Every problem is an :class:`~dcpp_sumo.errors.InputError` whose message is
``"<scenario file>: <key path>: <reason>"`` (``obstacle[0].pos: 520 m is beyond lane E0_1
(length 398.2 m)``). Lanes, edges and the ego's route are checked against the net, read with
:func:`~dcpp_sumo.network.sumo_reader.read_net`; the ODD profile is loaded with
:func:`~dcpp_sumo.dcpp.odd.load_profile` and the operator table is validated by
:func:`~dcpp_sumo.operators.remote_operator.operator_from_config`. Nothing here runs SUMO.
"""

from __future__ import annotations

import difflib
import itertools
import re
from collections import defaultdict, deque
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from dcpp_sumo import resources, validate
from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.assistance_settings import AssistanceConfig
from dcpp_sumo.errors import InputError, located
from dcpp_sumo.ids import DEFAULT_EGO_ID
from dcpp_sumo.network.sumo_reader import NetRecord, read_additional, read_net
from dcpp_sumo.operators import remote_operator as ro
from dcpp_sumo.run import strategies as registry
from dcpp_sumo.study import fleet

if TYPE_CHECKING:
    from dcpp_sumo.dcpp.planning import Vehicle

DEFAULT_PROFILE = resources.folder("odd_profiles") / "paper.toml"
"""The ODD profile of a scenario without ``[odd] profile``: the paper's proof of concept."""
UNTIL_END = -1.0
"""``obstacle.duration`` for an obstacle that stays until the end of the simulation."""

OBSTACLE_KINDS: dict[str, str] = {
    "parked_vehicle": "a vehicle parked in the lane (double parking, delivery)",
    "breakdown": "a vehicle broken down in the lane",
    "construction": "a construction site closing the lane",
}
"""Obstacle kind → meaning."""
DEPART_LANES = ("best", "first", "free", "random", "allowed")
"""SUMO's ``departLane`` words accepted for ``ego.depart_lane`` (besides a lane index)."""
DEFAULT_LOGNORMAL = ro.LogNormal(median=8.0, sigma=0.5)
"""``operator.response_time`` when the scenario gives none [s]."""
DEFAULT_POLICY = "recommended"

_TOP_KEYS = {
    "name",
    "description",
    "network",
    "demand",
    "ego",
    "obstacle",
    "assistance",
    "odd",
    "operator",
    "simulation",
    *fleet.TABLES,
}
_NETWORK_KEYS = {"net", "additional", "prepare"}
_DEMAND_KEYS = {"route_files", "random_trips", "scale"}
_TRIPS_KEYS = {"period", "fringe_factor", "begin", "end", "min_distance"}
_EGO_KEYS = {"id", "from", "to", "route", "depart", "depart_lane", "vtype"}
_VTYPE_KEYS = {"length", "width", "min_turning_radius", "max_speed", "accel", "decel"}
_OBSTACLE_KEYS = {"id", "lane", "pos", "length", "width", "begin", "duration", "kind"}
_ASSISTANCE_KEYS = {f.name for f in fields(AssistanceConfig)}
_ODD_KEYS = {"profile"}
_SIMULATION_KEYS = {"end", "step_length", "seed", "strategies"}


# --- the values ------------------------------------------------------------------------------


@dataclass(frozen=True)
class NetworkSpec:
    """The SUMO net and additional files (absolute paths); ``prepare``: add opposite lanes."""

    net: Path
    additional: tuple[Path, ...] = ()
    prepare: bool = True


@dataclass(frozen=True)
class RandomTrips:
    """SUMO's ``randomTrips.py`` options: a trip every ``period`` [s] from ``begin`` to
    ``end`` [s]; ``fringe_factor`` weights fringe edges (a number or ``"max"``);
    ``min_distance`` [m] between start and end. Seeded by ``simulation.seed``."""

    period: float
    end: float
    fringe_factor: float | str = 1.0
    begin: float = 0.0
    min_distance: float = 0.0


@dataclass(frozen=True)
class DemandSpec:
    """Background traffic: route files and/or random trips, scaled by ``scale`` (SUMO --scale)."""

    route_files: tuple[Path, ...] = ()
    random_trips: RandomTrips | None = None
    scale: float = 1.0


@dataclass(frozen=True)
class VehicleType:
    """The ego's size [m], minimum turning radius [m], top speed [m/s], accel/decel [m/s²]."""

    length: float = 4.6
    width: float = 1.9
    min_turning_radius: float = 5.0
    max_speed: float = 13.9
    accel: float = 2.6
    decel: float = 4.5

    def planning_vehicle(self) -> Vehicle:
        """The footprint and turning radius as :class:`dcpp_sumo.dcpp.planning.Vehicle`."""
        from dcpp_sumo.dcpp.planning import Vehicle

        return Vehicle(self.length, self.width, self.min_turning_radius)


@dataclass(frozen=True)
class EgoSpec:
    """The automated ego: from edge ``from_edge`` to ``to_edge``, or along ``route`` (edge ids);
    departs at ``depart`` [s] on ``depart_lane`` (a SUMO word or a lane index)."""

    from_edge: str
    to_edge: str
    route: tuple[str, ...] | None = None
    depart: float = 0.0
    depart_lane: str | int = "best"
    vtype: VehicleType = VehicleType()
    id: str = DEFAULT_EGO_ID


@dataclass(frozen=True)
class ObstacleSpec:
    """A standing obstacle on ``lane``, front at ``pos`` [m] (SUMO stop ``endPos``), ``length``
    and ``width`` [m] (None: from the lane), from ``begin`` [s] for ``duration`` [s]
    (:data:`UNTIL_END`: until the end)."""

    id: str
    lane: str
    pos: float
    length: float = 5.0
    width: float | None = None
    begin: float = 0.0
    duration: float = UNTIL_END
    kind: str = "parked_vehicle"
    process: int | None = None
    """The index of the ``[[obstacle_process]]`` that placed it (None: listed in the file)."""

    @property
    def edge(self) -> str:
        """The edge id of ``lane``."""
        return self.lane.rsplit("_", 1)[0]

    @property
    def lane_index(self) -> int:
        """The index of ``lane`` on its edge."""
        return int(self.lane.rsplit("_", 1)[1])

    @property
    def end(self) -> float | None:
        """When the lane is free again [s]; None when the obstacle stays until the end."""
        return None if self.duration == UNTIL_END else self.begin + self.duration


@dataclass(frozen=True)
class OperatorSpec:
    """The simulated remote operator: ``policy`` (a name in ``remote_operator.POLICIES``), its
    ``response_time`` distribution [s], one-way ``latency`` [s], ``preference_order``."""

    policy: str = DEFAULT_POLICY
    response_time: ro.ResponseTime = DEFAULT_LOGNORMAL
    latency: float = 0.0
    preference_order: tuple[str, ...] = ()

    def build(self, seed: int) -> ro.RemoteOperator:
        """A fresh :class:`~dcpp_sumo.operators.remote_operator.RemoteOperator` seeded with
        ``seed``."""
        params = {"preference_order": self.preference_order} if self.preference_order else {}
        return ro.RemoteOperator(self.policy, self.response_time, seed, self.latency, params)


@dataclass(frozen=True)
class SimulationSpec:
    """End time and step length [s], the seed of SUMO and random trips, the strategies."""

    end: float
    step_length: float = 0.1
    seed: int = 42
    strategies: tuple[str, ...] = field(default_factory=registry.defaults)


@dataclass(frozen=True, eq=False)
class Scenario:
    """An immutable, validated scenario. Compare two scenarios by :meth:`resolved`."""

    source: Path
    name: str
    description: str
    network: NetworkSpec
    demand: DemandSpec
    ego: EgoSpec
    obstacles: tuple[ObstacleSpec, ...]
    assistance: AssistanceConfig
    odd: odd.OddProfile
    operator: OperatorSpec
    simulation: SimulationSpec
    fleet: fleet.FleetSetup = fleet.NO_FLEET

    @property
    def shared_centre(self) -> bool:
        """Requests go to a control centre: the fleet tables ask for one, or the operator is
        a person (``[operator] policy = "human"``: a centre with a seat)."""
        return self.fleet.shared_centre or self.operator.policy == ro.HUMAN

    def with_overrides(
        self, *, seed: int | None = None, strategies: Sequence[str] | None = None
    ) -> Scenario:
        """A new scenario with another seed and/or strategies (the CLI's ``--seed``,
        ``--strategy``), validated like the file's values; ``self`` is unchanged."""
        source = f"{self.source} (override)"
        sim = self.simulation
        obstacles = self.obstacles
        if seed is not None:
            sim = replace(sim, seed=_seed(seed, source, "simulation.seed"))
        if seed is not None and self.fleet.processes:  # the processes draw with the seed
            listed = tuple(o for o in obstacles if o.process is None)
            obstacles = listed + _process_obstacles(
                self.fleet, _cached_net(self.network.net), self.odd.vehicle_class,
                sim, [EGO_SUMO_ID, self.ego.id, *(o.id for o in listed)], listed,
            )  # fmt: skip
        if strategies is not None:
            names = [strategies] if isinstance(strategies, str) else list(strategies)
            sim = replace(sim, strategies=_strategies(names, source, "simulation.strategies"))
        return replace(self, simulation=sim, obstacles=obstacles)

    def resolved(self) -> dict[str, Any]:
        """Every value after defaults as plain JSON-able data (paths as absolute strings).

        The result is itself a valid scenario document: :func:`parse_scenario` of it gives the
        same scenario. Optional values that are not set (obstacle ``width``, ``random_trips``,
        ``preference_order``) are left out.
        """
        return {
            "name": self.name,
            "description": self.description,
            "network": {
                "net": str(self.network.net),
                "additional": [str(p) for p in self.network.additional],
                "prepare": self.network.prepare,
            },
            "demand": _resolved_demand(self.demand),
            "ego": _resolved_ego(self.ego),
            "obstacle": [
                _drop_none({k: v for k, v in asdict(o).items() if k != "process"})
                for o in self.obstacles
                if o.process is None
            ],
            "assistance": asdict(self.assistance),
            "odd": {"profile": self.odd.source},
            "operator": _resolved_operator(self.operator),
            "simulation": {
                "end": self.simulation.end,
                "step_length": self.simulation.step_length,
                "seed": self.simulation.seed,
                "strategies": list(self.simulation.strategies),
            },
            **self.fleet.resolved(),
        }


def _drop_none(table: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in table.items() if v is not None}


def _resolved_demand(demand: DemandSpec) -> dict[str, Any]:
    out: dict[str, Any] = {"route_files": [str(p) for p in demand.route_files]}
    if demand.random_trips is not None:
        out["random_trips"] = asdict(demand.random_trips)
    out["scale"] = demand.scale
    return out


def _resolved_ego(ego: EgoSpec) -> dict[str, Any]:
    out: dict[str, Any] = {"id": ego.id}
    if ego.route is not None:
        out["route"] = list(ego.route)
    else:
        out["from"], out["to"] = ego.from_edge, ego.to_edge
    out.update(depart=ego.depart, depart_lane=ego.depart_lane, vtype=asdict(ego.vtype))
    return out


def _resolved_operator(op: OperatorSpec) -> dict[str, Any]:
    out: dict[str, Any] = {
        "policy": op.policy,
        "response_time": ro.distribution_to_config(op.response_time),
        "latency": op.latency,
    }
    if op.preference_order:
        out["preference_order"] = list(op.preference_order)
    return out


# --- the scenario's own value rules (on top of dcpp_sumo.validate) ---------------------------

EGO_SUMO_ID = DEFAULT_EGO_ID
"""The default ego id (``DEFAULT_EGO_ID``), kept free of obstacles as the ego's ``id`` is
(the run inserts the ego into SUMO under ``ego.id``)."""
MAX_SEED = 2**31 - 1
"""SUMO's ``--seed`` is a signed 32-bit integer."""
UNSAFE_ID = re.compile(r"[<>&\"'\s\x00-\x1f\x7f]")
"""Characters a vehicle id may not hold: XML markup, quotes, whitespace and control
characters (SUMO's ids and the route files the run writes)."""


def _seed(value: Any, source: str, key: str) -> int:
    return validate.integer(value, source, key, maximum=MAX_SEED)  # SUMO's seed


def _vehicle_id(value: Any, source: str, key: str) -> str:
    name = validate.string(value, source, key)
    bad = UNSAFE_ID.search(name)
    if bad:
        reason = f"{name!r} holds {bad.group()!r} (no <, >, &, quotes, spaces or control "
        raise validate.fail(source, key, reason + "characters in a SUMO id)")
    return name


def _file(value: Any, base: Path, source: str, key: str) -> Path:
    path = (base / Path(validate.string(value, source, key)).expanduser()).resolve()
    if not path.is_file():
        reason = (
            "is a folder, not a file"
            if path.is_dir()
            else "not a regular file"
            if path.exists()
            else "file not found"
        )
        raise validate.fail(source, key, f"{reason}: {path}")
    return path


def _sumo_file(value: Any, base: Path, source: str, key: str) -> Path:
    """:func:`_file` of a file that SUMO gets in a comma-separated list (no comma in it)."""
    path = _file(value, base, source, key)
    if "," in str(path):
        raise validate.fail(
            source, key, f"SUMO cannot load a file whose path holds a comma: {path}"
        )
    return path


def _files(value: Any, base: Path, source: str, key: str) -> tuple[Path, ...]:
    items = validate.array(value, source, key)
    return tuple(_sumo_file(v, base, source, f"{key}[{i}]") for i, v in enumerate(items))


def _strategies(value: Any, source: str, key: str) -> tuple[str, ...]:
    names = validate.names(value, source, key, registry.names(), "strategy")
    if not names:
        raise validate.fail(
            source, key, f"empty (give one or more of: {', '.join(registry.names())})"
        )
    return names


# --- the net ---------------------------------------------------------------------------------


def _not_in_net(kind: str, name: str, candidates: Sequence[str], net: NetRecord) -> str:
    close = difflib.get_close_matches(name, candidates, n=3)
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    return f"{kind} {name!r} is not in {net.path}{hint}"


def _edge(value: Any, net: NetRecord, vclass: str, source: str, key: str) -> str:
    edge_id = validate.string(value, source, key)
    edge = net.edges.get(edge_id)
    if edge is None:
        normal = [e.id for e in net.edges.values() if e.function == "normal"]
        raise validate.fail(source, key, _not_in_net("edge", edge_id, normal, net))
    if edge.function != "normal":
        raise validate.fail(source, key, f"edge {edge_id} is {edge.function}, not a normal edge")
    if not any(vclass in net.lanes[lane].allowed for lane in edge.lanes):
        raise validate.fail(
            source, key, f"edge {edge_id} has no lane that vehicle class {vclass} may use"
        )
    return edge_id


def edge_graph(net: NetRecord, vclass: str) -> dict[str, frozenset[str]]:
    """Edge → the edges a vehicle of ``vclass`` can drive on to, from the net's connections.

    A connection counts when both its lanes are on normal edges and allow ``vclass``.
    """
    normal = {e.id for e in net.edges.values() if e.function == "normal"}
    graph: dict[str, set[str]] = defaultdict(set)
    for c in net.connections:
        a, b = net.lanes.get(c.from_lane), net.lanes.get(c.to_lane)
        if a is None or b is None or a.edge not in normal or b.edge not in normal:
            continue
        if vclass in a.allowed and vclass in b.allowed:
            graph[a.edge].add(b.edge)
    return {edge: frozenset(nexts) for edge, nexts in graph.items()}


def reachable(graph: Mapping[str, frozenset[str]], start: str) -> set[str]:
    """Edges reachable from ``start`` (``start`` included), breadth first."""
    seen, queue = {start}, deque([start])
    while queue:
        for nxt in graph.get(queue.popleft(), ()):
            if nxt not in seen:
                seen.add(nxt)
                queue.append(nxt)
    return seen


# --- the sections ----------------------------------------------------------------------------


def _network(data: Mapping[str, Any], base: Path, source: str) -> tuple[NetworkSpec, NetRecord]:
    table = validate.section(data, "network", _NETWORK_KEYS, source)
    net_path = _sumo_file(
        validate.required(table, "net", source, "network", "required: the SUMO .net.xml"),
        base,
        source,
        "network.net",
    )
    additional = _files(table.get("additional", []), base, source, "network.additional")
    prepare = validate.boolean(table.get("prepare", True), source, "network.prepare")
    net = _cached_net(net_path)
    for path in additional:  # lanes of stops and parking areas exist in the net
        _checked_additional(path, net_path)
    return NetworkSpec(net_path, additional, prepare), net


_NET_CACHE: dict[tuple, NetRecord] = {}
_ADDITIONAL_CHECKED: set[tuple] = set()
NET_CACHE_SIZE = 4
"""Nets kept in memory while validating: a sweep parses its base scenario many times."""


def _stamp(path: Path) -> tuple:
    st = path.stat()
    return (str(path), st.st_mtime_ns, st.st_size)


def _cached_net(path: Path) -> NetRecord:
    """read_net, reusing the record while the file is unchanged (same mtime and size), and
    through the disk cache of records (``resources.net_cache``: by content) the first time."""
    key = _stamp(path)
    if key not in _NET_CACHE:
        if len(_NET_CACHE) >= NET_CACHE_SIZE:
            _NET_CACHE.pop(next(iter(_NET_CACHE)))
        _NET_CACHE[key] = read_net(path, cache=resources.net_cache())
    return _NET_CACHE[key]


def _checked_additional(path: Path, net_path: Path) -> None:
    key = (_stamp(path), _stamp(net_path))
    if key not in _ADDITIONAL_CHECKED:
        read_additional([path], _cached_net(net_path))
        _ADDITIONAL_CHECKED.add(key)


def _random_trips(value: Any, end: float, source: str) -> RandomTrips:
    key = "demand.random_trips"
    table = validate.table(value, source, key)
    validate.check_keys(table, _TRIPS_KEYS, source, key)
    period = validate.required(table, "period", source, key, "a trip every period seconds")
    fringe = table.get("fringe_factor", 1.0)
    if fringe != "max":
        fringe = validate.number(fringe, source, f"{key}.fringe_factor", positive=True)
    trips = RandomTrips(
        period=validate.number(period, source, f"{key}.period", positive=True),
        fringe_factor=fringe,
        begin=validate.number(table.get("begin", 0.0), source, f"{key}.begin"),
        end=validate.number(table.get("end", end), source, f"{key}.end"),
        min_distance=validate.number(table.get("min_distance", 0.0), source, f"{key}.min_distance"),
    )
    if trips.end <= trips.begin:
        raise validate.fail(
            source, f"{key}.end", f"must be > begin ({trips.begin:g} s), got {trips.end:g}"
        )
    return trips


def _demand(data: Mapping[str, Any], base: Path, end: float, source: str) -> DemandSpec:
    table = validate.section(data, "demand", _DEMAND_KEYS, source)
    trips = table.get("random_trips")
    return DemandSpec(
        route_files=_files(table.get("route_files", []), base, source, "demand.route_files"),
        random_trips=None if trips is None else _random_trips(trips, end, source),
        scale=validate.number(table.get("scale", 1.0), source, "demand.scale", positive=True),
    )


def _vtype(value: Any, source: str) -> VehicleType:
    table = validate.table(value, source, "ego.vtype")
    validate.check_keys(table, _VTYPE_KEYS, source, "ego.vtype")
    return replace(
        VehicleType(),
        **{
            k: validate.number(v, source, f"ego.vtype.{k}", positive=True) for k, v in table.items()
        },
    )


def _route(
    table: Mapping[str, Any], net: NetRecord, vclass: str, source: str
) -> tuple[str, str, tuple[str, ...] | None]:
    """(from, to, explicit route or None), checked against the net's connections."""
    graph = edge_graph(net, vclass)
    if "route" in table:
        if "from" in table or "to" in table:
            raise validate.fail(source, "ego.route", "give either ego.route or ego.from and ego.to")
        items = validate.array(table["route"], source, "ego.route")
        if not items:
            raise validate.fail(source, "ego.route", "empty (list the edges the ego drives)")
        route = tuple(_edge(e, net, vclass, source, f"ego.route[{i}]") for i, e in enumerate(items))
        for i, (a, b) in enumerate(itertools.pairwise(route), 1):
            if b not in graph.get(a, ()):
                raise validate.fail(
                    source,
                    f"ego.route[{i}]",
                    f"no connection from {a} to {b} for vehicle class {vclass}",
                )
        return route[0], route[-1], route
    start = validate.required(
        table, "from", source, "ego", "give ego.from and ego.to, or ego.route"
    )
    start = _edge(start, net, vclass, source, "ego.from")
    goal = _edge(
        validate.required(table, "to", source, "ego", "required with ego.from"),
        net,
        vclass,
        source,
        "ego.to",
    )
    if goal not in reachable(graph, start):
        raise validate.fail(
            source,
            "ego.to",
            f"edge {goal} is not reachable from {start} for vehicle class {vclass}",
        )
    return start, goal, None


def _depart_lane(value: Any, net: NetRecord, edge: str, vclass: str, source: str) -> str | int:
    key = "ego.depart_lane"
    if isinstance(value, str):
        if value not in DEPART_LANES:
            valid = ", ".join(DEPART_LANES)
            raise validate.fail(
                source, key, f"unknown value {value!r} (valid: {valid} or a lane index)"
            )
        return value
    index = validate.integer(value, source, key)
    lanes = net.edges[edge].lanes
    if index >= len(lanes):
        raise validate.fail(source, key, f"edge {edge} has lanes 0..{len(lanes) - 1}, got {index}")
    if vclass not in net.lanes[lanes[index]].allowed:
        raise validate.fail(
            source, key, f"lane {lanes[index]} does not allow vehicle class {vclass}"
        )
    return index


def _ego(data: Mapping[str, Any], net: NetRecord, vclass: str, end: float, source: str) -> EgoSpec:
    table = validate.section(data, "ego", _EGO_KEYS, source)
    start, goal, route = _route(table, net, vclass, source)
    depart = validate.number(table.get("depart", 0.0), source, "ego.depart")
    if depart >= end:
        raise validate.fail(
            source, "ego.depart", f"must be < simulation.end ({end:g} s), got {depart:g}"
        )
    return EgoSpec(
        from_edge=start,
        to_edge=goal,
        route=route,
        depart=depart,
        depart_lane=_depart_lane(table.get("depart_lane", "best"), net, start, vclass, source),
        vtype=_vtype(table.get("vtype", {}), source),
        id=_vehicle_id(table.get("id", "ego"), source, "ego.id"),
    )


def _obstacle_lane(value: Any, net: NetRecord, source: str, key: str) -> str:
    lane_id = validate.string(value, source, key)
    lane = net.lanes.get(lane_id)
    if lane is None:
        edge = net.edges.get(lane_id.rsplit("_", 1)[0])
        if edge is not None:
            reason = f"lane {lane_id!r} is not in {net.path} (edge {edge.id} has lanes "
            raise validate.fail(source, key, reason + f"{', '.join(edge.lanes)})")
        normal = [n for n, rec in net.lanes.items() if rec.function == "normal"]
        raise validate.fail(source, key, _not_in_net("lane", lane_id, normal, net))
    if lane.function != "normal":
        raise validate.fail(source, key, f"lane {lane_id} is {lane.function}, not on a normal edge")
    return lane_id


def _duration(value: Any, source: str, key: str) -> float:
    """A duration > 0 [s], or :data:`UNTIL_END` (-1)."""
    if not isinstance(value, bool) and value == UNTIL_END:
        return UNTIL_END
    try:
        return validate.number(value, source, key, positive=True)
    except InputError as exc:
        if "must be > 0" not in str(exc):
            raise
        raise validate.fail(
            source, key, f"must be > 0 or -1 (until the end), got {value:g}"
        ) from exc


def _obstacle(i: int, value: Any, net: NetRecord, end: float, source: str) -> ObstacleSpec:
    key = f"obstacle[{i}]"
    table = validate.table(value, source, key)
    validate.check_keys(table, _OBSTACLE_KEYS, source, key)
    lane = _obstacle_lane(
        validate.required(table, "lane", source, key, "required: the lane id"),
        net,
        source,
        f"{key}.lane",
    )
    pos = validate.number(
        validate.required(table, "pos", source, key, "required: front position [m]"),
        source,
        f"{key}.pos",
    )
    length = validate.number(table.get("length", 5.0), source, f"{key}.length", positive=True)
    lane_length = net.lanes[lane].length
    if pos > lane_length:
        raise validate.fail(
            source, f"{key}.pos", f"{pos:g} m is beyond lane {lane} (length {lane_length:g} m)"
        )
    if pos - length < 0:
        reason = f"{pos:g} m minus length {length:g} m is before the start of lane {lane}"
        raise validate.fail(source, f"{key}.pos", reason)
    kind = table.get("kind", "parked_vehicle")
    if not isinstance(kind, str) or kind not in OBSTACLE_KINDS:
        valid = ", ".join(OBSTACLE_KINDS)
        raise validate.fail(source, f"{key}.kind", f"unknown kind {kind!r} (valid: {valid})")
    begin = validate.number(table.get("begin", 0.0), source, f"{key}.begin")
    if begin >= end:
        raise validate.fail(
            source, f"{key}.begin", f"must be < simulation.end ({end:g} s), got {begin:g}"
        )
    width = table.get("width")
    return ObstacleSpec(
        id=_vehicle_id(table.get("id", f"obstacle{i}"), source, f"{key}.id"),
        lane=lane,
        pos=pos,
        length=length,
        width=None
        if width is None
        else validate.number(width, source, f"{key}.width", positive=True),
        begin=begin,
        duration=_duration(table.get("duration", UNTIL_END), source, f"{key}.duration"),
        kind=kind,
    )


def _obstacles(
    data: Mapping[str, Any], net: NetRecord, ego: EgoSpec, end: float, source: str
) -> tuple[ObstacleSpec, ...]:
    items = data.get("obstacle", [])
    if not isinstance(items, list):
        raise validate.fail(
            source, "obstacle", f"expected an array of tables ([[obstacle]]), got {items!r}"
        )
    obstacles = tuple(_obstacle(i, t, net, end, source) for i, t in enumerate(items))
    taken = list(dict.fromkeys([EGO_SUMO_ID, ego.id]))  # the ego is ego.id in SUMO
    for i, o in enumerate(obstacles):
        if o.id in taken:
            raise validate.fail(
                source, f"obstacle[{i}].id", f"{o.id!r} is already the id of a vehicle"
            )
        taken.append(o.id)
    return obstacles


def _process_obstacles(setup: fleet.FleetSetup, net: NetRecord, vclass: str,
                       simulation: SimulationSpec, taken: Sequence[str],
                       listed: Sequence[ObstacleSpec]) -> tuple[ObstacleSpec, ...]:  # fmt: skip
    """The obstacles the ``[[obstacle_process]]`` tables put into a run (seeded with the
    simulation's seed), never on a lane while another obstacle stands there (the ``listed``
    ones, or another process's)."""
    occupied: dict[str, list[tuple[float, float]]] = {}
    for o in listed:
        until = simulation.end if o.duration == UNTIL_END else o.begin + o.duration
        occupied.setdefault(o.lane, []).append((o.begin, until))
    out = []
    for i, process in enumerate(setup.processes):
        for e in fleet.obstacle_events(process, i, net, vclass, simulation.end,
                                       simulation.seed, taken, occupied):  # fmt: skip
            out.append(ObstacleSpec(e.id, e.lane, e.pos, e.length, e.width, e.begin,
                                    e.duration, e.kind, process=i))  # fmt: skip
    return tuple(out)


def _assistance(data: Mapping[str, Any], source: str) -> AssistanceConfig:
    table = validate.section(data, "assistance", _ASSISTANCE_KEYS, source)
    values: dict[str, Any] = {}
    for name, v in table.items():
        key = f"assistance.{name}"
        if name == "max_rejections":
            values[name] = validate.integer(v, source, key)
        elif name == "hold_traffic":
            values[name] = validate.boolean(v, source, key)
        else:
            values[name] = validate.number(v, source, key, positive=name != "retry_after")
    return AssistanceConfig(**values)


def _profile(data: Mapping[str, Any], base: Path, source: str) -> odd.OddProfile:
    table = validate.section(data, "odd", _ODD_KEYS, source)
    if "profile" not in table:
        return odd.load_profile(DEFAULT_PROFILE)
    return odd.load_profile(_file(table["profile"], base, source, "odd.profile"))


def _operator(data: Mapping[str, Any], base: Path, source: str) -> OperatorSpec:
    table = dict(validate.table(data.get("operator", {}), source, "operator"))
    table.setdefault("policy", DEFAULT_POLICY)
    table.setdefault("response_time", ro.distribution_to_config(DEFAULT_LOGNORMAL))
    rt = table["response_time"]
    if (
        isinstance(rt, Mapping)
        and rt.get("dist") == "empirical"
        and isinstance(rt.get("file"), str)
    ):
        file = (base / Path(rt["file"]).expanduser()).resolve()
        table["response_time"] = {**rt, "file": str(file)}
    try:
        operator = ro.operator_settings(table, base, human=True)
    except InputError as exc:
        raise InputError(located(source, None, str(exc))) from exc
    order = operator.params.get("preference_order", ())
    for i, name in enumerate(order):
        if name not in odd.PARAMETERS:
            valid = ", ".join(odd.PARAMETERS)
            key = f"operator.preference_order[{i}]"
            raise validate.fail(source, key, f"unknown O+ parameter {name!r} (valid: {valid})")
    return OperatorSpec(operator.policy, operator.response_time, operator.latency, tuple(order))


def _human_pool(operator: OperatorSpec, setup: fleet.FleetSetup, source: str) -> OperatorSpec:
    """``policy = "human"``: the centre's operators are people (its seats, or one seat the
    caller names), so no simulated ones."""
    if operator.policy == ro.HUMAN and setup.operators.count > 0:
        reason = ("simulated operators need a simulated operator.policy (it is 'human': "
                  "the seats are the people)")  # fmt: skip
        raise validate.fail(source, "operators.count", reason)
    return operator


def _simulation(data: Mapping[str, Any], source: str) -> SimulationSpec:
    table = validate.section(data, "simulation", _SIMULATION_KEYS, source)
    end = validate.required(table, "end", source, "simulation", "required: the end time [s]")
    return SimulationSpec(
        end=validate.number(end, source, "simulation.end", positive=True),
        step_length=validate.number(
            table.get("step_length", 0.1), source, "simulation.step_length", positive=True
        ),
        seed=_seed(table.get("seed", 42), source, "simulation.seed"),
        strategies=_strategies(
            table.get("strategies", list(registry.defaults())), source, "simulation.strategies"
        ),
    )


# --- entry points ----------------------------------------------------------------------------


def parse_scenario(data: Mapping[str, Any], source: str | Path) -> Scenario:
    """Validate a scenario document (the parsed TOML); relative paths are resolved against the
    folder of ``source``, which also names the file in error messages.

    Raises
    ------
    InputError
        ``"<source>: <key path>: <reason>"``; errors inside the net, an additional file or the
        ODD profile name that file instead.
    """
    path = Path(source).resolve()
    src, base = str(path), path.parent
    validate.check_keys(validate.table(data, src, "scenario"), _TOP_KEYS, src, "")
    simulation = _simulation(data, src)
    end = simulation.end
    network, net = _network(data, base, src)
    profile = _profile(data, base, src)
    ego = _ego(data, net, profile.vehicle_class, end, src)
    listed = _obstacles(data, net, ego, end, src)
    setup = fleet.read_setup(data, base, net, src)
    taken = [EGO_SUMO_ID, ego.id, *(o.id for o in listed)]
    return Scenario(
        source=path,
        name=validate.string(data.get("name", path.stem), src, "name"),
        description=validate.string(data.get("description", ""), src, "description", empty=True),
        network=network,
        demand=_demand(data, base, end, src),
        ego=ego,
        obstacles=listed
        + _process_obstacles(setup, net, profile.vehicle_class, simulation, taken, listed),
        assistance=_assistance(data, src),
        odd=profile,
        operator=_human_pool(_operator(data, base, src), setup, src),
        simulation=simulation,
        fleet=setup,
    )


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario file (TOML); see ``docs/scenario.md``.

    Raises
    ------
    InputError
        A missing or malformed file, or any rule of ``docs/scenario.md`` broken; the message
        names the file, the key path and the reason.
    """
    path = Path(path).resolve()
    return parse_scenario(validate.read_toml(path), path)
