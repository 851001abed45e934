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

The values live in :mod:`~dcpp_sumo.study.scenario_values` (re-exported here), their rules and
the checks against the net in :mod:`~dcpp_sumo.study.scenario_checks`, the reading of each
table in :mod:`~dcpp_sumo.study.scenario_tables` and :mod:`~dcpp_sumo.study.scenario_obstacles`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from dcpp_sumo import validate
from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.assistance_settings import AssistanceConfig
from dcpp_sumo.operators import remote_operator as ro
from dcpp_sumo.study import fleet
from dcpp_sumo.study import scenario_checks as checks
from dcpp_sumo.study import scenario_tables as tables
from dcpp_sumo.study.scenario_obstacles import process_obstacles, read_obstacles
from dcpp_sumo.study.scenario_values import (
    DEFAULT_LOGNORMAL,
    DEFAULT_POLICY,
    DEFAULT_PROFILE,
    DEPART_LANES,
    MAX_TRIPS,
    MIN_STEP,
    OBSTACLE_KINDS,
    UNTIL_END,
    DemandSpec,
    EgoSpec,
    NetworkSpec,
    ObstacleSpec,
    OperatorSpec,
    RandomTrips,
    SimulationSpec,
    VehicleType,
)

__all__ = [
    "DEFAULT_LOGNORMAL",
    "DEFAULT_POLICY",
    "DEFAULT_PROFILE",
    "DEPART_LANES",
    "MAX_TRIPS",
    "MIN_STEP",
    "OBSTACLE_KINDS",
    "UNTIL_END",
    "DemandSpec",
    "EgoSpec",
    "NetworkSpec",
    "ObstacleSpec",
    "OperatorSpec",
    "RandomTrips",
    "Scenario",
    "SimulationSpec",
    "VehicleType",
    "load_scenario",
    "parse_scenario",
]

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
            sim = replace(sim, seed=checks.check_seed(seed, source, "simulation.seed"))
        if seed is not None and self.fleet.processes:  # the processes draw with the seed
            listed = tuple(o for o in obstacles if o.process is None)
            obstacles = listed + process_obstacles(
                self.fleet, checks.cached_net(self.network.net), self.odd.vehicle_class,
                sim, self.ego, listed, str(self.source),
            )  # fmt: skip
        if strategies is not None:
            names = [strategies] if isinstance(strategies, str) else list(strategies)
            sim = replace(
                sim, strategies=checks.strategy_names(names, source, "simulation.strategies")
            )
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
    simulation = tables.read_simulation(data, src)
    end = simulation.end
    network, net = tables.read_network(data, base, src)
    profile = tables.read_profile(data, base, src)
    ego = tables.read_ego(data, net, profile.vehicle_class, end, src)
    listed = read_obstacles(data, net, ego, end, src)
    setup = fleet.read_setup(data, base, net, src)
    return Scenario(
        source=path,
        name=validate.string(data.get("name", path.stem), src, "name"),
        description=validate.string(data.get("description", ""), src, "description", empty=True),
        network=network,
        demand=tables.read_demand(data, base, end, src),
        ego=ego,
        obstacles=listed
        + process_obstacles(setup, net, profile.vehicle_class, simulation, ego, listed, src),
        assistance=tables.read_assistance(data, src),
        odd=profile,
        operator=tables.human_pool(tables.read_operator(data, base, src), setup, src),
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
