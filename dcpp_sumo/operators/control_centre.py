"""A control centre: a pool of remote operators shared by many automated vehicles.

Each vehicle talks to the centre through a :class:`Port` with the interface of one
:class:`~dcpp_sumo.operators.remote_operator.RemoteOperator` (``request``, ``poll``,
``reset_case``), so the vehicle's Algorithm 1 loop does not know whether its operator is its
own or shared.

Timing [s, simulation time]. A request sent at ``t`` crosses the :class:`Link` (latency, and
waiting out an outage) and joins the queue. An operator who is free takes the next request of
the queue (``fifo``: the earliest arrival; ``most_blocked_first``: the one holding up the most
vehicles, then the earliest); the operator decides with the policy and takes a response time
drawn from the response-time model; the decision crosses the link back. An operator serves one
request at a time. Rejections and retries are new requests: they queue again. A vehicle whose
way clears while it waits withdraws its request (:meth:`ControlCentre.withdraw`): it leaves the
queue, or its operator stops handling it and is free at once.

The centre is a discrete-event simulation advanced to the loop's current time by every call
(:meth:`ControlCentre.advance`): events happen at their own times between simulation steps, so
the queue does not depend on the step length. ``most_blocked_first`` reads the vehicles held up
at the time of the call that processes the assignment (within one step of it).

Draws come from one generator per centre, in event order (response time, then the policy's
draws), so a seed and a sequence of requests give the same decisions and times.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from dcpp_sumo.operators.remote_operator import (
    POLICIES,
    REQUEST_NUMBER,
    TIME_TOLERANCE,
    Decision,
    ResponseTime,
)

if TYPE_CHECKING:
    from dcpp_sumo.dcpp.candidates import CandidateSet

REQUEST_COLUMNS = (
    "request", "vehicle", "requested", "arrived", "assigned", "operator", "decided",
    "delivered", "withdrawn", "outcome", "wait_s", "handling_s", "candidates", "chosen_rank",
    "odd_modifications", "reason",
)  # fmt: skip
"""The columns of ``requests.csv`` (:meth:`Ticket.record`'s keys, in order)."""
WAIT_TARGET = 30.0
"""The wait [s] the centre is judged by (``p_wait_over_30s``)."""
DISCIPLINES = ("fifo", "most_blocked_first")
"""Queue disciplines: who of the waiting requests a free operator takes."""


# --- the link between vehicles and the centre ------------------------------------------------


@dataclass(frozen=True)
class Link:
    """The vehicle–centre link: one-way latencies [s] drawn per message, and outages
    (``outages``: sorted, disjoint ``(start, end)`` intervals [s]) during which nothing
    crosses: a message sent in an outage leaves when it ends."""

    latency: ResponseTime | None = None
    outages: tuple[tuple[float, float], ...] = ()

    def up(self, t: float) -> bool:
        """The link works at time ``t`` [s]."""
        return self.outage_end(t) is None

    def outage_end(self, t: float) -> float | None:
        """The end [s] of the outage going on at ``t``, None when the link is up."""
        for start, end in self.outages:
            if start <= t < end:
                return end
            if start > t:
                break
        return None

    def cross(self, t: float, rng: np.random.Generator) -> float:
        """When a message sent at ``t`` [s] arrives [s]."""
        leave = self.outage_end(t) or t
        delay = float(self.latency.sample(rng)) if self.latency is not None else 0.0
        return leave + delay


def outage_intervals(
    rate_per_h: float, duration: ResponseTime, horizon: float, rng: np.random.Generator
) -> tuple[tuple[float, float], ...]:
    """Outages of a Poisson process with ``rate_per_h`` starts per hour over ``[0, horizon)``
    [s], each lasting a draw of ``duration`` [s]; an outage starting during another extends it."""
    out: list[list[float]] = []
    t = 0.0
    while rate_per_h > 0:
        t += float(rng.exponential(3600.0 / rate_per_h))
        if t >= horizon:
            break
        end = t + max(float(duration.sample(rng)), 0.0)
        if out and t <= out[-1][1]:
            out[-1][1] = max(out[-1][1], end)
        else:
            out.append([t, end])
    return tuple((a, b) for a, b in out)


# --- requests and their records --------------------------------------------------------------


@dataclass(eq=False)
class Ticket:
    """One request in the centre. Times [s]; None until they happen."""

    number: int
    vehicle: str
    candidate_set: CandidateSet = field(repr=False)
    requested: float
    arrived: float
    request_number: int
    held_up: Callable[[], int] = field(repr=False, default=lambda: 0)
    assigned: float | None = None
    operator: int | None = None
    decided: float | None = None
    delivered: float | None = None
    choice: int | None = None
    reason: str = ""
    withdrawn: float | None = None

    @property
    def due(self) -> float:
        """When the decision reaches the vehicle [s] (infinity while it is not made)."""
        return math.inf if self.delivered is None else self.delivered

    def outcome(self, end: float = math.inf) -> str:
        """``approved``, ``rejected``, ``withdrawn`` (the vehicle no longer needed it) or
        ``pending`` (not decided by ``end`` [s], the run's end)."""
        if self.withdrawn is not None:
            return "withdrawn"
        if self.decided is None or self.decided > end:
            return "pending"
        return "rejected" if self.choice is None else "approved"

    def wait(self, end: float) -> tuple[float, bool]:
        """The request's wait for an operator [s] and whether it is complete (assigned); a
        request never assigned waited until it was withdrawn or the run ended at ``end`` [s]
        (at least that long: censored)."""
        if self.assigned is not None:
            return self.assigned - self.requested, True
        stop = self.withdrawn if self.withdrawn is not None else end
        return max(stop - self.requested, 0.0), False

    def record(self, end: float = math.inf) -> dict[str, Any]:
        """One row of ``requests.csv`` for a run that ended at ``end`` [s] (what would happen
        later is left blank)."""
        outcome = self.outcome(end)
        decided = None if outcome == "pending" else self.decided
        chosen = None
        if self.choice is not None and decided is not None:
            chosen = self.candidate_set.candidates[self.choice]
        return {
            "request": self.number,
            "vehicle": self.vehicle,
            "requested": self.requested,
            "arrived": self.arrived,
            "assigned": self.assigned,
            "operator": self.operator,
            "decided": decided,
            "delivered": None if decided is None else self.delivered,
            "withdrawn": self.withdrawn,
            "outcome": outcome,
            "wait_s": None if self.assigned is None else self.assigned - self.requested,
            "handling_s": None if decided is None else decided - self.assigned,
            "candidates": len(self.candidate_set.candidates),
            "chosen_rank": None if chosen is None else chosen.rank,
            "odd_modifications": ""
            if chosen is None
            else ";".join(m.parameter for m in chosen.odd_modifications),
            "reason": self.reason if decided is not None else "",
        }


# --- the centre ------------------------------------------------------------------------------


class ControlCentre:
    """``count`` operators who decide with ``policy`` after a ``response_time`` each.

    Parameters
    ----------
    count
        Operators on duty (≥ 1).
    policy, params
        The decision policy (a name in
        :data:`~dcpp_sumo.operators.remote_operator.POLICIES`) and what it needs.
    response_time
        The handling time of one request [s].
    seed
        Seed of the centre's generator.
    discipline
        One of :data:`DISCIPLINES`.
    link
        The vehicle–centre link (none: instantaneous, never down).
    """

    def __init__(
        self,
        count: int,
        policy: str,
        response_time: ResponseTime,
        seed: int,
        discipline: str = "fifo",
        link: Link | None = None,
        params: Mapping[str, Any] | None = None,
    ) -> None:
        if count < 1:
            raise ValueError(f"count must be >= 1, got {count}")
        if discipline not in DISCIPLINES:
            raise ValueError(f"discipline must be one of {DISCIPLINES}, got {discipline!r}")
        self.count = count
        self.policy = policy
        self._policy = POLICIES[policy]
        self.response_time = response_time
        self.discipline = discipline
        self.link = link or Link()
        self.params = MappingProxyType(dict(params or {}))
        self.rng = np.random.default_rng(seed)
        self.tickets: list[Ticket] = []
        self._arrivals: list[tuple[float, int, Ticket]] = []  # crossing the link (heap)
        self._queue: deque[Ticket] = deque()  # arrived, waiting for an operator
        self._free_at = [0.0] * count  # per operator: when the current request is done
        self._busy: list[list[tuple[float, float]]] = [[] for _ in range(count)]
        self._now = -math.inf

    def port(self, vehicle: str, held_up: Callable[[], int] | None = None) -> Port:
        """The interface one vehicle's Algorithm 1 loop uses (``held_up``: how many vehicles
        the vehicle holds up now, for ``most_blocked_first``)."""
        return Port(self, vehicle, held_up or (lambda: 0))

    def submit(self, ticket_args: dict[str, Any], now: float) -> Ticket:
        """Send a request at ``now`` [s]; it arrives after crossing the link."""
        self.advance(now)
        arrived = self.link.cross(now, self.rng)
        ticket = Ticket(len(self.tickets) + 1, requested=float(now), arrived=arrived,
                        **ticket_args)  # fmt: skip
        self.tickets.append(ticket)
        heapq.heappush(self._arrivals, (arrived, ticket.number, ticket))
        return ticket

    def withdraw(self, ticket: Ticket, now: float) -> None:
        """The vehicle no longer needs ``ticket`` at ``now`` [s]: out of the queue (or off the
        link), or its operator stops handling it and takes the next one; nothing when it is
        decided already."""
        self.advance(now)
        if ticket.decided is not None and ticket.decided <= now + TIME_TOLERANCE:
            return
        ticket.withdrawn = float(now)
        if ticket.assigned is None:
            if ticket in self._queue:
                self._queue.remove(ticket)
            else:
                self._arrivals = [a for a in self._arrivals if a[2] is not ticket]
                heapq.heapify(self._arrivals)
            return
        op = ticket.operator
        ticket.decided = ticket.delivered = float(now)
        ticket.choice, ticket.reason = None, "withdrawn: the way cleared"
        self._free_at[op] = float(now)
        start, _ = self._busy[op][-1]
        self._busy[op][-1] = (start, float(now))
        self.advance(now)

    def close(self, end: float) -> None:
        """The run ended at ``end`` [s]: every assignment up to then is made."""
        self.advance(max(end, self._now))

    def advance(self, now: float) -> None:
        """Process every arrival and assignment up to ``now`` [s], in time order."""
        if now < self._now - TIME_TOLERANCE:
            raise ValueError(f"time went back: {now} < {self._now}")
        self._now = max(self._now, now)
        while True:
            t_arrival = self._arrivals[0][0] if self._arrivals else math.inf
            op = min(range(self.count), key=lambda i: (self._free_at[i], i))
            t_assign = math.inf  # an operator is free and somebody waits
            if self._queue:  # in the order of arrival
                t_assign = max(self._free_at[op], self._queue[0].arrived)
            t_next = min(t_arrival, t_assign)
            if t_next == math.inf or t_next > now + TIME_TOLERANCE:
                return
            if t_arrival <= t_assign:  # arrivals first: one arriving as an operator frees up
                _, _, ticket = heapq.heappop(self._arrivals)  # competes for that operator
                self._queue.append(ticket)
            else:
                self._assign(op, t_assign)

    def _assign(self, op: int, at: float) -> None:
        """Operator ``op`` takes the next request at ``at`` [s] and decides it."""
        if self.discipline == "most_blocked_first":
            ticket = max(self._queue, key=lambda t: (t.held_up(), -t.arrived, -t.number))
            self._queue.remove(ticket)
        else:
            ticket = self._queue.popleft()
        handling = max(float(self.response_time.sample(self.rng)), 0.0)
        ticket.assigned, ticket.operator = at, op
        ticket.decided = at + handling
        ticket.choice, ticket.reason = self._decide(ticket)
        ticket.delivered = self.link.cross(ticket.decided, self.rng)
        self._free_at[op] = ticket.decided
        self._busy[op].append((at, ticket.decided))

    def _decide(self, ticket: Ticket) -> tuple[int | None, str]:
        n = len(ticket.candidate_set.candidates)
        if n == 0:
            return None, "no candidates to choose from"
        params = MappingProxyType({**self.params, REQUEST_NUMBER: ticket.request_number})
        choice, reason = self._policy(ticket.candidate_set, self.rng, params)
        if choice is not None and not 0 <= choice < n:
            raise ValueError(f"policy {self.policy!r} chose {choice}, not in 0..{n - 1}")
        return choice, reason

    def utilisation(self, horizon: float) -> list[float]:
        """Per operator: the share of ``[0, horizon]`` [s] spent handling requests."""
        if horizon <= 0:
            return [0.0] * self.count
        return [
            sum(max(0.0, min(b, horizon) - a) for a, b in spans if a < horizon) / horizon
            for spans in self._busy
        ]

    def summary(self, horizon: float, automated: int) -> dict[str, Any]:
        """The ``fleet`` block of ``summary.json`` for a run of ``horizon`` [s].

        Waits [s] are from the request to an operator taking it; a request never taken counts
        with its wait until it was withdrawn or the run ended (a lower bound), so an overloaded
        centre's queue is not left out. ``p_wait_over_30s``: the share of requests that waited
        longer than 30 s, of those whose wait is known to be above or below (a request
        withdrawn or pending after less than 30 s is left out).
        """
        self.close(horizon)
        spans = [t.wait(horizon) for t in self.tickets]
        waits = np.array([w for w, _ in spans])
        over = sum(1 for w, _ in spans if w > WAIT_TARGET)
        known = over + sum(1 for w, done in spans if done and w <= WAIT_TARGET)
        util = self.utilisation(horizon)
        outcomes = [t.outcome(horizon) for t in self.tickets]
        return {
            "automated": automated,
            "operators": self.count,
            "discipline": self.discipline,
            "requests": len(self.tickets),
            "answered": sum(1 for o in outcomes if o in ("approved", "rejected")),
            "withdrawn": outcomes.count("withdrawn"),
            "pending": outcomes.count("pending"),
            "mean_wait_s": round(float(waits.mean()), 3) if len(waits) else None,
            "p95_wait_s": round(float(np.percentile(waits, 95)), 3) if len(waits) else None,
            "p_wait_over_30s": round(over / known, 4) if known else None,
            "operator_utilisation": round(float(np.mean(util)), 4),
            "per_operator": [
                {"operator": i, "requests": len(self._busy[i]), "utilisation": round(u, 4)}
                for i, u in enumerate(util)
            ],
        }


class Port:
    """One vehicle's view of the centre, with the interface of a ``RemoteOperator``."""

    def __init__(self, centre: ControlCentre, vehicle: str, held_up: Callable[[], int]) -> None:
        self.centre = centre
        self.vehicle = vehicle
        self.held_up = held_up
        self.request_count = 0
        """Requests sent in the current assistance case."""

    def request(self, candidate_set: CandidateSet, now: float) -> Ticket:
        """Send the candidates at ``now`` [s]; poll the returned ticket."""
        self.request_count += 1
        args = {"vehicle": self.vehicle, "candidate_set": candidate_set,
                "request_number": self.request_count, "held_up": self.held_up}  # fmt: skip
        return self.centre.submit(args, now)

    def poll(self, ticket: Ticket, now: float) -> Decision | None:
        """The decision once it has reached the vehicle at ``now`` [s], else None."""
        self.centre.advance(now)
        if now < ticket.due - TIME_TOLERANCE:
            return None
        return Decision(ticket.choice, ticket.reason, ticket.due, ticket.due - ticket.requested)

    def withdraw(self, ticket: Ticket, now: float) -> None:
        """The vehicle's way cleared at ``now`` [s]: it no longer needs ``ticket``."""
        self.centre.withdraw(ticket, now)

    def reset_case(self) -> None:
        """End the assistance case: the next request is the first of a new case."""
        self.request_count = 0


# --- the closed form the queue is checked against --------------------------------------------


def erlang_c(servers: int, arrival_rate: float, service_rate: float) -> float:
    """Probability that a request of an M/M/c queue waits (Erlang's C formula):
    ``servers`` = c, rates [1/s]; 1 when the queue is unstable (λ ≥ cμ)."""
    a = arrival_rate / service_rate  # offered load [Erlang]
    if a >= servers:
        return 1.0
    term, total = 1.0, 1.0  # a^k / k!, summed for k < c
    for k in range(1, servers):
        term *= a / k
        total += term
    top = term * a / servers * servers / (servers - a)  # a^c / c! · c / (c − a)
    return top / (total + top)


def mmc_mean_wait(servers: int, arrival_rate: float, service_rate: float) -> float:
    """Mean wait in the queue of an M/M/c system [s]: ``C / (cμ − λ)``."""
    if arrival_rate >= servers * service_rate:
        return math.inf
    return erlang_c(servers, arrival_rate, service_rate) / (servers * service_rate - arrival_rate)


def busy_overlaps(records: Sequence[Mapping[str, Any]]) -> list[tuple[int, int]]:
    """Pairs of request numbers one operator handled at overlapping times (should be none),
    from ``requests.csv`` rows."""
    by_op: dict[Any, list[tuple[float, float, int]]] = {}
    for r in records:
        if r.get("assigned") is not None and r.get("decided") is not None:
            by_op.setdefault(r["operator"], []).append((r["assigned"], r["decided"], r["request"]))
    bad = []
    for spans in by_op.values():
        spans.sort()
        for (_, b0, n0), (a1, _, n1) in itertools.pairwise(spans):
            if a1 < b0 - TIME_TOLERANCE:
                bad.append((n0, n1))
    return bad
