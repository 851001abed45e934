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

import bisect
import heapq
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dcpp_sumo import validate
from dcpp_sumo.dcpp import vehicle_defaults as vd
from dcpp_sumo.errors import InputError, located
from dcpp_sumo.network.sumo_reader import NetRecord
from dcpp_sumo.operators import remote_operator as ro
from dcpp_sumo.operators.control_centre import (
    DISCIPLINES,
    ON_TIMEOUT,
    Link,
    outage_intervals,
)
from dcpp_sumo.study.scenario_values import OBSTACLE_KINDS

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
MAX_ARRIVALS = 250_000
"""The most obstacles a process may be expected to bring into one run (``rate_per_h`` ×
``simulation.end`` / 3600): a day at :data:`MAX_RATE_PER_H`."""
RESERVED_ID = re.compile(r"proc\d+_\d+")
"""The ids of the obstacles of processes (``proc<i>_<n>``): no other vehicle may have one."""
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
    length: float = vd.OBSTACLE_LENGTH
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
    if not lanes:
        raise validate.fail(source, key, "empty (list lane ids, or name a placement rule)")
    missing = [lane for lane in lanes if lane not in net.lanes]
    if missing:
        raise validate.fail(source, key, f"lanes not in {net.path}: {missing}")
    return lanes


def read_processes(data: Mapping[str, Any], base: Path, net: NetRecord,
                   source: str) -> tuple[ObstacleProcess, ...]:  # fmt: skip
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
            length=validate.number(item.get("length", vd.OBSTACLE_LENGTH), source, f"{key}.length",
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


def check_process(process: ObstacleProcess, index: int, net: NetRecord, vclass: str,
                  end: float, source: str) -> None:  # fmt: skip
    """Refuse a process that would bring more than :data:`MAX_ARRIVALS` obstacles into a run
    of ``end`` [s], or that has no lane to put one on (InputError naming its key)."""
    from dcpp_sumo.study.placement import APPROACH, qualifying_lanes

    key = f"obstacle_process[{index}]"
    expected = process.rate_per_h * end / 3600.0
    if expected > MAX_ARRIVALS:
        reason = (f"{process.rate_per_h:g} per hour over simulation.end = {end:g} s is "
                  f"{expected:.3g} obstacles, more than {MAX_ARRIVALS} (a day at "
                  f"{MAX_RATE_PER_H:g} per hour)")  # fmt: skip
        raise validate.fail(source, f"{key}.rate_per_h", reason)
    if qualifying_lanes(net, vclass, process.where, process.length):
        return
    where = process.where if isinstance(process.where, str) else "the listed lanes"
    if qualifying_lanes(net, vclass, process.where, 0.0):
        reason = (
            f"{process.length:g} m: no lane of {net.path} ({where}) is "
            f"{process.length + APPROACH:g} m long (the obstacle and {APPROACH:g} m)"
        )
        raise validate.fail(source, f"{key}.length", reason)  # fmt: skip
    reason = (f"no lane of {net.path} qualifies ({where}: a lane vehicle class {vclass} may "
              "use, on a normal edge, with no nominal way past, with an upstream and a "
              "downstream edge)")  # fmt: skip
    raise validate.fail(source, f"{key}.where", reason)


def reserved_id(name: str) -> bool:
    """Whether ``name`` has the form of a process obstacle's id (``proc<i>_<n>``)."""
    return RESERVED_ID.fullmatch(name) is not None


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
    is taken. Ids ``proc<index>_<n>``.

    Linear in the arrivals: O(n log lanes), plus the obstacles of ``occupied`` that begin
    while a new one would stand (:class:`_FreeLanes`)."""
    from dcpp_sumo.study.placement import qualifying_lanes

    lanes = sorted(qualifying_lanes(net, vclass, process.where, process.length),
                   key=lambda p: p.lane)  # fmt: skip
    if not lanes:
        return []
    rng = np.random.default_rng(seed + PROCESS_SEED_OFFSET * (index + 1))
    occupied = {} if occupied is None else occupied
    free = _FreeLanes([p.lane for p in lanes], occupied)
    out: list[ProcessObstacle] = []
    t = 0.0
    while True:
        t += float(rng.exponential(3600.0 / process.rate_per_h))
        if t >= end:
            return out
        duration = max(float(process.duration.sample(rng)), 1.0)
        stop = t + duration
        count = free.count(t, stop)
        if not count:
            continue
        place = lanes[free.pick(int(rng.integers(count)), t, stop)]
        occupied.setdefault(place.lane, []).append((t, stop))
        name = f"proc{index}_{len(out)}"
        if name in taken:
            raise ValueError(f"obstacle id {name} is taken")
        out.append(ProcessObstacle(name, place.lane, place.pos, round(t, 1), round(duration, 1),
                                   process.length, process.width, process.kind))  # fmt: skip


class _FreeLanes:
    """Which of ``lanes`` (sorted) are free for an obstacle standing over [t, stop) [s], for
    arrival times ``t`` that never decrease: a lane is taken while an obstacle stands there
    (one of ``occupied`` at the start, or one placed since with :meth:`pick`) or when one of
    ``occupied`` begins before ``stop``. A Fenwick tree counts the lanes free at ``t`` (so the
    k-th free lane is found in O(log lanes)); the obstacles of ``occupied`` beginning in
    (t, stop) are taken out of it for the one query."""

    def __init__(self, lanes: Sequence[str], occupied: Mapping[str, Sequence[tuple]]) -> None:
        index = {lane: i for i, lane in enumerate(lanes)}
        self._later = sorted((a, b, index[lane]) for lane in lanes
                             for a, b in occupied.get(lane, ()))  # fmt: skip
        self._starts = [a for a, _, _ in self._later]
        self._next = 0  # the first of _later not yet begun
        self._standing: list[tuple[float, int]] = []  # heap of (until, lane)
        self._busy = [0] * len(lanes)
        self._tree = [0] * (len(lanes) + 1)
        for i in range(len(lanes)):
            self._add(i, 1)

    def _add(self, i: int, delta: int) -> None:
        i += 1
        while i < len(self._tree):
            self._tree[i] += delta
            i += i & -i

    def _take(self, i: int) -> None:
        self._busy[i] += 1
        if self._busy[i] == 1:
            self._add(i, -1)

    def _release(self, i: int) -> None:
        self._busy[i] -= 1
        if self._busy[i] == 0:
            self._add(i, 1)

    def _advance(self, t: float) -> None:
        while self._standing and self._standing[0][0] <= t:
            self._release(heapq.heappop(self._standing)[1])
        while self._next < len(self._later) and self._starts[self._next] <= t:
            _, b, i = self._later[self._next]
            self._next += 1
            if b > t:
                self._take(i)
                heapq.heappush(self._standing, (b, i))

    def _beginning(self, stop: float) -> set[int]:
        """The free lanes where an obstacle of ``occupied`` begins before ``stop``."""
        last = bisect.bisect_left(self._starts, stop, lo=self._next)
        return {i for _, _, i in self._later[self._next : last] if not self._busy[i]}

    def count(self, t: float, stop: float) -> int:
        """How many lanes are free over [t, stop)."""
        self._advance(t)
        return self._free_total() - len(self._beginning(stop))

    def _free_total(self) -> int:
        total, i = 0, len(self._tree) - 1
        while i > 0:
            total += self._tree[i]
            i -= i & -i
        return total

    def pick(self, k: int, t: float, stop: float) -> int:
        """The ``k``-th (from 0) lane free over [t, stop), in the order of the lanes; it is
        taken until ``stop``."""
        self._advance(t)
        later = self._beginning(stop)
        for i in later:
            self._add(i, -1)
        pos, step = 0, 1 << (len(self._tree) - 1).bit_length()
        while step:
            nxt = pos + step
            if nxt < len(self._tree) and self._tree[nxt] <= k:
                pos, k = nxt, k - self._tree[nxt]
            step >>= 1
        for i in later:
            self._add(i, 1)
        self._take(pos)
        heapq.heappush(self._standing, (stop, pos))
        return pos
