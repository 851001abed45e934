r"""The paper's Algorithm 1 as a state machine, advanced once per simulation step.

::

    nominal ──(stopped behind a blocking obstacle for blocked_time)──► blocked
    blocked ──► requested: FindPathCandidates ──(zero candidates)──► mrm
    requested ──► waiting: candidates sent, the operator thinks (simulation time passes)
    waiting ──(reject; past max_rejections: mrm)──► requested (fresh candidates)
    waiting ──(choice)──► isValid against the state now ──(not valid)──► requested
                                                        └─(valid)──► executing
    executing ──(gap check fails longer than hold_timeout)──► mrm
    executing ──(path done)──► resumed: route reset, overlay dropped, autonomous again
    mrm ──(retry_after)──► requested;  mrm / blocked ──(the obstacle left)──► nominal ("cleared")

The loop runs in one of three :class:`Mode`\ s: ``assist`` (the paper's loop, strategy
``dcpp``), ``observe`` (only ``blocked`` and ``cleared`` are logged: strategies ``wait``,
``human``, ``baseline``) and ``reroute`` (after ``blocked_time`` the vehicle tries once to
reroute within its nominal ODD: strategy ``nominal_reroute``).

The vehicle side and the operator are ports (:class:`VehiclePort`, :class:`OperatorPort`):
the co-simulation passes its libsumo-backed implementation, tests pass fakes.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Protocol

from dcpp_sumo.errors import NoCandidates

log = logging.getLogger(__name__)


class Phase(StrEnum):
    NOMINAL = "nominal"
    BLOCKED = "blocked"
    REQUESTED = "requested"
    WAITING = "waiting"
    EXECUTING = "executing"
    MRM = "mrm"
    RESUMED = "resumed"


class Mode(StrEnum):
    ASSIST = "assist"
    OBSERVE = "observe"
    REROUTE = "reroute"


class VehiclePort(Protocol):
    """What the assistance loop asks of the automated vehicle."""

    def stopped_behind_obstacle(self) -> bool: ...
    def obstacles_gone(self) -> bool: ...  # every obstacle has left the network
    def find_candidates(self) -> Any: ...  # a CandidateSet; raises NoCandidates
    def is_valid(self, candidate: Any) -> bool: ...
    def start(self, candidate: Any) -> None: ...
    def drive(self) -> str: ...  # "running" | "hold" | "done"
    def minimal_risk(self) -> None: ...
    def resume(self) -> None: ...
    def reroute(self) -> bool: ...  # within the nominal ODD; True when a new route was found


class OperatorPort(Protocol):
    """What the assistance loop asks of the remote operator."""

    def request(self, candidate_set: Any, now: float) -> Any: ...
    def poll(self, pending: Any, now: float) -> Any: ...  # a Decision or None
    def reset_case(self) -> None: ...


@dataclass(frozen=True)
class AssistanceConfig:
    """Times [s] and limits of the loop (the scenario's ``[assistance]`` table)."""

    blocked_time: float = 5.0
    max_rejections: int = 3
    retry_after: float = 30.0
    hold_timeout: float = 20.0


@dataclass(frozen=True)
class Event:
    """One line of the run's ``events.csv``."""

    time: float
    kind: str
    details: str = ""


@dataclass
class AssistanceLoop:
    """Algorithm 1 for one ego; ``step(now)`` once per simulation step."""

    vehicle: VehiclePort
    operator: OperatorPort
    config: AssistanceConfig = field(default_factory=AssistanceConfig)
    mode: Mode = Mode.ASSIST
    phase: Phase = Phase.NOMINAL
    events: list[Event] = field(default_factory=list)
    rounds: list[Any] = field(default_factory=list)  # the candidate sets sent, in order
    executed: list[Any] = field(default_factory=list)  # the candidates started, in order
    completed: list[Any] = field(default_factory=list)  # the candidates driven to the end
    _since: float = 0.0
    _pending: Any = None
    _candidates: Any = None
    _rejections: int = 0
    _hold_since: float | None = None
    _rerouted: bool = False

    def _log(self, now: float, kind: str, details: str = "") -> None:
        self.events.append(Event(round(now, 3), kind, details))
        log.info("t=%.1f %s %s", now, kind, details)

    def _enter(self, phase: Phase, now: float) -> None:
        self.phase, self._since = phase, now

    def step(self, now: float) -> Phase:
        """Advance the state machine by one simulation step; returns the phase after it."""
        handler = getattr(self, f"_on_{self.phase.value}")
        handler(now)
        return self.phase

    def _on_nominal(self, now: float) -> None:
        if self.vehicle.stopped_behind_obstacle():
            self._log(now, "blocked")
            self._enter(Phase.BLOCKED, now)

    def _on_blocked(self, now: float) -> None:
        if not self.vehicle.stopped_behind_obstacle():
            self._log(now, "cleared")  # the way cleared by itself (or the ego found its own)
            self._enter(Phase.NOMINAL, now)
        elif now - self._since < self.config.blocked_time or self.mode == Mode.OBSERVE:
            return
        elif self.mode == Mode.REROUTE:
            if not self._rerouted:
                self._rerouted = True
                found = self.vehicle.reroute()
                self._log(now, "rerouted" if found else "reroute_failed")
        else:
            self._log(now, "assistance_requested")
            self._enter(Phase.REQUESTED, now)

    def _on_requested(self, now: float) -> None:
        try:
            self._candidates = self.vehicle.find_candidates()
        except NoCandidates as exc:
            self._mrm(now, f"zero candidates: {exc}")
            return
        self.rounds.append(self._candidates)
        n = len(self._candidates.candidates)
        self._log(now, "candidates_ready", f"round {len(self.rounds)}: {n} candidate(s)")
        self._pending = self.operator.request(self._candidates, now)
        self._enter(Phase.WAITING, now)

    def _on_waiting(self, now: float) -> None:
        decision = self.operator.poll(self._pending, now)
        if decision is None:
            return
        self._log(
            now,
            "operator_decision",
            "reject"
            if decision.choice is None
            else f"candidate {decision.choice + 1}: {decision.reason}",
        )
        if decision.choice is None:
            self._rejections += 1
            if self._rejections >= self.config.max_rejections:
                self._mrm(now, f"{self._rejections} rejections")
            else:
                self._enter(Phase.REQUESTED, now)
            return
        chosen = self._candidates.candidates[decision.choice]
        if not self.vehicle.is_valid(chosen):
            self._log(now, "invalid", "assistance not valid against the current state: retry")
            self._enter(Phase.REQUESTED, now)
            return
        self.vehicle.start(chosen)
        self.executed.append(chosen)
        self._log(now, "executing", f"candidate {decision.choice + 1}")
        self._hold_since = None
        self._enter(Phase.EXECUTING, now)

    def _on_executing(self, now: float) -> None:
        status = self.vehicle.drive()
        if status == "done":
            self.completed.append(self.executed[-1])
            self.vehicle.resume()
            self.operator.reset_case()
            self._rejections = 0
            self._log(now, "resumed")
            self._enter(Phase.RESUMED, now)
        elif status == "hold":
            self._hold_since = now if self._hold_since is None else self._hold_since
            if now - self._hold_since >= self.config.hold_timeout:
                self._mrm(now, "gap check failed too long")
        else:
            self._hold_since = None

    def _on_mrm(self, now: float) -> None:
        if self.vehicle.obstacles_gone():
            self.vehicle.resume()
            self.operator.reset_case()
            self._log(now, "cleared", "the obstacle left during the minimal-risk manoeuvre")
            self._enter(Phase.NOMINAL, now)
        elif now - self._since >= self.config.retry_after:
            self._rejections = 0
            self._log(now, "assistance_requested", "retry after the minimal-risk manoeuvre")
            self._enter(Phase.REQUESTED, now)

    def _on_resumed(self, now: float) -> None:
        """Assistance is over; a later blockage starts a new case."""
        self._enter(Phase.NOMINAL, now)

    def _mrm(self, now: float, reason: str) -> None:
        self.vehicle.minimal_risk()
        self._log(now, "mrm", reason)
        self._enter(Phase.MRM, now)
