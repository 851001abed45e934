"""The typed events of an assistance loop (a leaf: the loop, the run's summary, the fleet, the
run folder's readers and the operator console share them without importing each other).

An :class:`Event` is a time [s, simulated], an :class:`EventKind` and structured fields (a
:class:`Reason`, a candidate ``rank``, a ``round_no``, a ``count``, the ``vehicles`` it names,
a ``duration`` [s] and a free-text ``note``). ``events.csv`` keeps one text column,
``details``: :attr:`Event.details` renders it from the fields, :func:`parse` reads it back
(``parse(e.time, e.kind, e.details) == e`` for every event the loop writes), and
:meth:`Event.to_message` / :func:`from_message` are the JSON form (``docs/runs.md``).

:func:`spans` is the one definition of the time spent in each part of Algorithm 1
(:data:`SPANS`: blocked, planning, operator, execution, MRM), from an event sequence.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, fields
from enum import StrEnum
from typing import Any

from dcpp_sumo.errors import InputError


class EventKind(StrEnum):
    """What happened (the ``kind`` column of ``events.csv``)."""

    OBSTACLE_PLACED = "obstacle_placed"
    OBSTACLE_REMOVED = "obstacle_removed"
    BLOCKED = "blocked"
    CLEARED = "cleared"
    ASSISTANCE_REQUESTED = "assistance_requested"
    CANDIDATES_READY = "candidates_ready"
    OPERATOR_DECISION = "operator_decision"
    INVALID = "invalid"
    EXECUTING = "executing"
    MRM = "mrm"
    DEADLOCK = "deadlock"
    REVERSING = "reversing"
    CONTINUING = "continuing"
    PRIORITY = "priority"
    PRIORITY_RELEASED = "priority_released"
    RESUMED = "resumed"
    HANDBACK_FAILED = "handback_failed"
    REROUTED = "rerouted"
    REROUTE_FAILED = "reroute_failed"
    LINK_RESTORED = "link_restored"
    ARRIVED = "arrived"
    CONTACT = "contact"


class Reason(StrEnum):
    """Why: a minimal-risk manoeuvre (``mrm``), a ``cleared`` way, a retried request
    (``assistance_requested``), where a ``deadlock`` held the vehicle. :data:`PHRASES` holds
    the words ``events.csv`` writes."""

    # mrm
    LINK_OUTAGE = "link_outage"
    ZERO_CANDIDATES = "zero_candidates"
    REJECTIONS = "rejections"
    GAP_TIMEOUT = "gap_timeout"
    DEADLOCK_REVERSING = "deadlock_reversing"
    REVERSED_OUT = "reversed_out"
    HANDBACK_FAILED = "handback_failed"
    # cleared
    LEFT_WHILE_WAITING = "left_while_waiting"
    LEFT_BEFORE_MANOEUVRE = "left_before_manoeuvre"
    LEFT_DURING_MRM = "left_during_mrm"
    # assistance_requested (a retry)
    AFTER_REJECTION = "after_rejection"
    AFTER_INVALID = "after_invalid"
    AFTER_DEADLOCK = "after_deadlock"
    AFTER_MRM = "after_mrm"
    AFTER_HANDBACK_FAILED = "after_handback_failed"
    AFTER_REPLAN = "after_replan"
    # operator_decision (neither a choice nor a rejection)
    REPLAN = "replan"
    # deadlock
    OFF_LANES = "off_lanes"
    GAP_CHECK = "gap_check"


K, R = EventKind, Reason
PHRASES: Mapping[Reason, str] = {
    R.LINK_OUTAGE: "link outage",
    R.ZERO_CANDIDATES: "zero candidates",
    R.REJECTIONS: "rejections",
    R.GAP_TIMEOUT: "gap check failed too long",
    R.DEADLOCK_REVERSING: "deadlock while reversing out",
    R.REVERSED_OUT: "reversed out to where the path started",
    R.HANDBACK_FAILED: "hand-back failed: it stands where it is",
    R.LEFT_WHILE_WAITING: "the obstacle left while the request waited",
    R.LEFT_BEFORE_MANOEUVRE: "the obstacle left before the manoeuvre began",
    R.LEFT_DURING_MRM: "the obstacle left during the minimal-risk manoeuvre",
    R.AFTER_REJECTION: "retry after a rejection",
    R.AFTER_INVALID: "retry after an invalid choice",
    R.AFTER_DEADLOCK: "re-plan from the pose now after a deadlock",
    R.AFTER_MRM: "retry after the minimal-risk manoeuvre",
    R.AFTER_HANDBACK_FAILED: "retry after a failed hand-back",
    R.AFTER_REPLAN: "re-plan asked by the operator",
    R.REPLAN: "replan",
    R.OFF_LANES: "off its nominal lanes",
    R.GAP_CHECK: "held by a gap check",
}
REASONS: Mapping[EventKind, frozenset[Reason]] = {
    K.MRM: frozenset({R.LINK_OUTAGE, R.ZERO_CANDIDATES, R.REJECTIONS, R.GAP_TIMEOUT,
                      R.DEADLOCK_REVERSING, R.REVERSED_OUT, R.HANDBACK_FAILED}),
    K.CLEARED: frozenset({R.LEFT_WHILE_WAITING, R.LEFT_BEFORE_MANOEUVRE, R.LEFT_DURING_MRM}),
    K.ASSISTANCE_REQUESTED: frozenset({R.AFTER_REJECTION, R.AFTER_INVALID, R.AFTER_DEADLOCK,
                                       R.AFTER_MRM, R.AFTER_HANDBACK_FAILED, R.AFTER_REPLAN}),
    K.OPERATOR_DECISION: frozenset({R.REPLAN}),
    K.DEADLOCK: frozenset({R.OFF_LANES, R.GAP_CHECK}),
}  # fmt: skip
"""The reasons each kind may carry (a ``cleared`` or ``assistance_requested`` without one: the
way cleared by itself while blocked; the first request of a case)."""
FIXED: Mapping[EventKind, str] = {
    K.INVALID: "assistance not valid against the current state: retry",
    K.CONTINUING: "the way along the path is free again",
}
"""Kinds whose ``details`` are always the same words."""


@dataclass(frozen=True)
class Event:
    """One event of a vehicle's timeline: ``time`` [s] and ``kind`` (a string is taken as its
    :class:`EventKind`), and the fields its kind uses: ``reason`` (:data:`REASONS`), ``rank``
    (the chosen candidate, 1 = the recommended one; an ``operator_decision`` without one is a
    rejection), ``round_no`` and ``count`` (``candidates_ready``: the round and its candidates;
    ``mrm`` for rejections: how many), ``vehicles`` (the obstacle, the drivers held or
    released, the road users in a deadlock's way, the vehicle touched), ``duration`` [s] (how
    long a deadlock stood, 0.1 s) and ``note`` (free text: the operator's reason, the planner's
    error, how the vehicle was handed back, what changed in a retried request, where an
    obstacle was placed)."""

    time: float
    kind: EventKind
    reason: Reason | None = None
    rank: int | None = None
    round_no: int | None = None
    count: int | None = None
    vehicles: tuple[str, ...] = ()
    duration: float | None = None
    note: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.kind, EventKind):
            object.__setattr__(self, "kind", EventKind(self.kind))
        if self.reason is not None and not isinstance(self.reason, Reason):
            object.__setattr__(self, "reason", Reason(self.reason))
        if not isinstance(self.vehicles, tuple):
            object.__setattr__(self, "vehicles", tuple(self.vehicles))

    @property
    def details(self) -> str:
        """The ``details`` column of ``events.csv`` (:func:`parse` reads it back)."""
        return _RENDER.get(self.kind, _empty)(self)

    @property
    def rejected(self) -> bool:
        """An ``operator_decision`` that rejected every candidate (not a re-plan asked for)."""
        return self.kind == K.OPERATOR_DECISION and self.rank is None and self.reason is None

    @property
    def outage(self) -> bool:
        """A minimal-risk manoeuvre because the link to the control centre went down."""
        return self.kind == K.MRM and self.reason == R.LINK_OUTAGE

    def to_message(self) -> dict[str, Any]:
        """The JSON-ready form: ``time``, ``kind``, ``details`` and the fields that are set
        (``vehicles`` a list); :func:`from_message` reads it back."""
        out: dict[str, Any] = {"time": self.time, "kind": str(self.kind), "details": self.details}
        for f in fields(self)[2:]:
            value = getattr(self, f.name)
            if value is not None and value != () and value != "":
                out[f.name] = list(value) if f.name == "vehicles" else value
        if self.reason is not None:
            out["reason"] = str(self.reason)  # the plain string, not the enum member
        return out


MESSAGE_KEYS = frozenset(f.name for f in fields(Event)) | {"details"}


def from_message(message: Mapping[str, Any]) -> Event:
    """The :class:`Event` of :meth:`Event.to_message`'s dict (``details``, when given, must be
    what its fields render). Raises :class:`~dcpp_sumo.errors.InputError` naming the key."""
    unknown = set(message) - MESSAGE_KEYS
    if unknown:
        raise InputError(f"event message: unknown key(s) {', '.join(sorted(unknown))}")
    try:
        time = float(message["time"])
        args = {k: v for k, v in message.items() if k not in ("time", "details")}
        if "vehicles" in args:
            args["vehicles"] = tuple(str(v) for v in args["vehicles"])
        event = Event(time, **args)
    except KeyError as exc:
        raise InputError(f"event message: missing key {exc}") from exc
    except (TypeError, ValueError) as exc:
        raise InputError(f"event message: {exc}") from exc
    _check(event)
    if "details" in message and message["details"] != event.details:
        raise InputError(f"event message: details {message['details']!r} do not match the "
                         f"fields ({event.details!r})")  # fmt: skip
    return event


def _check(event: Event) -> None:
    if not math.isfinite(event.time):
        raise InputError(f"event time {event.time!r} is not a finite number")
    allowed = REASONS.get(event.kind, frozenset())
    if event.reason is not None and event.reason not in allowed:
        raise InputError(f"{event.kind} cannot have the reason {event.reason}")


# --- details: rendering and parsing -------------------------------------------------------------


def _empty(e: Event) -> str:
    return ""


def _phrase(e: Event) -> str:
    return PHRASES[e.reason] if e.reason is not None else ""


def _mrm(e: Event) -> str:
    if e.reason == R.ZERO_CANDIDATES:
        return f"zero candidates: {e.note}"
    if e.reason == R.REJECTIONS:
        return f"{e.count} rejections"
    return _phrase(e)


def _requested(e: Event) -> str:
    return f"{PHRASES[e.reason]}; changed: {e.note}" if e.reason is not None else ""


def _decision(e: Event) -> str:
    if e.rank is not None:
        return f"candidate {e.rank}: {e.note}"
    word = "replan" if e.reason == R.REPLAN else "reject"
    return f"{word}: {e.note}" if e.note else word  # a person's answer names the person


def _deadlock(e: Event) -> str:
    return (f"standing {e.duration:.1f} s {PHRASES[e.reason]}; in the way: "
            + ", ".join(e.vehicles))  # fmt: skip


_RENDER: dict[EventKind, Callable[[Event], str]] = {
    K.OBSTACLE_PLACED: lambda e: f"{e.vehicles[0]} {e.note}",
    K.OBSTACLE_REMOVED: lambda e: e.vehicles[0],
    K.CONTACT: lambda e: e.vehicles[0],
    K.CLEARED: _phrase,
    K.ASSISTANCE_REQUESTED: _requested,
    K.CANDIDATES_READY: lambda e: f"round {e.round_no}: {e.count} candidate(s)",
    K.OPERATOR_DECISION: _decision,
    K.EXECUTING: lambda e: f"candidate {e.rank}",
    K.MRM: _mrm,
    K.DEADLOCK: _deadlock,
    K.REVERSING: lambda e: f"back along the path to where it started ({e.note})",
    K.PRIORITY: lambda e: "drivers held: " + ", ".join(e.vehicles),
    K.PRIORITY_RELEASED: lambda e: ", ".join(e.vehicles),
    K.RESUMED: lambda e: e.note,
    K.HANDBACK_FAILED: lambda e: e.note,
    **{kind: (lambda e, text=text: text) for kind, text in FIXED.items()},
}


def _ids(text: str) -> tuple[str, ...]:
    return tuple(text.split(", ")) if text else ()


def _no_fields(match: re.Match) -> dict[str, Any]:
    return {}


_BY_PHRASE = {phrase: reason for reason, phrase in PHRASES.items()}
_PATTERNS: dict[EventKind, tuple[str, Callable[[re.Match], dict[str, Any]]]] = {
    K.OBSTACLE_PLACED: (r"(?P<v>.+) (?P<n>on \S+ at \S+ m)",
                        lambda m: {"vehicles": (m["v"],), "note": m["n"]}),
    K.OBSTACLE_REMOVED: (r"(?P<v>.+)", lambda m: {"vehicles": (m["v"],)}),
    K.CONTACT: (r"(?P<v>.+)", lambda m: {"vehicles": (m["v"],)}),
    K.ASSISTANCE_REQUESTED: (r"|(?P<r>.+?); changed: (?P<n>.*)", lambda m: (
        {"reason": _BY_PHRASE[m["r"]], "note": m["n"]} if m["r"] else {})),
    K.CANDIDATES_READY: (r"round (?P<i>\d+): (?P<c>\d+) candidate\(s\)",
                         lambda m: {"round_no": int(m["i"]), "count": int(m["c"])}),
    K.OPERATOR_DECISION: (
        r"candidate (?P<i>\d+): (?P<n>.*)|(?P<w>reject|replan)(?:: (?P<m>.+))?",
        lambda m: {"rank": int(m["i"]), "note": m["n"]} if m["i"] else {
            **({"reason": R.REPLAN} if m["w"] == "replan" else {}),
            **({"note": m["m"]} if m["m"] else {})}),
    K.EXECUTING: (r"candidate (?P<i>\d+)", lambda m: {"rank": int(m["i"])}),
    K.MRM: (r"zero candidates: (?P<n>.*)|(?P<c>\d+) rejections|(?P<r>.+)", lambda m: (
        {"reason": R.ZERO_CANDIDATES, "note": m["n"]} if m["n"] is not None
        else {"reason": R.REJECTIONS, "count": int(m["c"])} if m["c"]
        else {"reason": _BY_PHRASE[m["r"]]})),
    K.DEADLOCK: (r"standing (?P<d>\d+\.\d) s (?P<r>.+?); in the way: (?P<v>.*)",
                 lambda m: {"duration": float(m["d"]), "reason": _BY_PHRASE[m["r"]],
                            "vehicles": _ids(m["v"])}),
    K.REVERSING: (r"back along the path to where it started \((?P<n>.*)\)",
                  lambda m: {"note": m["n"]}),
    K.PRIORITY: (r"drivers held: (?P<v>.*)", lambda m: {"vehicles": _ids(m["v"])}),
    K.PRIORITY_RELEASED: (r"(?P<v>.*)", lambda m: {"vehicles": _ids(m["v"])}),
    K.RESUMED: (r"(?P<n>.*)", lambda m: {"note": m["n"]}),
    K.HANDBACK_FAILED: (r"(?P<n>.*)", lambda m: {"note": m["n"]}),
    K.CLEARED: (r"(?P<r>.*)", lambda m: {"reason": _BY_PHRASE[m["r"]]} if m["r"] else {}),
    **{kind: (re.escape(text), _no_fields) for kind, text in FIXED.items()},
}  # fmt: skip
"""kind → (the regular expression its ``details`` match, the fields of a match)."""


def parse(time: float, kind: str, details: str = "") -> Event:
    """The :class:`Event` of one row of ``events.csv`` (its ``details`` are what the event
    renders). Raises :class:`~dcpp_sumo.errors.InputError` for an unknown kind or details not
    of its kind's form (the reader adds the file and row)."""
    try:
        kind = EventKind(kind)
    except ValueError:
        raise InputError(f"unknown event kind {kind!r}") from None
    pattern, build = _PATTERNS.get(kind, ("", _no_fields))
    match = re.fullmatch(pattern, details, re.DOTALL)
    try:
        event = Event(float(time), kind, **build(match)) if match is not None else None
        same = event is not None and event.details == details
    except (KeyError, IndexError, TypeError, ValueError):  # a phrase that is no Reason's, ...
        same = False
    if not same:
        raise InputError(f"{kind}: unexpected details {details!r}")
    _check(event)
    return event


# --- spans ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Span:
    """A part of Algorithm 1 in the timeline: it opens at one of ``starts`` and closes at the
    first of ``ends`` after it."""

    starts: frozenset[EventKind]
    ends: frozenset[EventKind]


def _kinds(*kinds: EventKind) -> frozenset[EventKind]:
    return frozenset(kinds)


EXECUTION_ENDS = _kinds(K.RESUMED, K.HANDBACK_FAILED, K.MRM, K.CLEARED, K.DEADLOCK, K.ARRIVED)
"""The kinds that end an execution: handed back (``resumed``) or not (``handback_failed``), a
minimal-risk manoeuvre (a gap check held too long, the link went down, reversed out), the way
cleared before the manoeuvre began (``cleared``: ``Drive.VOID``), a ``deadlock`` (it stands,
re-planning), or the vehicle left the network."""
SPANS: Mapping[str, Span] = {
    "blocked": Span(_kinds(K.BLOCKED), _kinds(K.RESUMED, K.CLEARED, K.ARRIVED)),
    "planning": Span(_kinds(K.ASSISTANCE_REQUESTED),
                     _kinds(K.CANDIDATES_READY, K.MRM, K.REVERSING, K.ARRIVED)),
    "operator": Span(_kinds(K.CANDIDATES_READY),
                     _kinds(K.OPERATOR_DECISION, K.CLEARED, K.ARRIVED)),
    "execution": Span(_kinds(K.EXECUTING, K.CONTINUING, K.REVERSING), EXECUTION_ENDS),
    "mrm": Span(_kinds(K.MRM), _kinds(K.CONTINUING, K.ASSISTANCE_REQUESTED, K.CLEARED,
                                      K.ARRIVED)),
}  # fmt: skip
"""The spans [s] of a vehicle's timeline: ``blocked`` (from ``blocked`` until the case ends:
handed back, cleared or arrived; standing or in assistance), ``planning`` (a request until its
candidates, or its failure), ``operator`` (candidates sent until the decision, or the
request's withdrawal), ``execution`` (driving a path, or back along it), ``mrm`` (a
minimal-risk manoeuvre until it goes on, asks again or is over)."""


@dataclass(frozen=True)
class Spans:
    """The time [s] of each of :data:`SPANS` over a timeline."""

    blocked: float = 0.0
    planning: float = 0.0
    operator: float = 0.0
    execution: float = 0.0
    mrm: float = 0.0


def spans(events: Iterable[Event], end: float) -> Spans:
    """The total time [s] of each span of :data:`SPANS` in ``events`` (in time order): each
    opens at a start (when not open) and closes at the next of its ends, or at ``end`` [s]."""
    total = dict.fromkeys(SPANS, 0.0)
    opened: dict[str, float] = {}
    for e in events:
        for name, span in SPANS.items():
            if name in opened and e.kind in span.ends:
                total[name] += e.time - opened.pop(name)
            elif name not in opened and e.kind in span.starts:
                opened[name] = e.time
    for name, since in opened.items():
        total[name] += end - since
    return Spans(**total)
