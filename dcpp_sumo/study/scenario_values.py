"""The values of a validated scenario: one frozen dataclass per table (network, demand, ego,
obstacle, operator, simulation) and the defaults and limits they follow. Built by
:func:`dcpp_sumo.study.scenario.parse_scenario`; nothing here validates or reads a file."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from dcpp_sumo import resources
from dcpp_sumo.dcpp import vehicle_defaults as vd
from dcpp_sumo.ids import DEFAULT_EGO_ID, lane_edge, lane_index
from dcpp_sumo.operators import remote_operator as ro
from dcpp_sumo.study import strategies as registry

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
MIN_STEP = 0.001
"""The shortest ``simulation.step_length`` [s]: SUMO counts time in milliseconds."""
MAX_TRIPS = 1_000_000
"""The most random trips a scenario may ask for (``(end - begin) / period``)."""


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

    length: float = vd.LENGTH
    width: float = vd.WIDTH
    min_turning_radius: float = vd.MIN_TURNING_RADIUS
    max_speed: float = vd.MAX_SPEED
    accel: float = vd.ACCEL
    decel: float = vd.DECEL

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
    length: float = vd.OBSTACLE_LENGTH
    width: float | None = None
    begin: float = 0.0
    duration: float = UNTIL_END
    kind: str = "parked_vehicle"
    process: int | None = None
    """The index of the ``[[obstacle_process]]`` that placed it (None: listed in the file)."""

    @property
    def edge(self) -> str:
        """The edge id of ``lane``."""
        return lane_edge(self.lane)

    @property
    def lane_index(self) -> int:
        """The index of ``lane`` on its edge."""
        return lane_index(self.lane)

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
