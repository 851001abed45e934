"""The ``[[obstacle]]`` tables of a scenario, checked against the net, and the obstacles its
``[[obstacle_process]]`` tables put into a run (expanded with the simulation's seed)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from dcpp_sumo import validate
from dcpp_sumo.dcpp import vehicle_defaults as vd
from dcpp_sumo.errors import InputError
from dcpp_sumo.ids import DEFAULT_EGO_ID, lane_edge
from dcpp_sumo.network.sumo_reader import NetRecord
from dcpp_sumo.study import fleet
from dcpp_sumo.study import scenario_checks as checks
from dcpp_sumo.study.scenario_values import (
    OBSTACLE_KINDS,
    UNTIL_END,
    EgoSpec,
    ObstacleSpec,
    SimulationSpec,
)

_OBSTACLE_KEYS = {"id", "lane", "pos", "length", "width", "begin", "duration", "kind"}


def _obstacle_lane(value: Any, net: NetRecord, source: str, key: str) -> str:
    lane_id = validate.string(value, source, key)
    lane = net.lanes.get(lane_id)
    if lane is None:
        edge = net.edges.get(lane_edge(lane_id))
        if edge is not None:
            reason = f"lane {lane_id!r} is not in {net.path} (edge {edge.id} has lanes "
            raise validate.fail(source, key, reason + f"{', '.join(edge.lanes)})")
        normal = [n for n, rec in net.lanes.items() if rec.function == "normal"]
        raise validate.fail(source, key, checks.not_in_net("lane", lane_id, normal, net))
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
    length = validate.number(
        table.get("length", vd.OBSTACLE_LENGTH), source, f"{key}.length", positive=True
    )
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
        id=checks.vehicle_id(table.get("id", f"obstacle{i}"), source, f"{key}.id"),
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


def read_obstacles(
    data: Mapping[str, Any], net: NetRecord, ego: EgoSpec, end: float, source: str
) -> tuple[ObstacleSpec, ...]:
    items = data.get("obstacle", [])
    if not isinstance(items, list):
        raise validate.fail(
            source, "obstacle", f"expected an array of tables ([[obstacle]]), got {items!r}"
        )
    obstacles = tuple(_obstacle(i, t, net, end, source) for i, t in enumerate(items))
    taken = list(dict.fromkeys([DEFAULT_EGO_ID, ego.id]))  # the ego is ego.id in SUMO
    for i, o in enumerate(obstacles):
        if o.id in taken:
            raise validate.fail(
                source, f"obstacle[{i}].id", f"{o.id!r} is already the id of a vehicle"
            )
        taken.append(o.id)
    return obstacles


def process_obstacles(setup: fleet.FleetSetup, net: NetRecord, vclass: str,
                       simulation: SimulationSpec, ego: EgoSpec,
                       listed: Sequence[ObstacleSpec],
                       source: str) -> tuple[ObstacleSpec, ...]:  # fmt: skip
    """The obstacles the ``[[obstacle_process]]`` tables put into a run (seeded with the
    simulation's seed), never on a lane while another obstacle stands there (the ``listed``
    ones, or another process's). Their ids ``proc<i>_<n>`` are nobody else's."""
    if not setup.processes:
        return ()
    named = [("ego.id", ego.id), *((f"obstacle[{i}].id", o.id) for i, o in enumerate(listed))]
    for key, name in named:
        if fleet.reserved_id(name):
            reason = f"{name!r} is reserved for the obstacles of [[obstacle_process]] (proc<i>_<n>)"
            raise validate.fail(source, key, reason)
    for i, process in enumerate(setup.processes):
        fleet.check_process(process, i, net, vclass, simulation.end, source)
    taken = [DEFAULT_EGO_ID, ego.id, *(o.id for o in listed)]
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
