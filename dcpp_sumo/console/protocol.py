"""The console's message protocol (``docs/console.md``): JSON text messages over one
WebSocket per page.

The page sends two kinds of message: ``{"type": "continue"}`` (the participant is ready for
the next scenario of a study, on its pause page), and an answer to a request it was
offered::

    {"type": "answer", "request": 3, "action": "approve", "rank": 2,
     "shown_ms": 1766400000123.4, "answered_ms": 1766400004567.8}

``action`` is ``approve`` (``rank``: the candidate's rank, 1 … n), ``reject`` or ``replan``
(``rank`` null or left out); ``shown_ms`` and ``answered_ms`` are the page's clock [ms] when
the candidates were on screen and when the person answered (only their difference is used:
the decision's wall-clock time). :func:`parse_client` validates one; anything else is a
:class:`ProtocolError` whose message the page shows.

The server sends (:data:`SERVER_TYPES`) ``hello`` and ``scene`` once per connection (the
static geometry) and ``vehicles`` (every road user numbered so far), then ``frame``
(positions, a few times a second), ``state`` (the requests
offered to the seat, the centre's queue, the automated vehicles' phases: whenever it changes),
``events`` (new lines of the loops' timelines), ``accepted`` / ``refused`` (the answer to an
answer), ``pause`` (a study between two scenarios) and ``end``.
"""

from __future__ import annotations

import json
import math
from typing import Any

from dcpp_sumo.errors import InputError

PROTOCOL = 1
"""The protocol's version (``hello.protocol``)."""
MAX_MESSAGE_BYTES = 4096
"""A message from the page is at most this long (the server refuses longer ones)."""
ACTIONS = ("approve", "reject", "replan")
ANSWER_KEYS = frozenset({"type", "request", "action", "rank", "shown_ms", "answered_ms"})
SERVER_TYPES = ("hello", "scene", "vehicles", "frame", "state", "events", "accepted", "refused",
                "pause", "end")  # fmt: skip
MAX_DECISION_MS = 24 * 3600 * 1000.0
"""A decision said to have taken longer than a day is refused (a broken clock)."""


class ProtocolError(InputError):
    """A message from the page that is not valid (its text says why; the page shows it)."""


def _number(msg: dict[str, Any], key: str) -> float:
    value = msg.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ProtocolError(f"{key}: expected a finite number, got {value!r}")
    return float(value)


def parse_client(text: str | bytes) -> dict[str, Any]:
    """One message of the page, validated: ``{"type": "continue"}`` or ``{"type": "answer",
    "request": int, "action": str, "rank": int | None, "decision_ms": float}``.
    ProtocolError when it is not JSON, too long, of an unknown type, has unknown or missing
    keys, or values of the wrong kind."""
    if isinstance(text, bytes):
        raise ProtocolError("binary messages are not part of the protocol (send JSON text)")
    if len(text.encode("utf-8", "replace")) > MAX_MESSAGE_BYTES:
        raise ProtocolError(f"message longer than {MAX_MESSAGE_BYTES} bytes")
    try:
        msg = json.loads(text)
    except ValueError as exc:
        raise ProtocolError(f"not JSON: {exc}") from None
    if not isinstance(msg, dict):
        raise ProtocolError("expected a JSON object")
    if msg.get("type") == "continue" and len(msg) == 1:
        return {"type": "continue"}
    if msg.get("type") != "answer":
        raise ProtocolError(f"unknown message type {msg.get('type')!r} (expected 'answer' "
                            "or 'continue')")  # fmt: skip
    unknown = sorted(set(msg) - ANSWER_KEYS)
    if unknown:
        raise ProtocolError(f"unknown key(s): {', '.join(map(str, unknown))}")
    request = msg.get("request")
    if isinstance(request, bool) or not isinstance(request, int) or request < 1:
        raise ProtocolError(f"request: expected a request number >= 1, got {request!r}")
    action = msg.get("action")
    if action not in ACTIONS:
        raise ProtocolError(f"action: expected one of {', '.join(ACTIONS)}, got {action!r}")
    rank = msg.get("rank")
    if action == "approve":
        if isinstance(rank, bool) or not isinstance(rank, int) or rank < 1:
            raise ProtocolError(f"rank: expected a candidate's rank >= 1, got {rank!r}")
    elif rank is not None:
        raise ProtocolError(f"rank: only an approval names a rank ({action} got {rank!r})")
    decision = _number(msg, "answered_ms") - _number(msg, "shown_ms")
    if not 0.0 <= decision <= MAX_DECISION_MS:
        raise ProtocolError(f"answered_ms - shown_ms = {decision:g} ms: not a decision time")
    return {"type": "answer", "request": request, "action": action, "rank": rank,
            "decision_ms": decision}  # fmt: skip


def encode(kind: str, **fields: Any) -> str:
    """A server message of ``kind`` (one of :data:`SERVER_TYPES`) as JSON text."""
    if kind not in SERVER_TYPES:
        raise ValueError(f"unknown server message type {kind!r}")
    return json.dumps({"type": kind, **fields}, separators=(",", ":"), allow_nan=False)
