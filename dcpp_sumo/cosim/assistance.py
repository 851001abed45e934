r"""The paper's Algorithm 1 as a state machine, advanced once per simulation step.

It runs "until assistance is no longer needed", from any state::

    nominal ──(stopped behind a blocking obstacle for blocked_time)──► blocked
    blocked ──► requested: FindPathCandidates(request) ──(zero candidates)──► mrm
    requested ──► waiting: candidates sent, the operator thinks (simulation time passes)
    waiting ──(reject; past max_rejections: mrm)──► requested (a changed request)
    waiting ──(choice)──► isValid against the state now ──(not valid)──► requested (changed)
                                                        └─(valid)──► executing
    executing ──(held before moving, or waiting in its lane for a gap in the oncoming traffic,
                 longer than hold_timeout)──► mrm
    executing ──(deadlock: under way, standing longer than deadlock_after with a road user
                 in the way)──► requested: re-plan from the pose now (a new round)
                               └─(zero candidates)──► reversing out along the path ──► mrm
    executing ──(path done)──► resumed: route back, autonomous again (or handback_failed: mrm)
    mrm ──(the way along the path is free again)──► executing ("continuing")
    mrm ──(retry_after)──► requested (a changed request, from the pose now)
    executing ──(the link to the control centre goes down)──► mrm, standing until it is back
    mrm / blocked ──(the obstacle left)──► nominal ("cleared")

Every retry changes the request (:data:`RETRY_LADDER`: more routes, a farther target, a
larger planner budget, a start after a short reverse), so the identical failing request is
never sent twice in a row; the ``assistance_requested`` event says what changed. While the ego
is driven (under remote control), drivers who would get in its way are held: oncoming drivers
who would meet it in their lane stop upstream until it has left, and the drivers behind keep
its way back to where it started free (``hold_traffic``; events ``priority`` /
``priority_released``). Every recovery is an event (``deadlock``, ``reversing``,
``continuing``, ``handback_failed``, ``mrm`` with its reason).

The loop runs in one of three :class:`Mode`\ s: ``assist`` (the paper's loop, strategy
``dcpp``), ``observe`` (only ``blocked`` and ``cleared`` are logged: strategies ``wait``,
``human``, ``baseline``) and ``reroute`` (after ``blocked_time`` the vehicle tries once to
reroute within its nominal ODD: strategy ``nominal_reroute``).

The vehicle side and the operator are ports (:class:`VehiclePort`, :class:`OperatorPort`):
the co-simulation passes its libsumo-backed implementation, tests pass fakes.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, fields
from enum import StrEnum
from typing import Any, Protocol

from dcpp_sumo.dcpp.assistance_settings import AssistanceConfig, Mode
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


class Drive(StrEnum):
    """What one step of the manoeuvre (:meth:`VehiclePort.drive`) came to."""

    RUNNING = "running"  # under way along the path
    HOLD = "hold"  # a gap check holds it (standing, or braking to stand)
    DONE = "done"  # the path is driven to its end
    VOID = "void"  # before it moved, SUMO drove it on: the way cleared, the manoeuvre is moot


EXECUTION_ENDS: frozenset[str] = frozenset({Phase.RESUMED.value, Phase.MRM.value, "cleared"})
"""The event kinds that end an ``executing`` span (the ego handed back, or a minimal-risk
manoeuvre, or the way cleared before it began): the summary's ``execution_s`` counts from
``executing`` to the next of them."""


@dataclass(frozen=True)
class Request:
    """What one FindPathCandidates call asks for, relative to the ODD profile.

    ``k`` × the profile's k routes, the target ``target`` × its ``target_distance`` past the
    obstacle, ``budget`` × the sampling planner's iterations (and time cap), and ``reverse``
    [m]: start after reversing straight back this far (where there is room behind).
    """

    k: int = 1
    target: float = 1.0
    budget: int = 1
    reverse: float = 0.0

    def changes(self, before: Request) -> str:
        """What differs from ``before``, e.g. ``"k ×1 → ×2, target ×1 → ×1.5"``."""
        out = []
        for f in fields(self):
            a, b = getattr(before, f.name), getattr(self, f.name)
            if a != b:
                was, now = (
                    (f"{a:g} m", f"{b:g} m") if f.name == "reverse" else (f"×{a:g}", f"×{b:g}")
                )
                out.append(f"{f.name} {was} → {now}")
        return ", ".join(out) or "nothing"


RETRY_LADDER: tuple[Request, ...] = (
    Request(),
    Request(k=2),
    Request(k=2, target=1.5),
    Request(k=4, target=1.5, budget=4),
    Request(k=4, target=2.0, budget=4, reverse=3.0),
)
"""The requests of one case in order: each retry takes the next (after the last, the first
again), so two requests in a row always differ."""


@dataclass(frozen=True)
class Situation:
    """Where the ego is and what holds it (the vehicle's report, any phase).

    ``moved``: under remote control away from where it stood (a manoeuvre under way);
    ``standing``: slower than the vehicle's standing speed; ``exposed``: off its nominal lanes
    (in an O+ area: the oncoming lane, a sidewalk, ...); ``oncoming``: in an oncoming lane;
    ``in_the_way``: the road users a gap check waits for; ``gap_wait``: only the gap
    acceptance before an oncoming lane holds it (traffic passing); ``on_route``: SUMO can take
    it over
    where it is (a lane of its route, heading along it); ``path_free``: the rest of the path it
    was driving is free (it can go on).
    """

    moved: bool = False
    standing: bool = True
    exposed: bool = False
    oncoming: bool = False
    in_the_way: tuple[str, ...] = ()
    gap_wait: bool = False
    on_route: bool = True
    path_free: bool = False


@dataclass(frozen=True)
class Handback:
    """How the ego was handed back to SUMO: ``ok`` (else it stands where it is), ``how`` (the
    event's details), ``pending`` (call ``resume`` again next step)."""

    ok: bool
    how: str = ""
    pending: bool = False


class VehiclePort(Protocol):
    """What the assistance loop asks of the automated vehicle."""

    def stopped_behind_obstacle(self) -> bool: ...
    def obstacles_gone(self) -> bool: ...  # every obstacle has left the network
    def find_candidates(self, request: Request) -> Any: ...  # a CandidateSet; NoCandidates
    def is_valid(self, candidate: Any) -> bool: ...
    def start(self, candidate: Any) -> None: ...
    def drive(self) -> Drive: ...  # one step of the manoeuvre
    def situation(self) -> Situation: ...
    def stand(self) -> None: ...  # one step standing where it is (keeps an off-lane pose)
    def go_on(self) -> bool: ...  # continue the interrupted path; False when there is none
    def reverse_out(self) -> bool: ...  # drive the path back to its start; False: cannot
    def hold_traffic(self) -> tuple[tuple[str, ...], tuple[str, ...]]: ...  # (held, released)
    def release_traffic(self) -> tuple[str, ...]: ...  # the drivers released
    def minimal_risk(self) -> None: ...
    def resume(self) -> Handback: ...
    def reroute(self) -> bool: ...  # within the nominal ODD; True when a new route was found


class OperatorPort(Protocol):
    """What the assistance loop asks of the remote operator."""

    def request(self, candidate_set: Any, now: float) -> Any: ...
    def poll(self, pending: Any, now: float) -> Any: ...  # a Decision or None
    def withdraw(self, pending: Any, now: float) -> None: ...  # no longer needed
    def reset_case(self) -> None: ...


@dataclass(frozen=True)
class Event:
    """One line of the run's ``events.csv``."""

    time: float
    kind: str
    details: str = ""


HANDBACK_TRIES = 5
"""Steps a pending hand-back may take before it counts as failed."""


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
    requests: list[Request] = field(default_factory=list)  # every request sent, in order
    _since: float = 0.0
    _pending: Any = None
    _candidates: Any = None
    _rejections: int = 0
    _hold_since: float | None = None
    _stuck_since: float | None = None
    _rerouted: bool = False
    _attempt: int = 0  # index into RETRY_LADDER of the next request
    _recovering: bool = False  # the request re-plans out of a deadlock
    _reversing: bool = False  # driving back along the path
    _priority: bool = False  # oncoming drivers are held
    _handback_tries: int = 0  # steps of a pending hand-back (0: none)
    _stranded: bool = False  # the last hand-back failed
    link: Any = None  # the vehicle–control-centre link (``up(t)``); None: never down
    _outage: bool = False  # a manoeuvre stopped because the link went down

    def _log(self, now: float, kind: str, details: str = "") -> None:
        self.events.append(Event(round(now, 3), kind, details))
        log.info("t=%.1f %s %s", now, kind, details)

    def _enter(self, phase: Phase, now: float) -> None:
        self.phase, self._since = phase, now

    def step(self, now: float) -> Phase:
        """Advance the state machine by one simulation step; returns the phase after it."""
        if self.link is not None and self._link_down(now):
            return self.phase
        handler = getattr(self, f"_on_{self.phase.value}")
        handler(now)
        return self.phase

    def _link_down(self, now: float) -> bool:
        """No link to the control centre: a manoeuvre under way stops (``mrm``, reason "link
        outage") and the vehicle stands where it is until the link is back (``link_restored``),
        then goes on as from any minimal-risk manoeuvre (continuing along the path when it is
        free, else a new request after ``retry_after``). Requests wait in the link (the
        centre's side). True while the outage holds the loop."""
        up = self.link.up(now)
        if not up and self.phase == Phase.EXECUTING:
            self._mrm(now, "link outage")
            self._outage = True
            return True
        if self._outage:
            if not up:
                self._keep(now)
                return True
            self._outage = False
            self._log(now, "link_restored")
        return False

    # --- requests --------------------------------------------------------------------------

    @property
    def request(self) -> Request:
        """The request the next FindPathCandidates call sends."""
        return RETRY_LADDER[self._attempt % len(RETRY_LADDER)]

    def _ask(self, now: float, why: str = "") -> None:
        """``assistance_requested``; a retry (``why``) takes the next request and says what
        changed."""
        if why:
            before = self.request
            self._attempt += 1
            why = f"{why}; changed: {self.request.changes(before)}"
        self._log(now, "assistance_requested", why)
        self._enter(Phase.REQUESTED, now)

    # --- phases ----------------------------------------------------------------------------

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
            self._ask(now)

    def _on_requested(self, now: float) -> None:
        self._keep(now)
        request = self.request
        self.requests.append(request)
        try:
            self._candidates = self.vehicle.find_candidates(request)
        except NoCandidates as exc:
            self._no_candidates(now, exc)
            return
        self.rounds.append(self._candidates)
        n = len(self._candidates.candidates)
        self._log(now, "candidates_ready", f"round {len(self.rounds)}: {n} candidate(s)")
        self._pending = self.operator.request(self._candidates, now)
        self._enter(Phase.WAITING, now)

    def _no_candidates(self, now: float, exc: Exception) -> None:
        if self._recovering and self.vehicle.reverse_out():
            self._recovering, self._reversing = False, True
            self._log(now, "reversing", f"back along the path to where it started ({exc})")
            self._stuck_since = None
            self._enter(Phase.EXECUTING, now)
            return
        self._mrm(now, f"zero candidates: {exc}")

    def _on_waiting(self, now: float) -> None:
        here = self._keep(now)
        if here is None and not self.vehicle.stopped_behind_obstacle():
            self.operator.withdraw(self._pending, now)  # the way cleared while it waited
            self._log(now, "cleared", "the obstacle left while the request waited")
            self._end_case(now)
            self._enter(Phase.NOMINAL, now)
            return
        decision = self.operator.poll(self._pending, now)
        if decision is None:
            return
        person = getattr(decision, "operator", "")  # a seat's answer says who and why
        replan = getattr(decision, "replan", False)  # (operators of tests may lack both)
        if decision.choice is not None:
            details = f"candidate {decision.choice + 1}: {decision.reason}"
        else:
            details = ("replan" if replan else "reject") + (
                f": {decision.reason}" if person else ""
            )
        self._log(now, "operator_decision", details)
        if decision.choice is None and replan:
            self._ask(now, "re-plan asked by the operator")
            return
        if decision.choice is None:
            self._rejections += 1
            if self._rejections >= self.config.max_rejections:
                self._mrm(now, f"{self._rejections} rejections")
            else:
                self._ask(now, "retry after a rejection")
            return
        chosen = self._candidates.candidates[decision.choice]
        if not self.vehicle.is_valid(chosen):
            self._log(now, "invalid", "assistance not valid against the current state: retry")
            self._ask(now, "retry after an invalid choice")
            return
        self.vehicle.start(chosen)
        self.executed.append(chosen)
        self._log(now, "executing", f"candidate {decision.choice + 1}")
        self._hold_since = self._stuck_since = None
        self._recovering = self._reversing = False
        self._enter(Phase.EXECUTING, now)

    def _on_executing(self, now: float) -> None:
        status = self.vehicle.drive()
        if status == Drive.DONE:
            self._finish(now)
            return
        if status == Drive.VOID:
            self._log(now, "cleared", "the obstacle left before the manoeuvre began")
            self._end_case(now)
            self._enter(Phase.NOMINAL, now)
            return
        here = self.vehicle.situation()
        self._priority_step(now, here)
        waiting = not here.moved or (here.gap_wait and not here.exposed)  # for a gap
        if status == Drive.HOLD and waiting:
            self._hold_since = now if self._hold_since is None else self._hold_since
            if now - self._hold_since >= self.config.hold_timeout:
                self._mrm(now, "gap check failed too long")
            return
        self._hold_since = None
        stuck = here.standing and (here.exposed or status == Drive.HOLD) and bool(here.in_the_way)
        if not (here.moved and stuck):
            self._stuck_since = None
            return
        self._stuck_since = now if self._stuck_since is None else self._stuck_since
        if now - self._stuck_since >= self.config.deadlock_after:
            self._deadlock(now, here)

    def _deadlock(self, now: float, here: Situation) -> None:
        where = "off its nominal lanes" if here.exposed else "held by a gap check"
        self._log(
            now,
            "deadlock",
            f"standing {now - self._stuck_since:.1f} s {where}; in the way: "
            + ", ".join(here.in_the_way),
        )
        self._stuck_since = None
        if self._reversing:  # stuck on the way back too: stand where it is (and go on back
            self._mrm(now, "deadlock while reversing out")  # when the way is free)
            return
        self._recovering = True
        self._ask(now, "re-plan from the pose now after a deadlock")

    def _finish(self, now: float) -> None:
        """The path (or the way back) is done: hand the ego back to SUMO."""
        if self._reversing:
            self._reversing = False
            self._hand_back(now, quiet=True)
            self._mrm(now, "reversed out to where the path started")
            return
        self.completed.append(self.executed[-1])
        self._release(now)
        self._handback_tries = 0
        self._enter(Phase.RESUMED, now)
        self._try_hand_back(now)

    def _on_resumed(self, now: float) -> None:
        """A pending hand-back goes on; else assistance is over (a new case may start)."""
        if self._handback_tries:
            self._try_hand_back(now)
        else:
            self._enter(Phase.NOMINAL, now)

    def _try_hand_back(self, now: float) -> None:
        self._handback_tries += 1
        done = self._hand_back(now, last_try=self._handback_tries >= HANDBACK_TRIES)
        if done is None:
            return
        self._handback_tries = 0
        if done:
            self._end_case(now)
        else:
            self._stranded = True
            self._mrm(now, "hand-back failed: it stands where it is")

    def _hand_back(self, now: float, quiet: bool = False, last_try: bool = True) -> bool | None:
        """Resume; True when handed back, False when it failed, None while pending."""
        result = self.vehicle.resume()
        if result.pending and not last_try:
            return None
        if result.ok and not result.pending:
            if not quiet:
                self._log(now, "resumed", result.how)
            return True
        self._log(now, "handback_failed", result.how or "no continuation of the route")
        return False

    def _on_mrm(self, now: float) -> None:
        here = self._keep(now)
        # standing where SUMO left it: free once nothing ahead blocks it (other obstacles in
        # the network do not hold it); off its lanes: once its obstacles have left
        gone = (not self.vehicle.stopped_behind_obstacle() if here is None
                else self.vehicle.obstacles_gone())  # fmt: skip
        if gone and not self._stranded and (here is None or here.on_route):
            self._release(now)
            if self._hand_back(now, quiet=True):
                self._log(now, "cleared", "the obstacle left during the minimal-risk manoeuvre")
                self._end_case(now)
                self._enter(Phase.NOMINAL, now)
            else:
                self._stranded = True
        elif here is not None and here.path_free and self.vehicle.go_on():
            self._log(now, "continuing", "the way along the path is free again")
            self._stuck_since = self._hold_since = None
            self._enter(Phase.EXECUTING, now)
        elif now - self._since >= (0.0 if self._stranded and here else self.config.retry_after):
            self._rejections = 0  # (stranded under remote control: it plans its way on at once)
            why = "a failed hand-back" if self._stranded else "the minimal-risk manoeuvre"
            self._stranded = False
            self._ask(now, f"retry after {why}")

    def _keep(self, now: float) -> Situation | None:
        """While the ego stands under remote control: keep it there (and the drivers around
        held); returns its situation then (None when SUMO drives it)."""
        here = self.vehicle.situation()
        if not here.moved:
            self._release(now)
            return None
        self.vehicle.stand()
        self._priority_step(now, here)
        return here

    def _priority_step(self, now: float, here: Situation) -> None:
        """Hold the drivers who would get in the way while the ego is under remote control
        (oncoming ones, and those behind its way back); release them when it is handed back."""
        if here.moved and self.config.hold_traffic:
            held, released = self.vehicle.hold_traffic()
            if released:
                self._log(now, "priority_released", ", ".join(released))
            if held:
                self._priority = True
                self._log(now, "priority", "drivers held: " + ", ".join(held))
        elif self._priority:
            self._release(now)

    def _release(self, now: float) -> None:
        if self._priority:
            self._priority = False
            released = self.vehicle.release_traffic()
            if released:
                self._log(now, "priority_released", ", ".join(released))

    def _end_case(self, now: float) -> None:
        """Assistance is over: drivers released, operator and requests reset."""
        self._release(now)
        self.operator.reset_case()
        self._rejections = self._attempt = 0
        self._recovering = self._reversing = self._stranded = False

    def _mrm(self, now: float, reason: str) -> None:
        self.vehicle.minimal_risk()
        self._recovering = False
        self._log(now, "mrm", reason)
        self._enter(Phase.MRM, now)
