"""The tables of a scenario besides its obstacles, each read and validated into its value:
``[network]`` (the net read and checked), ``[demand]``, ``[ego]`` (its route checked against
the net's connections), ``[assistance]``, ``[odd]``, ``[operator]``, ``[simulation]``."""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import fields, replace
from pathlib import Path
from typing import Any

from dcpp_sumo import validate
from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.assistance_settings import AssistanceConfig
from dcpp_sumo.errors import InputError, located
from dcpp_sumo.network.sumo_reader import NetRecord
from dcpp_sumo.operators import remote_operator as ro
from dcpp_sumo.study import fleet
from dcpp_sumo.study import scenario_checks as checks
from dcpp_sumo.study import strategies as registry
from dcpp_sumo.study.scenario_values import (
    DEFAULT_LOGNORMAL,
    DEFAULT_POLICY,
    DEFAULT_PROFILE,
    DEPART_LANES,
    MAX_TRIPS,
    MIN_STEP,
    DemandSpec,
    EgoSpec,
    NetworkSpec,
    OperatorSpec,
    RandomTrips,
    SimulationSpec,
    VehicleType,
)

_NETWORK_KEYS = {"net", "additional", "prepare"}
_DEMAND_KEYS = {"route_files", "random_trips", "scale"}
_TRIPS_KEYS = {"period", "fringe_factor", "begin", "end", "min_distance"}
_EGO_KEYS = {"id", "from", "to", "route", "depart", "depart_lane", "vtype"}
_VTYPE_KEYS = {"length", "width", "min_turning_radius", "max_speed", "accel", "decel"}
_ASSISTANCE_KEYS = {f.name for f in fields(AssistanceConfig)}
_ODD_KEYS = {"profile"}
_SIMULATION_KEYS = {"end", "step_length", "seed", "strategies"}


def read_network(data: Mapping[str, Any], base: Path, source: str) -> tuple[NetworkSpec, NetRecord]:
    table = validate.section(data, "network", _NETWORK_KEYS, source)
    net_path = checks.sumo_file(
        validate.required(table, "net", source, "network", "required: the SUMO .net.xml"),
        base,
        source,
        "network.net",
    )
    additional = checks.sumo_files(table.get("additional", []), base, source, "network.additional")
    prepare = validate.boolean(table.get("prepare", True), source, "network.prepare")
    net = checks.cached_net(net_path)
    for path in additional:  # lanes of stops and parking areas exist in the net
        checks.check_additional(path, net_path)
    return NetworkSpec(net_path, additional, prepare), net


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
    if trips.period < MIN_STEP or (trips.end - trips.begin) / trips.period > MAX_TRIPS:
        reason = (f"{trips.period:g} s from {trips.begin:g} to {trips.end:g} s is "
                  f"{(trips.end - trips.begin) / trips.period:.3g} trips (at most {MAX_TRIPS}, "
                  f"a period of at least {MIN_STEP:g} s)")  # fmt: skip
        raise validate.fail(source, f"{key}.period", reason)
    return trips


def read_demand(data: Mapping[str, Any], base: Path, end: float, source: str) -> DemandSpec:
    table = validate.section(data, "demand", _DEMAND_KEYS, source)
    trips = table.get("random_trips")
    return DemandSpec(
        route_files=checks.sumo_files(
            table.get("route_files", []), base, source, "demand.route_files"
        ),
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
    graph = checks.edge_graph(net, vclass)
    if "route" in table:
        if "from" in table or "to" in table:
            raise validate.fail(source, "ego.route", "give either ego.route or ego.from and ego.to")
        items = validate.array(table["route"], source, "ego.route")
        if not items:
            raise validate.fail(source, "ego.route", "empty (list the edges the ego drives)")
        route = tuple(
            checks.normal_edge(e, net, vclass, source, f"ego.route[{i}]")
            for i, e in enumerate(items)
        )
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
    start = checks.normal_edge(start, net, vclass, source, "ego.from")
    goal = checks.normal_edge(
        validate.required(table, "to", source, "ego", "required with ego.from"),
        net,
        vclass,
        source,
        "ego.to",
    )
    if goal not in checks.reachable(graph, start):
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


def read_ego(
    data: Mapping[str, Any], net: NetRecord, vclass: str, end: float, source: str
) -> EgoSpec:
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
        id=checks.vehicle_id(table.get("id", "ego"), source, "ego.id"),
    )


def read_assistance(data: Mapping[str, Any], source: str) -> AssistanceConfig:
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


def read_profile(data: Mapping[str, Any], base: Path, source: str) -> odd.OddProfile:
    table = validate.section(data, "odd", _ODD_KEYS, source)
    if "profile" not in table:
        return odd.load_profile(DEFAULT_PROFILE)
    return odd.load_profile(checks.input_file(table["profile"], base, source, "odd.profile"))


def read_operator(data: Mapping[str, Any], base: Path, source: str) -> OperatorSpec:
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


def human_pool(operator: OperatorSpec, setup: fleet.FleetSetup, source: str) -> OperatorSpec:
    """``policy = "human"``: the centre's operators are people (its seats, or one seat the
    caller names), so no simulated ones."""
    if operator.policy == ro.HUMAN and setup.operators.count > 0:
        reason = ("simulated operators need a simulated operator.policy (it is 'human': "
                  "the seats are the people)")  # fmt: skip
        raise validate.fail(source, "operators.count", reason)
    return operator


def read_simulation(data: Mapping[str, Any], source: str) -> SimulationSpec:
    table = validate.section(data, "simulation", _SIMULATION_KEYS, source)
    end = validate.required(table, "end", source, "simulation", "required: the end time [s]")
    end = validate.number(end, source, "simulation.end", positive=True)
    step = validate.number(table.get("step_length", 0.1), source, "simulation.step_length",
                           positive=True)  # fmt: skip
    if step < MIN_STEP:
        reason = f"must be >= {MIN_STEP:g} s (SUMO counts milliseconds), got {step:g}"
        raise validate.fail(source, "simulation.step_length", reason)
    if step > end:
        reason = f"must be <= simulation.end ({end:g} s), got {step:g}"
        raise validate.fail(source, "simulation.step_length", reason)
    return SimulationSpec(
        end=end,
        step_length=step,
        seed=checks.check_seed(table.get("seed", 42), source, "simulation.seed"),
        strategies=checks.strategy_names(
            table.get("strategies", list(registry.defaults())), source, "simulation.strategies"
        ),
    )
