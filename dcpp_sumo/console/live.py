"""The simulation's side of a console run (:class:`LiveView`): called once per step from the
libsumo thread, it hands the pages' answers to the control centre, publishes what changed
(frames a few times a second, the seats' state, new events) and holds the pace.

Nothing here waits for a browser: answers are taken from the hub's queue, messages go into
slots that coalesce (:mod:`.hub`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from dcpp_sumo.console import protocol
from dcpp_sumo.console.hub import Hub, Inbound
from dcpp_sumo.console.pacing import Pacer
from dcpp_sumo.console.scene import Frames, offer_json
from dcpp_sumo.cosim.assistance import Phase
from dcpp_sumo.errors import StaleAnswer

log = logging.getLogger(__name__)

FRAME_HZ = 20.0
"""Frames per wall-clock second at most (the page interpolates between them)."""
LINGER_S = 10.0
"""[s, wall clock] The run ends this long after the last page closed (a reload reconnects
well within it)."""
BUSY = frozenset({Phase.REQUESTED, Phase.WAITING, Phase.EXECUTING, Phase.MRM})
"""Phases in which a vehicle is being assisted: the run keeps the wall-clock pace."""


@dataclass(frozen=True)
class Options:
    """How a console run goes: ``speed`` (simulated seconds per wall-clock second while a
    request is pending or executed), ``fast_forward`` (as fast as possible otherwise),
    ``linger_s`` (see :data:`LINGER_S`), ``wait_for_page`` (the simulation starts once a page
    is connected)."""

    speed: float = 1.0
    fast_forward: bool = True
    linger_s: float = LINGER_S
    wait_for_page: bool = True


class LiveView:
    """The per-step work of a console run for a run's ``session``, Algorithm 1 ``loops``
    (vehicle id → loop: the ego's, then the fleet's as they come), control ``centre`` and
    ``fleet`` (None without one)."""

    def __init__(self, hub: Hub, options: Options, session: Any, centre: Any, ego_loop: Any,
                 ego_id: str, fleet: Any = None,
                 roles: Mapping[str, str] | None = None) -> None:  # fmt: skip
        self.hub, self.options, self.centre = hub, options, centre
        self.ego_loop, self.ego_id, self.fleet = ego_loop, ego_id, fleet
        members = fleet.members if fleet is not None else ()
        self.frames = Frames(session, {ego_id: "ego", **(roles or {})}, members)
        self.pacer = Pacer(options.speed, options.fast_forward, self._wait)
        self._frame_wall = -1.0
        self._signature: Any = None
        self._offers: dict[int, dict] = {}  # request number → its offer_json (cached)
        self._seen: dict[str, int] = {}  # vehicle → its events already published
        self._last_event: dict[str, str] = {}  # vehicle → the kind of its last event
        self.now = 0.0
        self.frames_sent = 0
        self.stopped_by = ""

    # --- once per step ---------------------------------------------------------------------

    def step(self, now: float) -> bool:
        """After the step that reached ``now`` [s]; True: end the run now."""
        self.now = now
        if self.options.wait_for_page and not self.hub.connected_once:
            self._await_page()
        self._answers(0.0)
        loops = self._loops()
        self._events(loops)
        busy = self._publish_state(now, loops)
        wall = time.monotonic()
        if wall - self._frame_wall >= 1.0 / FRAME_HZ:
            self._frame_wall = wall
            self._frame(now)
        self.pacer.pace(now, busy)
        return self._should_stop()

    def _frame(self, now: float) -> None:
        text, new = self.frames.build(now)
        if new:
            self.hub.register(new)
        self.hub.frame(text)
        self.frames_sent += 1

    def _await_page(self) -> None:
        """Hold the simulation until a page is connected (or the run is stopped)."""
        while not self.hub.connected_once and not self.hub.stopping.is_set():
            self.hub.stopping.wait(0.05)

    def _should_stop(self) -> bool:
        if self.hub.stopping.is_set():
            self.stopped_by = self.stopped_by or "stopped"
            return True
        left = self.hub.last_left
        if left is not None and time.monotonic() - left >= self.options.linger_s:
            self.stopped_by = "the last page closed"
            return True
        return False

    # --- answers ---------------------------------------------------------------------------

    def _wait(self, seconds: float) -> None:
        """The pacer's wait: answers that arrive meanwhile are handled at once."""
        self._answers(seconds)

    def _answers(self, timeout: float) -> None:
        """Hand every queued answer to the centre (waiting at most ``timeout`` [s] for the
        first)."""
        item = self.hub.wait(timeout)
        while item is not None:
            self._answer(item)
            item = self.hub.wait(0.0)

    def _answer(self, item: Inbound) -> None:
        msg = item.message
        if msg["type"] != "answer":
            self.hub.notice(protocol.encode("refused", reason="a run is under way: nothing "
                                            "to continue"), item.connection)  # fmt: skip
            return
        answered = item.received
        shown = answered - msg["decision_ms"] / 1000.0
        try:
            self.centre.answer(item.seat, msg["request"], msg["action"], msg["rank"], shown,
                               answered, self.now)  # fmt: skip
        except StaleAnswer as exc:
            self.hub.notice(protocol.encode("refused", request=msg["request"],
                                            reason=exc.reason), item.connection)  # fmt: skip
            return
        log.info("t=%.1f %s: request %d %s%s", self.now, item.seat, msg["request"],
                 msg["action"], f" rank {msg['rank']}" if msg["rank"] else "")  # fmt: skip
        self.hub.notice(protocol.encode("accepted", request=msg["request"],
                                        action=msg["action"], rank=msg["rank"]),
                        item.connection)  # fmt: skip
        self._signature = None  # the seat's state changed

    # --- state and events ------------------------------------------------------------------

    def _loops(self) -> dict[str, Any]:
        loops = {self.ego_id: self.ego_loop}
        if self.fleet is not None:
            loops.update((vid, m.loop) for vid, m in self.fleet.active.items())
        return loops

    def _events(self, loops: Mapping[str, Any]) -> None:
        items = []
        for vid, loop in loops.items():
            seen = self._seen.get(vid, 0)
            for e in loop.events[seen:]:
                items.append([e.time, vid, e.kind, e.details])
                self._last_event[vid] = e.kind
            self._seen[vid] = len(loop.events)
        if items:
            self.hub.events(protocol.encode("events", items=items), items)

    def _publish_state(self, now: float, loops: Mapping[str, Any]) -> bool:
        """Send each seat its state when it changed; True while anybody is being assisted or
        a request is pending."""
        offers = {seat: self.centre.offers(seat, now) for seat in self.hub.seats}
        queue = self.centre.queue_view(now)
        phases = [(vid, loop.phase.value, self._last_event.get(vid, ""))
                  for vid, loop in loops.items() if loop.phase != Phase.NOMINAL]  # fmt: skip
        busy = bool(queue) or any(loop.phase in BUSY for loop in loops.values())
        signature = (
            tuple((s, tuple(o.request for o in v)) for s, v in offers.items()),
            tuple((q.request, q.state, q.operator) for q in queue),
            tuple(phases),
        )
        if signature == self._signature:
            return busy
        self._signature = signature
        rows = [{"request": q.request, "vehicle": q.vehicle, "state": q.state,
                 "requested_s": round(now - q.waiting_s, 2), "operator": q.operator}
                for q in queue]  # fmt: skip
        vehicles = [{"vehicle": v, "phase": p, "last": e} for v, p, e in phases]
        for seat, mine in offers.items():
            shown = [self._offer(o) for o in mine]
            text = protocol.encode("state", t=round(now, 2), seat=seat, queue=rows,
                                   vehicles=vehicles, offers=shown)  # fmt: skip
            self.hub.state(seat, text)
        return busy

    def _offer(self, offer: Any) -> dict:
        cached = self._offers.get(offer.request)
        if cached is None:
            from dcpp_sumo.dcpp import candidates

            data = candidates.to_json(offer.candidate_set, timings=False)
            cached = self._offers[offer.request] = offer_json(offer, data)
        return cached
