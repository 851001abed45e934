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

Human seats (``seats``: names) take requests from the queue as simulated operators do (a free
seat before a simulated operator free at the same time), but their decision comes from
outside: :meth:`ControlCentre.offers` lists what is on a seat's screen,
:meth:`ControlCentre.answer` decides it (``approve`` a rank, ``reject``, ``replan``) and the
decision crosses the link back; a bad answer raises
:class:`~dcpp_sumo.errors.StaleAnswer` and changes nothing. A seat that does not answer within
``timeout`` [s] loses the request (``on_timeout``). :meth:`ControlCentre.queue_view` is the
control-centre panel. All of it is single-threaded: the caller (the run's step hook,
:mod:`dcpp_sumo.run.hooks`) calls it between simulation steps.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from dcpp_sumo.errors import StaleAnswer
from dcpp_sumo.operators.remote_operator import (
    POLICIES,
    REQUEST_NUMBER,
    TIME_TOLERANCE,
    Decision,
    ResponseTime,
)
from dcpp_sumo.operators.requests import (
    ACTIONS,
    HUMAN_PREFIX,
    ON_TIMEOUT,
    REQUEST_COLUMNS,
    Offer,
    QueueEntry,
    Ticket,
)

if TYPE_CHECKING:
    from dcpp_sumo.dcpp.candidates import CandidateSet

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


# --- the centre ------------------------------------------------------------------------------


class ControlCentre:
    """``count`` simulated operators who decide with ``policy`` after a ``response_time``
    each, and the human ``seats`` (names) whose decisions come from :meth:`answer`.

    Parameters
    ----------
    count
        Simulated operators on duty (≥ 0; with the seats at least one operator).
    policy, params
        The simulated operators' policy (a name in
        :data:`~dcpp_sumo.operators.remote_operator.POLICIES`; ``human`` when there are none)
        and what it needs.
    response_time
        The handling time of one request by a simulated operator [s].
    seed
        Seed of the centre's generator.
    discipline
        One of :data:`DISCIPLINES`.
    link
        The vehicle–centre link (none: instantaneous, never down).
    seats
        Names of the human seats (``requests.csv``: ``human:NAME``).
    timeout
        A seat that leaves a request unanswered this long [s] loses it (None: never).
    on_timeout, timeout_policy
        Then (:data:`ON_TIMEOUT`): ``reject`` it, or hand it to a ``simulated`` operator of
        the pool (first in line), or, with none, decide it at once with ``timeout_policy``.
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
        *,
        seats: Sequence[str] = (),
        timeout: float | None = None,
        on_timeout: str = "reject",
        timeout_policy: str = "recommended",
    ) -> None:
        if count < 0 or count + len(seats) < 1:
            raise ValueError(f"count must be >= 1 (or >= 0 with seats), got {count}")
        if discipline not in DISCIPLINES:
            raise ValueError(f"discipline must be one of {DISCIPLINES}, got {discipline!r}")
        if count and policy not in POLICIES:
            raise ValueError(f"simulated operators need a policy of {tuple(POLICIES)}")
        if on_timeout not in ON_TIMEOUT or timeout_policy not in POLICIES:
            raise ValueError(f"on_timeout {on_timeout!r} / timeout_policy {timeout_policy!r}")
        if len(set(seats)) != len(seats):
            raise ValueError(f"seat names repeat: {list(seats)}")
        self.count = count
        self.policy = policy
        self._policy = POLICIES.get(policy)
        self.response_time = response_time
        self.discipline = discipline
        self.link = link or Link()
        self.params = MappingProxyType(dict(params or {}))
        self.seats = tuple(seats)
        self.timeout, self.on_timeout = timeout, on_timeout
        self.timeout_policy = timeout_policy
        self.rng = np.random.default_rng(seed)
        self.tickets: list[Ticket] = []
        self._arrivals: list[tuple[float, int, Ticket]] = []  # crossing the link (heap)
        self._queue: deque[Ticket] = deque()  # arrived, waiting for an operator
        self._handover: deque[Ticket] = deque()  # timed out at a seat, for a simulated one
        slots = count + len(self.seats)
        self._free_at = [0.0] * slots  # per operator: when the current request is done
        self._busy: list[list[tuple[float, float]]] = [[] for _ in range(slots)]
        self._held: dict[int, Ticket] = {}  # seat slot → the request on its screen
        self._now = -math.inf

    def operator_name(self, slot: int) -> int | str:
        """``requests.csv``'s operator of slot ``slot``: the simulated operator's index, or
        ``human:NAME``."""
        return slot if slot < self.count else HUMAN_PREFIX + self.seats[slot - self.count]

    def port(self, vehicle: str, held_up: Callable[[], int] | None = None) -> Port:
        """The interface one vehicle's Algorithm 1 loop uses (``held_up``: how many vehicles
        the vehicle holds up now, for ``most_blocked_first``)."""
        return Port(self, vehicle, held_up or (lambda: 0))

    def submit(self, ticket_args: dict[str, Any], now: float) -> Ticket:
        """Send a request at ``now`` [s]; it arrives after crossing the link."""
        self.advance(now)
        arrived = self.link.cross(now, self.rng)
        ticket = Ticket(len(self.tickets) + 1, requested=float(now), arrived=arrived,
                        ready=arrived, **ticket_args)  # fmt: skip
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
            for waiting in (self._queue, self._handover):
                if ticket in waiting:
                    waiting.remove(ticket)
                    return
            self._arrivals = [a for a in self._arrivals if a[2] is not ticket]
            heapq.heapify(self._arrivals)
            return
        if self._held.get(ticket.slot) is ticket:
            del self._held[ticket.slot]
        ticket.decided = ticket.delivered = float(now)
        ticket.choice, ticket.reason = None, "withdrawn: the way cleared"
        self._release(ticket.slot, float(now))
        self.advance(now)

    def close(self, end: float) -> None:
        """The run ended at ``end`` [s]: every assignment up to then is made."""
        self.advance(max(end, self._now))

    def records(self, end: float) -> list[dict[str, Any]]:
        """``requests.csv``'s rows (:data:`REQUEST_COLUMNS`) of a run that ended at ``end``."""
        self.close(end)
        return [{c: r[c] for c in REQUEST_COLUMNS} for r in (t.record(end) for t in self.tickets)]

    def advance(self, now: float) -> None:
        """Process every arrival, timeout and assignment up to ``now`` [s], in time order."""
        if now < self._now - TIME_TOLERANCE:
            raise ValueError(f"time went back: {now} < {self._now}")
        self._now = max(self._now, now)
        while True:
            t_arrival = self._arrivals[0][0] if self._arrivals else math.inf
            t_timeout, seat = self._next_timeout()
            t_assign, op = self._next_assignment()
            t_next = min(t_arrival, t_timeout, t_assign)
            if t_next == math.inf or t_next > now + TIME_TOLERANCE:
                return
            if t_arrival <= min(t_timeout, t_assign):  # arrivals first: one arriving as an
                _, _, ticket = heapq.heappop(self._arrivals)  # operator frees up competes
                self._queue.append(ticket)  # for that operator
            elif t_timeout <= t_assign:
                self._time_out(seat, t_timeout)
            else:
                self._assign(op, t_assign)

    def _next_timeout(self) -> tuple[float, int]:
        if self.timeout is None or not self._held:
            return math.inf, -1
        return min((t.assigned + self.timeout, slot) for slot, t in self._held.items())

    def _next_assignment(self) -> tuple[float, int]:
        """When the next request is taken [s], and by whom: the operator free first (a seat
        before a simulated operator free at the same time; the longest idle, the lowest
        index); seats take only from the queue, simulated operators hand-overs too."""
        queued = self._queue[0].arrived if self._queue else math.inf  # in arrival order
        handed = self._handover[0].ready if self._handover else math.inf
        best: tuple[float, bool, float, int] = (math.inf, True, math.inf, -1)
        for i, free in enumerate(self._free_at):
            seat = i >= self.count
            head = queued if seat else min(queued, handed)
            if head < math.inf and free < math.inf:
                best = min(best, (max(free, head), not seat, free, i))
        return best[0], best[3]

    def _assign(self, op: int, at: float) -> None:
        """Operator ``op`` takes the next request at ``at`` [s]; a simulated one decides it."""
        seat = op >= self.count
        if not seat and self._handover and self._handover[0].ready <= at + TIME_TOLERANCE:
            ticket = self._handover.popleft()
        elif self.discipline == "most_blocked_first":
            ticket = max(self._queue, key=lambda t: (t.held_up(), -t.arrived, -t.number))
            self._queue.remove(ticket)
        else:
            ticket = self._queue.popleft()
        ticket.assigned, ticket.slot, ticket.operator = at, op, self.operator_name(op)
        if seat:  # busy until the person answers (or the timeout)
            self._free_at[op] = math.inf
            self._held[op] = ticket
            self._busy[op].append((at, math.inf))
            return
        handling = max(float(self.response_time.sample(self.rng)), 0.0)
        ticket.decided = at + handling
        ticket.choice, ticket.reason = self._decide(ticket, self._policy, self.policy)
        if ticket.timed_out is not None:
            ticket.reason = f"{ticket.timed_out} did not answer in {self.timeout:g} s; " + (
                ticket.reason
            )
        ticket.action = "reject" if ticket.choice is None else "approve"
        ticket.delivered = self.link.cross(ticket.decided, self.rng)
        self._free_at[op] = ticket.decided
        self._busy[op].append((at, ticket.decided))

    def _release(self, op: int, at: float) -> None:
        """Operator ``op`` is done with its request at ``at`` [s]."""
        self._free_at[op] = at
        start, _ = self._busy[op][-1]
        self._busy[op][-1] = (start, at)

    def _time_out(self, slot: int, at: float) -> None:
        """Seat ``slot`` did not answer by ``at`` [s]: the request is rejected, handed to a
        simulated operator (first in line) or decided by the timeout policy at once."""
        ticket = self._held.pop(slot)
        self._release(slot, at)
        name = ticket.timed_out = str(self.operator_name(slot))
        late = f"{name} did not answer in {self.timeout:g} s"
        if self.on_timeout == "simulated" and self.count > 0:
            ticket.assigned = ticket.slot = ticket.operator = None
            ticket.ready = at
            self._handover.append(ticket)
            return
        ticket.action, ticket.decided = "timeout", at
        if self.on_timeout == "simulated":
            policy = POLICIES[self.timeout_policy]
            choice, reason = self._decide(ticket, policy, self.timeout_policy)
            ticket.choice, ticket.reason = choice, f"{late}; {reason}"
        else:
            ticket.choice, ticket.reason = None, f"timeout: {late}"
        ticket.delivered = self.link.cross(at, self.rng)

    def _decide(self, ticket: Ticket, policy: Callable, name: str) -> tuple[int | None, str]:
        n = len(ticket.candidate_set.candidates)
        if n == 0:
            return None, "no candidates to choose from"
        params = MappingProxyType({**self.params, REQUEST_NUMBER: ticket.request_number})
        choice, reason = policy(ticket.candidate_set, self.rng, params)
        if choice is not None and not 0 <= choice < n:
            raise ValueError(f"policy {name!r} chose {choice}, not in 0..{n - 1}")
        return choice, reason

    # --- the seats' side -----------------------------------------------------------------

    def _seat(self, seat: str) -> int:
        if seat not in self.seats:
            raise StaleAnswer(f"no seat {seat!r} (seats: {', '.join(self.seats) or 'none'})")
        return self.count + self.seats.index(seat)

    def offers(self, seat: str, now: float) -> list[Offer]:
        """The requests assigned to ``seat`` and not answered at ``now`` [s] (one at most: a
        seat handles one request at a time)."""
        self.advance(now)
        ticket = self._held.get(self._seat(seat))
        if ticket is None:
            return []
        cands = ticket.candidate_set.candidates
        rec = ticket.candidate_set.recommended.rank if cands else 0
        return [Offer(ticket.number, ticket.vehicle, ticket.candidate_set, rec, ticket.assigned)]

    def answer(self, seat: str, request: int, action: str, rank: int | None,
               shown_wall_s: float, answered_wall_s: float, now: float) -> Ticket:  # fmt: skip
        """``seat``'s answer to request number ``request`` at ``now`` [s]: ``action`` of
        :data:`ACTIONS`, ``rank`` (1-based) of the candidate for ``approve`` (None
        otherwise); the wall-clock times [s] when the candidates were on screen and when the
        person answered. The decision crosses the link back; the seat takes the next request.

        Raises
        ------
        StaleAnswer
            An unknown seat or action, a request not on that seat's screen (unknown, stale,
            another seat's, answered already, timed out, withdrawn), a rank that does not
            exist, wall times out of order; nothing changes then.
        """
        self.advance(now)
        slot = self._seat(seat)
        ticket = self._answerable(slot, request)
        choice = self._choice(ticket, action, rank)
        for value in (shown_wall_s, answered_wall_s):
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not math.isfinite(value)
            ):
                raise StaleAnswer(f"wall-clock times must be numbers, got {value!r}")
        if answered_wall_s < shown_wall_s:
            raise StaleAnswer("answered_wall_s is before shown_wall_s")
        del self._held[slot]
        self._release(slot, float(now))
        name = self.operator_name(slot)
        ticket.action, ticket.choice, ticket.decided = action, choice, float(now)
        ticket.shown_wall, ticket.answered_wall = float(shown_wall_s), float(answered_wall_s)
        rec = ticket.candidate_set.recommended.rank if ticket.candidate_set.candidates else 0
        ticket.reason = {
            "approve": f"{name}: approved rank {rank} (recommended: rank {rec})",
            "reject": f"{name}: rejected",
            "replan": f"{name}: asked for a re-plan",
        }[action]
        ticket.delivered = self.link.cross(float(now), self.rng)
        self.advance(now)
        return ticket

    def _answerable(self, slot: int, request: Any) -> Ticket:
        """The ticket ``request`` names, if it is on seat ``slot``'s screen."""
        if isinstance(request, bool) or not isinstance(request, int):
            raise StaleAnswer(f"unknown request {request!r}")
        if not 1 <= request <= len(self.tickets):
            raise StaleAnswer(f"unknown request {request}")
        ticket, name = self.tickets[request - 1], self.operator_name(slot)
        if self._held.get(slot) is ticket:
            return ticket
        if ticket.withdrawn is not None:
            raise StaleAnswer(f"request {request} was withdrawn (the vehicle's way cleared)")
        if ticket.timed_out == name:
            raise StaleAnswer(f"request {request} timed out at {name}")
        if ticket.operator == name:
            raise StaleAnswer(f"request {request} was answered already")
        if ticket.operator is not None:
            raise StaleAnswer(f"request {request} is handled by {ticket.operator}")
        raise StaleAnswer(f"request {request} is not assigned to {name}")

    @staticmethod
    def _choice(ticket: Ticket, action: Any, rank: Any) -> int | None:
        """The candidate index ``approve`` of ``rank`` names (None for the other actions)."""
        if action not in ACTIONS:
            raise StaleAnswer(f"unknown action {action!r} (valid: {', '.join(ACTIONS)})")
        if action != "approve":
            if rank is not None:
                raise StaleAnswer(f"a rank goes with approve only, got {action} {rank!r}")
            return None
        cands = ticket.candidate_set.candidates
        for i, c in enumerate(cands):
            if not isinstance(rank, bool) and isinstance(rank, int) and c.rank == rank:
                return i
        ranks = f"ranks 1..{len(cands)}" if cands else "no candidates: reject or replan"
        raise StaleAnswer(f"request {ticket.number} has no candidate of rank {rank!r} ({ranks})")

    def queue_view(self, now: float) -> list[QueueEntry]:
        """Every request not decided at ``now`` [s], in the order they were sent."""
        self.advance(now)
        out = []
        for t in self.tickets:
            if t.withdrawn is not None or (t.decided is not None and t.decided <= now):
                continue
            state = "link" if t.arrived > now else "queued" if t.assigned is None else "handling"
            out.append(QueueEntry(t.number, t.vehicle, state, now - t.requested, t.operator))
        return out

    # --- figures ---------------------------------------------------------------------------

    def utilisation(self, horizon: float) -> list[float]:
        """Per operator (the seats after the simulated ones): the share of ``[0, horizon]``
        [s] spent handling requests."""
        if horizon <= 0:
            return [0.0] * len(self._busy)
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
        out = {
            "automated": automated,
            "operators": len(self._busy),
            "discipline": self.discipline,
            "requests": len(self.tickets),
            "answered": sum(1 for o in outcomes if o in ("approved", "rejected", "replan")),
            "withdrawn": outcomes.count("withdrawn"),
            "pending": outcomes.count("pending"),
            "mean_wait_s": round(float(waits.mean()), 3) if len(waits) else None,
            "p95_wait_s": round(float(np.percentile(waits, 95)), 3) if len(waits) else None,
            "p_wait_over_30s": round(over / known, 4) if known else None,
            "operator_utilisation": round(float(np.mean(util)), 4),
            "per_operator": [
                {
                    "operator": self.operator_name(i),
                    "requests": len(self._busy[i]),
                    "utilisation": round(u, 4),
                }
                for i, u in enumerate(util)
            ],
        }
        if self.seats:
            out["seats"] = len(self.seats)
            out["timeouts"] = sum(1 for t in self.tickets if t.timed_out is not None)
        return out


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
        person = ticket.operator if isinstance(ticket.operator, str) else ""
        return Decision(ticket.choice, ticket.reason, ticket.due, ticket.due - ticket.requested,
                        replan=ticket.action == "replan", operator=person)  # fmt: skip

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
