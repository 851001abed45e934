"""The requests of a control centre and their records: :class:`Ticket` (one request, its
times and decision; a row of ``requests.csv``), what a human seat sees (:class:`Offer`) and
the control-centre panel (:class:`QueueEntry`). Columns and units: ``docs/runs.md``."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from dcpp_sumo.dcpp.candidates import CandidateSet

REQUEST_COLUMNS = (
    "request", "vehicle", "requested", "arrived", "assigned", "operator", "decided",
    "delivered", "withdrawn", "outcome", "wait_s", "handling_s", "candidates", "chosen_rank",
    "odd_modifications", "reason", "action", "recommended_rank", "decision_sim_s",
    "decision_wall_s",
)  # fmt: skip
"""The columns of ``requests.csv`` (:meth:`Ticket.record`'s keys, in order)."""
ACTIONS = ("approve", "reject", "replan")
"""What a seat may answer: drive a candidate, reject them all, or ask the vehicle to plan
again (a new request, not counted as a rejection)."""
ON_TIMEOUT = ("reject", "simulated")
"""What happens to a request a seat leaves unanswered for the timeout."""
HUMAN_PREFIX = "human:"
"""``requests.csv``'s ``operator`` of a seat: ``human:NAME``."""


@dataclass(frozen=True)
class Offer:
    """A request on a seat's screen: ``request`` (its number: ``requests.csv``'s ``request``),
    the ``vehicle`` that asks, its ``candidate_set``, the rank of the recommended candidate
    (``recommended_rank``, 1-based) and when the seat got it (``assigned_s`` [s, simulation
    time])."""

    request: int
    vehicle: str
    candidate_set: CandidateSet = field(repr=False)
    recommended_rank: int
    assigned_s: float


@dataclass(frozen=True)
class QueueEntry:
    """An unanswered request as the control-centre panel shows it. ``state``: ``link``
    (crossing to the centre), ``queued`` (waiting for an operator) or ``handling``
    (``operator`` has it: an index, or ``human:NAME``); ``waiting_s`` [s] since the vehicle
    sent it."""

    request: int
    vehicle: str
    state: str
    waiting_s: float
    operator: int | str | None


@dataclass(eq=False)
class Ticket:
    """One request in the centre. Times [s] (simulation time); None until they happen;
    ``shown_wall`` and ``answered_wall`` [s, wall clock] for a seat's answer."""

    number: int
    vehicle: str
    candidate_set: CandidateSet = field(repr=False)
    requested: float
    arrived: float
    request_number: int
    held_up: Callable[[], int] = field(repr=False, default=lambda: 0)
    assigned: float | None = None
    slot: int | None = None  # the operator's index in the centre (seats after the simulated)
    operator: int | str | None = None  # ``requests.csv``'s operator: index or ``human:NAME``
    decided: float | None = None
    delivered: float | None = None
    choice: int | None = None
    reason: str = ""
    action: str | None = None  # approve, reject, replan, timeout (the seat's time ran out)
    withdrawn: float | None = None
    shown_wall: float | None = None
    answered_wall: float | None = None
    timed_out: str | None = None  # the seat that did not answer in time
    ready: float = 0.0  # when it can be assigned: its arrival, or a hand-over's timeout

    @property
    def due(self) -> float:
        """When the decision reaches the vehicle [s] (infinity while it is not made)."""
        return math.inf if self.delivered is None else self.delivered

    def outcome(self, end: float = math.inf) -> str:
        """``approved``, ``rejected``, ``replan`` (a seat asked for a new plan), ``timeout``
        (rejected: the seat did not answer in time), ``withdrawn`` (the vehicle no longer
        needed it) or ``pending`` (not decided by ``end`` [s], the run's end)."""
        if self.withdrawn is not None:
            return "withdrawn"
        if self.decided is None or self.decided > end:
            return "pending"
        if self.choice is None and self.action in ("timeout", "replan"):
            return self.action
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
        handling = None if decided is None else decided - self.assigned
        wall = None
        if decided is not None and None not in (self.shown_wall, self.answered_wall):
            wall = self.answered_wall - self.shown_wall
        cands = self.candidate_set.candidates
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
            "handling_s": handling,
            "candidates": len(cands),
            "chosen_rank": None if chosen is None else chosen.rank,
            "odd_modifications": ""
            if chosen is None
            else ";".join(m.parameter for m in chosen.odd_modifications),
            "reason": self.reason if decided is not None else "",
            "action": self.action if decided is not None else None,
            "recommended_rank": self.candidate_set.recommended.rank if cands else None,
            "decision_sim_s": handling,
            "decision_wall_s": wall,
        }
