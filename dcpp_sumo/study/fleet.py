"""Fleet-scale scenario keys: automated vehicles among the background traffic, the control
centre's operators, obstacles appearing over time, the vehicle–centre link.

::

    [fleet]
    automated_share = 0.2          # share of the background passenger trips driven automated
    [operators]
    count = 2                      # simulated remote operators on duty
    discipline = "fifo"            # fifo | most_blocked_first
    seats = ["alice", "bob"]       # human seats (the console), beside the simulated ones
    human_timeout_s = 60.0         # a seat's unanswered request is then ...
    on_timeout = "reject"          # ... rejected, or handed to a "simulated" operator
    [[obstacle_process]]
    rate_per_h = 60.0              # new obstacles per hour (Poisson, seeded)
    where = "single_lane_roads"    # the placement rules of sweeps
    duration = { dist = "lognormal", median = 240.0, sigma = 0.5 }
    length = 5.0
    kind = "parked_vehicle"
    [link]
    latency = { dist = "lognormal", median = 0.1, sigma = 0.5 }
    outage = { rate_per_h = 0.5, duration = { dist = "fixed", value = 20.0 } }

Readers validate through :mod:`dcpp_sumo.validate` and raise ``"<file>: <key path>:
<reason>"``. :func:`obstacle_events` turns a process into the obstacles of one run (seeded:
the same scenario and seed give the same obstacles in every strategy). Pure: no SUMO.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dcpp_sumo import validate
from dcpp_sumo.errors import InputError, located
from dcpp_sumo.network.sumo_reader import NetRecord
from dcpp_sumo.operators import remote_operator as ro
from dcpp_sumo.operators.control_centre import (
    DISCIPLINES,
    ON_TIMEOUT,
    Link,
    outage_intervals,
)

FLEET_KEYS = ("automated_share",)
OPERATORS_KEYS = ("count", "discipline", "seats", "human_timeout_s", "on_timeout",
                  "timeout_policy")  # fmt: skip
SEAT_NAME = re.compile(r"[A-Za-z0-9_.-]{1,40}")
"""A seat's name: letters, digits, ``_ . -`` (``requests.csv`` writes ``human:NAME``)."""
PROCESS_KEYS = ("rate_per_h", "where", "duration", "length", "width", "kind")
LINK_KEYS = ("latency", "outage")
OUTAGE_KEYS = ("rate_per_h", "duration")
DIST_HINT = "a table with dist = fixed, lognormal or empirical"
MAX_OPERATORS = 1000
MAX_RATE_PER_H = 10_000.0
"""More new obstacles per hour than this is a typo, not a study."""
PROCESS_SEED_OFFSET = 7919
"""Obstacle processes draw from ``seed + this × (index + 1)`` (independent of demand's seed)."""


@dataclass(frozen=True)
class FleetSpec:
    """``automated_share`` of the background passenger trips are automated vehicles."""

    automated_share: float = 0.0


@dataclass(frozen=True)
class OperatorsSpec:
    """``count`` simulated operators and the human ``seats`` (names) of the control centre,
    serving requests in ``discipline`` order; a seat's request unanswered for
    ``human_timeout_s`` [s] (None: never) is ``on_timeout`` rejected or handed to a simulated
    operator (with none in the pool: decided by ``timeout_policy``)."""

    count: int = 1
    discipline: str = "fifo"
    seats: tuple[str, ...] = ()
    human_timeout_s: float | None = None
    on_timeout: str = "reject"
    timeout_policy: str = "recommended"

    def resolved(self) -> dict[str, Any]:
        """The table after defaults; the seats' keys only where they differ from the defaults
        (a table without seats keeps the form it had before seats existed)."""
        out: dict[str, Any] = {"count": self.count, "discipline": self.discipline}
        defaults = OperatorsSpec()
        for key in ("seats", "human_timeout_s", "on_timeout", "timeout_policy"):
            value = getattr(self, key)
            if value != getattr(defaults, key):
                out[key] = list(value) if isinstance(value, tuple) else value
        return out


@dataclass(frozen=True)
class ObstacleProcess:
    """New obstacles at ``rate_per_h`` per hour on the lanes of ``where``, standing for a
    draw of ``duration`` [s] each, ``length`` (and ``width``, None: from the lane) [m]."""

    rate_per_h: float
    where: str | tuple[str, ...]
    duration: ro.ResponseTime
    length: float = 5.0
    width: float | None = None
    kind: str = "parked_vehicle"


NO_OUTAGE = ro.Fixed(0.0)


@dataclass(frozen=True)
class LinkSpec:
    """One-way ``latency`` [s] per message (None: none) and outages starting at
    ``outage_rate_per_h`` per hour, each lasting a draw of ``outage_duration`` [s]."""

    latency: ro.ResponseTime | None = None
    outage_rate_per_h: float = 0.0
    outage_duration: ro.ResponseTime = NO_OUTAGE

    def build(self, horizon: float, seed: int) -> Link:
        """The link of one run of ``horizon`` [s]: its outages drawn with ``seed``."""
        rng = np.random.default_rng(seed)
        outages = outage_intervals(self.outage_rate_per_h, self.outage_duration, horizon, rng)
        return Link(self.latency, outages)


TABLES = ("fleet", "operators", "obstacle_process", "link")
"""The scenario's top-level keys this module reads."""


@dataclass(frozen=True)
class FleetSetup:
    """The fleet tables of a scenario; ``given``: which of :data:`TABLES` the file has (a
    scenario without any is the single-ego study: its own operator, no shared centre)."""

    fleet: FleetSpec = FleetSpec()
    operators: OperatorsSpec = OperatorsSpec()
    processes: tuple[ObstacleProcess, ...] = ()
    link: LinkSpec = LinkSpec()
    given: frozenset[str] = frozenset()

    @property
    def shared_centre(self) -> bool:
        """Requests go to a control centre (``[operators]``, ``[link]`` or automated vehicles
        besides the ego), not to the ego's own operator."""
        return bool(self.given & {"operators", "link"}) or self.fleet.automated_share > 0

    def resolved(self) -> dict[str, Any]:
        """The given tables after defaults (plain data: the scenario's ``resolved``)."""
        out: dict[str, Any] = {}
        if "fleet" in self.given:
            out["fleet"] = {"automated_share": self.fleet.automated_share}
        if "operators" in self.given:
            out["operators"] = self.operators.resolved()
        if self.processes:
            out["obstacle_process"] = [_resolved_process(p) for p in self.processes]
        if "link" in self.given:
            link: dict[str, Any] = {}
            if self.link.latency is not None:
                link["latency"] = ro.distribution_to_config(self.link.latency)
            if self.link.outage_rate_per_h > 0:
                link["outage"] = {
                    "rate_per_h": self.link.outage_rate_per_h,
                    "duration": ro.distribution_to_config(self.link.outage_duration),
                }
            out["link"] = link
        return out


def _resolved_process(p: ObstacleProcess) -> dict[str, Any]:
    out = {
        "rate_per_h": p.rate_per_h,
        "where": p.where if isinstance(p.where, str) else list(p.where),
        "duration": ro.distribution_to_config(p.duration),
        "length": p.length,
        "kind": p.kind,
    }
    if p.width is not None:
        out["width"] = p.width
    return out


NO_FLEET = FleetSetup()


def read_setup(data: Mapping[str, Any], base: Path, net: NetRecord, source: str) -> FleetSetup:
    """The fleet tables of a scenario document."""
    return FleetSetup(
        read_fleet(data, source),
        read_operators(data, source, human=_human(data)),
        read_processes(data, base, net, source),
        read_link(data, base, source),
        frozenset(k for k in TABLES if k in data),
    )


def _distribution(value: Any, base: Path, source: str, key: str) -> ro.ResponseTime:
    try:
        return ro.distribution_from_config(value, base, key)
    except InputError as exc:
        raise InputError(located(source, None, str(exc))) from exc


def read_fleet(data: Mapping[str, Any], source: str) -> FleetSpec:
    table = validate.section(data, "fleet", FLEET_KEYS, source)
    share = table.get("automated_share", 0.0)
    return FleetSpec(validate.number(share, source, "fleet.automated_share", at_most=1.0))


def _human(data: Mapping[str, Any]) -> bool:
    """The scenario's operator is a person (``[operator] policy = "human"``)."""
    table = data.get("operator")
    return isinstance(table, Mapping) and table.get("policy") == ro.HUMAN


def read_operators(data: Mapping[str, Any], source: str, human: bool = False) -> OperatorsSpec:
    """``[operators]``; ``human``: the operator is a person (no simulated ones by default)."""
    table = validate.section(data, "operators", OPERATORS_KEYS, source)
    seats = validate.names(table.get("seats", []), source, "operators.seats", what="seat name")
    for i, name in enumerate(seats):
        if not SEAT_NAME.fullmatch(name):
            reason = f"{name!r}: 1 to 40 letters, digits, '_', '.' or '-'"
            raise validate.fail(source, f"operators.seats[{i}]", reason)
    people = bool(seats) or human
    count = validate.integer(table.get("count", 0 if people else 1), source, "operators.count",
                             minimum=0 if people else 1, maximum=MAX_OPERATORS)  # fmt: skip
    discipline = validate.choice(table.get("discipline", "fifo"), DISCIPLINES, source,
                                 "operators.discipline", "discipline")  # fmt: skip
    timeout = table.get("human_timeout_s")
    if timeout is not None:
        timeout = validate.number(timeout, source, "operators.human_timeout_s", positive=True)
    on_timeout = validate.choice(table.get("on_timeout", "reject"), ON_TIMEOUT, source,
                                 "operators.on_timeout", "on_timeout")  # fmt: skip
    policy = validate.choice(table.get("timeout_policy", "recommended"), tuple(ro.POLICIES),
                             source, "operators.timeout_policy", "policy")  # fmt: skip
    return OperatorsSpec(count, discipline, seats, timeout, on_timeout, policy)


def _where(value: Any, net: NetRecord, source: str, key: str) -> str | tuple[str, ...]:
    from dcpp_sumo.study.placement import WHERE

    if isinstance(value, str):
        return validate.choice(value, WHERE, source, key, "placement rule")
    lanes = validate.names(value, source, key, what="lane id")
    missing = [lane for lane in lanes if lane not in net.lanes]
    if missing:
        raise validate.fail(source, key, f"lanes not in {net.path}: {missing}")
    return lanes


def read_processes(data: Mapping[str, Any], base: Path, net: NetRecord,
                   source: str) -> tuple[ObstacleProcess, ...]:  # fmt: skip
    from dcpp_sumo.study.scenario import OBSTACLE_KINDS

    items = data.get("obstacle_process", [])
    if not isinstance(items, list):
        reason = f"expected an array of tables ([[obstacle_process]]), got {items!r}"
        raise validate.fail(source, "obstacle_process", reason)
    out = []
    for i, item in enumerate(items):
        key = f"obstacle_process[{i}]"
        validate.check_keys(item, PROCESS_KEYS, source, key)
        rate = validate.required(item, "rate_per_h", source, key, "new obstacles per hour")
        duration = validate.required(item, "duration", source, key, DIST_HINT)
        width = item.get("width")
        out.append(ObstacleProcess(
            rate_per_h=validate.number(rate, source, f"{key}.rate_per_h", positive=True,
                                       at_most=MAX_RATE_PER_H),
            where=_where(item.get("where", "single_lane_roads"), net, source, f"{key}.where"),
            duration=_distribution(duration, base, source, f"{key}.duration"),
            length=validate.number(item.get("length", 5.0), source, f"{key}.length",
                                   positive=True),
            width=None if width is None else validate.number(width, source, f"{key}.width",
                                                             positive=True),
            kind=validate.choice(item.get("kind", "parked_vehicle"), OBSTACLE_KINDS, source,
                                 f"{key}.kind", "kind"),
        ))  # fmt: skip
    return tuple(out)


def read_link(data: Mapping[str, Any], base: Path, source: str) -> LinkSpec:
    table = validate.section(data, "link", LINK_KEYS, source)
    latency = table.get("latency")
    latency = None if latency is None else _distribution(latency, base, source, "link.latency")
    outage = table.get("outage")
    if outage is None:
        return LinkSpec(latency)
    validate.check_keys(outage, OUTAGE_KEYS, source, "link.outage")
    rate = validate.number(validate.required(outage, "rate_per_h", source, "link.outage",
                                             "outages per hour"),
                           source, "link.outage.rate_per_h", at_most=MAX_RATE_PER_H)  # fmt: skip
    duration = validate.required(outage, "duration", source, "link.outage", DIST_HINT)
    return LinkSpec(latency, rate, _distribution(duration, base, source, "link.outage.duration"))


# --- obstacles over the day ------------------------------------------------------------------


@dataclass(frozen=True)
class ProcessObstacle:
    """One obstacle a process puts on ``lane`` (front at ``pos`` [m]) from ``begin`` for
    ``duration`` [s]."""

    id: str
    lane: str
    pos: float
    begin: float
    duration: float
    length: float
    width: float | None
    kind: str


def obstacle_events(
    process: ObstacleProcess,
    index: int,
    net: NetRecord,
    vclass: str,
    end: float,
    seed: int,
    taken: Sequence[str] = (),
    occupied: dict[str, list[tuple[float, float]]] | None = None,
) -> list[ProcessObstacle]:
    """The obstacles process ``index`` puts into a run of ``end`` [s]: Poisson arrival times,
    each on a lane drawn uniformly from the qualifying ones where no other obstacle stands
    during its time (``occupied``: lane → (begin, end) [s] of the obstacles there already, the
    listed ones and other processes'; the new ones are added to it); skipped when every lane
    is taken. Ids ``proc<index>_<n>``."""
    from dcpp_sumo.study.placement import qualifying_lanes

    lanes = sorted(qualifying_lanes(net, vclass, process.where, process.length),
                   key=lambda p: p.lane)  # fmt: skip
    if not lanes:
        return []
    rng = np.random.default_rng(seed + PROCESS_SEED_OFFSET * (index + 1))
    occupied = {} if occupied is None else occupied
    out: list[ProcessObstacle] = []
    t = 0.0
    while True:
        t += float(rng.exponential(3600.0 / process.rate_per_h))
        if t >= end:
            return out
        duration = max(float(process.duration.sample(rng)), 1.0)
        stop = t + duration
        free = [p for p in lanes
                if all(b <= t or a >= stop for a, b in occupied.get(p.lane, ()))]  # fmt: skip
        if not free:
            continue
        place = free[int(rng.integers(len(free)))]
        occupied.setdefault(place.lane, []).append((t, stop))
        name = f"proc{index}_{len(out)}"
        if name in taken:
            raise ValueError(f"obstacle id {name} is taken")
        out.append(ProcessObstacle(name, place.lane, place.pos, round(t, 1), round(duration, 1),
                                   process.length, process.width, process.kind))  # fmt: skip
