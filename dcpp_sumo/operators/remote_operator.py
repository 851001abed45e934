"""The simulated remote operator of the paper's Algorithm 1.

The vehicle sends its candidates (a :class:`~dcpp_sumo.dcpp.candidates.CandidateSet`); the operator
answers, after a response time, with a :class:`Decision`: the index of the candidate to drive,
or a rejection. Simulation time passes while the operator thinks: :meth:`RemoteOperator.request`
returns a :class:`PendingRequest` at once and the co-simulation loop calls
:meth:`RemoteOperator.poll` with the current simulation time until the answer is there. There
is no wall-clock waiting.

Timing [s, simulation time]: a request sent at ``t`` reaches the operator after the one-way
network ``latency``; the operator answers after a ``response_time`` drawn from a distribution;
the answer travels back in ``latency`` again. It is available at
``t + latency + response_time + latency``.

A policy chooses (registry :data:`POLICIES`) and a distribution draws the response time
(registry :data:`DISTRIBUTIONS`). Both draw from one :class:`numpy.random.Generator` per
operator, created from the seed given, in a fixed order (the response time, then the policy),
and the decision is made when the request is sent, so the same seed and the same sequence of
requests give the same decisions and times, however often the operator is polled.
Configuration, validation and units are documented in ``docs/operator.md``.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from dcpp_sumo import validate
from dcpp_sumo.errors import InputError
from dcpp_sumo.fileio import read_input_text

if TYPE_CHECKING:
    from dcpp_sumo.dcpp.candidates import Candidate, CandidateSet

PREFIX = "operator"
"""Key prefix of the operator table in error messages (``operator.<key>: <reason>``)."""
TIME_TOLERANCE = 1e-9
"""A decision due at ``t`` is available when polled at ``t - TIME_TOLERANCE`` or later [s]."""
EMPIRICAL_HEADER = "response_time_s"
"""The optional header of an empirical response-time CSV file."""
MAX_EMPIRICAL_BYTES = 8 * 1024 * 1024
"""Largest empirical response-time file read [bytes] (about a million values)."""
REQUEST_NUMBER = "request_number"
"""Key the operator adds to a policy's params: 1 for the first request of a case, 2, ..."""
HUMAN = "human"
"""The policy of people: their decisions come from a control-centre seat
(:meth:`~dcpp_sumo.operators.control_centre.ControlCentre.answer`), not from a policy."""


@dataclass(frozen=True)
class Decision:
    """The operator's answer to one request.

    Attributes
    ----------
    choice
        Index into the candidate set's ``candidates``; None rejects them all.
    reason
        Why, in words (for the event timeline).
    decided_at
        When the answer is available to the vehicle [s, simulation time].
    latency
        ``decided_at`` minus the time of the request [s]: both network legs and the
        response time.
    replan
        With ``choice`` None: the operator asked the vehicle to plan again (not a rejection).
    operator
        Who decided when it was a person (``human:NAME``), else empty.
    """

    choice: int | None
    reason: str
    decided_at: float
    latency: float
    replan: bool = False
    operator: str = ""


@dataclass(frozen=True)
class PendingRequest:
    """A request in flight; read its answer through :meth:`RemoteOperator.poll`.

    ``requested_at`` and ``due`` are simulation times [s]; ``response_time`` is the operator's
    thinking time [s] and ``latency`` the one-way network latency [s];
    ``request_number`` counts the requests of the assistance case (1 for the first).
    """

    candidate_set: CandidateSet = field(repr=False)
    requested_at: float
    response_time: float
    latency: float
    request_number: int
    _decision: tuple[int | None, str] = field(repr=False)

    @property
    def due(self) -> float:
        """When the answer reaches the vehicle [s, simulation time]."""
        return self.requested_at + self.latency + self.response_time + self.latency


Policy = Callable[["CandidateSet", np.random.Generator, Mapping[str, Any]], tuple[int | None, str]]
"""``(candidate_set, rng, params) -> (choice, reason)``; ``choice`` None rejects."""


def _index(candidate_set: CandidateSet, candidate: Candidate) -> int:
    return next(i for i, c in enumerate(candidate_set.candidates) if c is candidate)


def _recommended(
    candidate_set: CandidateSet, rng: np.random.Generator, params: Mapping[str, Any]
) -> tuple[int | None, str]:
    """Take the recommended (cheapest) candidate."""
    i = _index(candidate_set, candidate_set.recommended)
    return i, f"recommended candidate (rank {candidate_set.candidates[i].rank})"


def _worst_rank(candidate: Candidate, order: tuple[str, ...]) -> int:
    """Position in ``order`` of the candidate's worst parameter; -1 when nominal."""
    ranks = [
        order.index(m.parameter) if m.parameter in order else len(order)
        for m in candidate.odd_modifications
    ]
    return max(ranks, default=-1)


def _preference_order(
    candidate_set: CandidateSet, rng: np.random.Generator, params: Mapping[str, Any]
) -> tuple[int | None, str]:
    """The candidate whose worst-ranked parameter is best in the operator's own order.

    ``params["preference_order"]`` lists O+ parameters, most acceptable first; parameters not
    in it rank last; a nominal candidate beats any other; ties go to the lower cost, then to
    the lower index.
    """
    order = tuple(params["preference_order"])
    keys = [(_worst_rank(c, order), c.cost, i) for i, c in enumerate(candidate_set.candidates)]
    worst, _, i = min(keys)
    if worst < 0:
        return i, "preference_order: nominal candidate"
    name = order[worst] if worst < len(order) else "a parameter not in the list"
    return i, f"preference_order: worst parameter {name} (rank {worst + 1} of {len(order)})"


def _random(
    candidate_set: CandidateSet, rng: np.random.Generator, params: Mapping[str, Any]
) -> tuple[int | None, str]:
    """A candidate drawn uniformly."""
    n = len(candidate_set.candidates)
    i = int(rng.integers(n))
    return i, f"random: candidate {i + 1} of {n}"


def _reject_first(
    candidate_set: CandidateSet, rng: np.random.Generator, params: Mapping[str, Any]
) -> tuple[int | None, str]:
    """Reject the first request of an assistance case, then take the recommended candidate."""
    if params[REQUEST_NUMBER] <= 1:
        return None, "reject_first: first request of the case rejected"
    i, reason = _recommended(candidate_set, rng, params)
    return i, f"reject_first: {reason}"


def _reject_all(
    candidate_set: CandidateSet, rng: np.random.Generator, params: Mapping[str, Any]
) -> tuple[int | None, str]:
    """Always reject (the vehicle ends in a minimal risk manoeuvre)."""
    return None, "reject_all: every request rejected"


POLICIES: dict[str, Policy] = {
    "recommended": _recommended,
    "preference_order": _preference_order,
    "random": _random,
    "reject_first": _reject_first,
    "reject_all": _reject_all,
}
"""Policy name → policy."""
POLICY_PARAMS: dict[str, tuple[str, ...]] = {"preference_order": ("preference_order",)}
"""Policy name → the config keys it requires (passed to it in ``params``)."""


class ResponseTime(Protocol):
    """A response-time distribution [s]."""

    def sample(self, rng: np.random.Generator) -> float:
        """One response time [s] drawn from ``rng``."""
        ...


@dataclass(frozen=True)
class Fixed:
    """Always ``value`` [s]; draws nothing from the generator."""

    value: float

    def sample(self, rng: np.random.Generator) -> float:
        """``value`` [s]."""
        return self.value


@dataclass(frozen=True)
class LogNormal:
    """``median * exp(sigma * N(0, 1))`` [s]: ``median`` [s], ``sigma`` dimensionless."""

    median: float
    sigma: float

    def sample(self, rng: np.random.Generator) -> float:
        """One draw [s] (one standard normal from ``rng``)."""
        return self.median * math.exp(self.sigma * rng.standard_normal())


@dataclass(frozen=True)
class Empirical:
    """Observed response times [s], drawn uniformly with replacement."""

    values: tuple[float, ...]
    source: Path | None = None

    def sample(self, rng: np.random.Generator) -> float:
        """One of ``values`` [s] (one integer from ``rng``)."""
        return self.values[int(rng.integers(len(self.values)))]


class RemoteOperator:
    """A simulated remote operator: a policy, a response-time model, a generator, a count.

    Parameters
    ----------
    policy
        A name in :data:`POLICIES`.
    response_time
        The response-time distribution [s].
    seed
        Seed of the operator's own generator (non-negative).
    latency
        One-way network latency [s], added to the request and to the answer.
    params
        What the policy needs (``preference_order``); the operator adds ``request_number``.
    """

    def __init__(
        self,
        policy: str,
        response_time: ResponseTime,
        seed: int,
        latency: float = 0.0,
        params: Mapping[str, Any] | None = None,
    ) -> None:
        self.policy = policy
        self._policy = POLICIES[policy]
        self.response_time = response_time
        self.latency = float(latency)
        self.params = MappingProxyType(dict(params or {}))
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.request_count = 0
        """Requests sent in the current assistance case."""

    def __repr__(self) -> str:
        return (
            f"RemoteOperator(policy={self.policy!r}, response_time={self.response_time!r}, "
            f"latency={self.latency:g}, seed={self.seed}, request_count={self.request_count})"
        )

    def request(self, candidate_set: CandidateSet, now: float) -> PendingRequest:
        """Send the candidates at simulation time ``now`` [s].

        The response time is drawn and the policy decides at once (in that order), so the
        answer does not depend on how often or when :meth:`poll` is called.
        """
        self.request_count += 1
        response_time = float(self.response_time.sample(self.rng))
        decision = self._decide(candidate_set)
        return PendingRequest(
            candidate_set, float(now), response_time, self.latency, self.request_count, decision
        )

    def _decide(self, candidate_set: CandidateSet) -> tuple[int | None, str]:
        n = len(candidate_set.candidates)
        if n == 0:
            return None, "no candidates to choose from"
        params = MappingProxyType({**self.params, REQUEST_NUMBER: self.request_count})
        choice, reason = self._policy(candidate_set, self.rng, params)
        if choice is not None and not 0 <= choice < n:
            raise ValueError(f"policy {self.policy!r} chose {choice}, not in 0..{n - 1}")
        return choice, reason

    def poll(self, pending: PendingRequest, now: float) -> Decision | None:
        """The decision once simulation time ``now`` [s] has reached ``pending.due``, else None.

        ``decided_at`` is the due time itself, not ``now``: the answer does not depend on the
        simulation step length.
        """
        due = pending.due
        if now < due - TIME_TOLERANCE:
            return None
        choice, reason = pending._decision
        return Decision(choice, reason, due, due - pending.requested_at)

    def withdraw(self, pending: PendingRequest, now: float) -> None:
        """The vehicle no longer needs ``pending`` (its way cleared): an operator of its own
        has nothing else to do, so nothing changes."""

    def reset_case(self) -> None:
        """End the assistance case: the next request is the first of a new case."""
        self.request_count = 0


# --- configuration ---------------------------------------------------------------------------

_KEYS = ("policy", "response_time", "latency", "preference_order")


def _fail(key: str, reason: str) -> InputError:
    return validate.fail(None, f"{PREFIX}.{key}", reason)


def _check_keys(table: Mapping[str, Any], valid: tuple[str, ...], where: str = "") -> None:
    validate.check_keys(table, valid, None, f"{PREFIX}.{where}" if where else PREFIX)


def _number(table: Mapping[str, Any], key: str, where: str, *, positive: bool = False) -> float:
    """``table[key]`` as a number >= 0 (> 0 with ``positive``); ``where`` is the table's full
    key path (``operator.response_time``)."""
    full = f"{where}.{key}" if where else key
    if key not in table:
        raise validate.fail(None, full, "missing")
    return validate.number(table[key], None, full, positive=positive)


def _fixed(table: Mapping[str, Any], base_dir: Path, where: str) -> Fixed:
    return Fixed(_number(table, "value", where))


def _lognormal(table: Mapping[str, Any], base_dir: Path, where: str) -> LogNormal:
    return LogNormal(_number(table, "median", where, positive=True), _number(table, "sigma", where))


def _empirical(table: Mapping[str, Any], base_dir: Path, where: str) -> Empirical:
    key = f"{where}.file"
    if "file" not in table:
        raise validate.fail(None, key, "missing (a CSV file with one column of seconds)")
    if not isinstance(table["file"], str | Path) or not str(table["file"]):
        raise validate.fail(None, key, f"expected a file path, got {table['file']!r}")
    path = Path(base_dir) / Path(table["file"]).expanduser()
    try:
        text = read_input_text(path, MAX_EMPIRICAL_BYTES)
    except InputError as exc:
        raise validate.fail(None, key, str(exc)) from exc
    return Empirical(_read_seconds(text, path, key), path)


def _read_seconds(text: str, path: Path, key: str) -> tuple[float, ...]:
    """Values of a one-column CSV [s], with or without the ``response_time_s`` header; ``key``
    names the file's key in messages."""
    rows = [
        (n, row)
        for n, row in enumerate(csv.reader(text.splitlines()), 1)
        if any(c.strip() for c in row)
    ]
    first = rows[0][0] if rows else 0
    if rows and rows[0][1][0].strip() == EMPIRICAL_HEADER and len(rows[0][1]) == 1:
        rows = rows[1:]
    values = []
    for n, row in rows:
        if len(row) != 1:
            raise validate.fail(None, key, f"{path}: line {n}: expected one column, got {len(row)}")
        try:
            value = float(row[0])
        except ValueError as exc:
            hint = f" (the only header allowed is {EMPIRICAL_HEADER})" if n == first else ""
            raise validate.fail(None, key, f"{path}: line {n}: not a number{hint}") from exc
        if not math.isfinite(value) or value < 0:
            raise validate.fail(None, key, f"{path}: line {n}: expected seconds >= 0")
        values.append(value)
    if not values:
        raise validate.fail(None, key, f"{path}: no response times in the file")
    return tuple(values)


DISTRIBUTIONS: dict[str, Callable[[Mapping[str, Any], Path, str], ResponseTime]] = {
    "fixed": _fixed,
    "lognormal": _lognormal,
    "empirical": _empirical,
}
"""Distribution name (``dist``) → builder from its table, the base folder and its key path."""
DISTRIBUTION_KEYS: dict[str, tuple[str, ...]] = {
    "fixed": ("value",),
    "lognormal": ("median", "sigma"),
    "empirical": ("file",),
}
"""Distribution name → its parameter keys (besides ``dist``)."""


def distribution_from_config(table: Any, base_dir: Path, where: str) -> ResponseTime:
    """The distribution [s] of a ``{ dist = ..., ... }`` table at key path ``where``
    (``operator.response_time``, ``link.latency``, ...).

    Raises
    ------
    InputError
        ``"<where>[.<key>]: <reason>"`` (the caller prefixes the file).
    """
    if not isinstance(table, Mapping):
        raise validate.fail(None, where, f"expected a table with 'dist', got {table!r}")
    valid = ", ".join(DISTRIBUTIONS)
    if "dist" not in table:
        raise validate.fail(None, f"{where}.dist", f"missing (one of: {valid})")
    dist = validate.choice(table["dist"], DISTRIBUTIONS, None, f"{where}.dist", "distribution")
    validate.check_keys(table, ("dist", *DISTRIBUTION_KEYS[dist]), None, where)
    return DISTRIBUTIONS[dist](table, Path(base_dir), where)


def distribution_to_config(rt: ResponseTime) -> dict[str, Any]:
    """The ``{ dist = ..., ... }`` table of a distribution (the inverse of
    :func:`distribution_from_config`; an empirical file as its absolute path)."""
    if isinstance(rt, Fixed):
        return {"dist": "fixed", "value": rt.value}
    if isinstance(rt, LogNormal):
        return {"dist": "lognormal", "median": rt.median, "sigma": rt.sigma}
    if isinstance(rt, Empirical):
        return {"dist": "empirical", "file": str(rt.source)}
    raise TypeError(f"unknown distribution {rt!r}")


def response_time_from_config(table: Any, base_dir: Path) -> ResponseTime:
    """The response-time distribution of an ``operator.response_time`` table."""
    return distribution_from_config(table, base_dir, f"{PREFIX}.response_time")


def _policy(config: Mapping[str, Any], human: bool = False) -> str:
    valid = ", ".join(POLICIES)
    if "policy" not in config:
        raise _fail("policy", f"missing (one of: {valid})")
    policy = config["policy"]
    if policy == HUMAN and human:
        return policy
    if policy == HUMAN:
        reason = "people answer in a control centre's seat: use it in a scenario file"
        raise _fail("policy", f"{policy!r} has no simulated operator ({reason}; or use {valid})")
    if not isinstance(policy, str) or policy not in POLICIES:
        valid += f", {HUMAN}" if human else ""
        raise _fail("policy", f"unknown policy {policy!r} (valid: {valid})")
    return policy


def _preference_list(value: Any) -> tuple[str, ...]:
    key = "preference_order"
    if isinstance(value, str) or not isinstance(value, list | tuple):
        raise _fail(key, f"expected a list of O+ parameter names, got {value!r}")
    if not value:
        raise _fail(key, "empty (list the O+ parameters, most acceptable first)")
    bad = [v for v in value if not isinstance(v, str) or not v]
    if bad:
        raise _fail(key, f"expected parameter names, got {bad[0]!r}")
    repeated = sorted({v for v in value if value.count(v) > 1})
    if repeated:
        raise _fail(key, f"{repeated[0]!r} listed more than once")
    return tuple(value)


def _params(config: Mapping[str, Any], policy: str) -> dict[str, Any]:
    params = {}
    if "preference_order" in config:
        params["preference_order"] = _preference_list(config["preference_order"])
    for key in POLICY_PARAMS.get(policy, ()):
        if key not in params:
            raise _fail(key, f"missing (required by policy {policy!r})")
    return params


@dataclass(frozen=True)
class OperatorSettings:
    """A validated ``operator`` table: ``policy`` (``human`` when allowed), the
    ``response_time`` distribution [s], the one-way ``latency`` [s] and the policy's
    ``params``."""

    policy: str
    response_time: ResponseTime
    latency: float
    params: Mapping[str, Any]


def operator_settings(config: Mapping[str, Any], base_dir: Path,
                      human: bool = False) -> OperatorSettings:  # fmt: skip
    """Validate an ``operator`` table (``policy``, ``response_time``, ``latency``,
    ``preference_order``); ``human``: the policy may be ``human`` (a scenario's control centre
    gets a seat for it). Relative files are resolved against ``base_dir``. Raises
    ``InputError("operator.<key>: <reason>")``."""
    if not isinstance(config, Mapping):
        raise InputError(f"{PREFIX}: expected a table, got {config!r}")
    _check_keys(config, _KEYS)
    policy = _policy(config, human)
    params = _params(config, policy)
    if "response_time" not in config:
        raise _fail("response_time", f"missing (a table with dist = {', '.join(DISTRIBUTIONS)})")
    response_time = response_time_from_config(config["response_time"], base_dir)
    latency = _number(config, "latency", PREFIX) if "latency" in config else 0.0
    return OperatorSettings(policy, response_time, latency, MappingProxyType(params))


def operator_from_config(config: Mapping[str, Any], seed: int, base_dir: Path) -> RemoteOperator:
    """The operator of an ``operator`` table (:func:`operator_settings`; not ``human``).

    Raises
    ------
    InputError
        ``"operator.<key>: <reason>"`` (the caller prefixes the file); ``"seed: <reason>"``
        for a seed that is not a non-negative integer.
    """
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError(f"seed: expected a non-negative integer, got {seed!r}")
    s = operator_settings(config, base_dir)
    return RemoteOperator(s.policy, s.response_time, int(seed), s.latency, dict(s.params))
