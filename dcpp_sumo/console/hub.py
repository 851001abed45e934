"""The exchange between the simulation's thread and the server's (:class:`Hub`).

Out (simulation → pages): each connection has a :class:`Mailbox` of slots that coalesce: the
latest ``frame``, the latest ``state``, and a short deque of notices (events, answers to
answers), the oldest dropped first. A page that stops reading therefore costs a few messages
of memory, never a growing queue, and never holds up the simulation.

In (pages → simulation): one bounded queue of answers; when it is full the answer is refused
at once (the page is told), never waited for.
"""

from __future__ import annotations

import asyncio
import itertools
import queue
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from dcpp_sumo.console import protocol

INBOX_SIZE = 64
"""Answers waiting for the simulation's thread at most; more are refused."""
NOTICES = 64
"""Notices kept per connection (the oldest dropped first)."""
RECENT_EVENTS = 200
"""Events a page that connects gets from before it connected."""


@dataclass
class Mailbox:
    """What one connection has still to send; the server's sender drains it."""

    seat: str
    number: int
    loop: asyncio.AbstractEventLoop
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    first: list[str] = field(default_factory=list)  # hello and scene, sent first
    frame: str | None = None
    state: str | None = None
    notices: deque[str] = field(default_factory=lambda: deque(maxlen=NOTICES))
    closed: bool = False
    dropped: int = 0  # frames replaced before they were sent
    numbered: int = 0  # the hub's registry entries this page has been sent

    def take(self, registry: list[list]) -> list[str]:
        """Everything to send now, in order (called with the hub's lock held): the road users
        numbered since the last time are never dropped (the frames need them)."""
        out = [*self.first, *self.notices]
        self.first.clear()
        self.notices.clear()
        if len(registry) > self.numbered:
            out.append(protocol.encode("vehicles", items=registry[self.numbered :]))
            self.numbered = len(registry)
        if self.state is not None:
            out.append(self.state)
        if self.frame is not None:
            out.append(self.frame)
        self.state = self.frame = None
        return out


@dataclass(frozen=True)
class Inbound:
    """An answer of a page, as the server received it (``received`` [s, wall clock])."""

    seat: str
    connection: int
    message: dict[str, Any]
    received: float


class Hub:
    """Connections by seat, the out slots and the in queue (thread-safe)."""

    def __init__(self, seats: tuple[str, ...]) -> None:
        self.seats = seats
        self._lock = threading.Lock()
        self._boxes: dict[int, Mailbox] = {}
        self._numbers = itertools.count(1)
        self.inbox: queue.Queue[Inbound] = queue.Queue(maxsize=INBOX_SIZE)
        self.greeting: list[str] = []  # hello and scene (set before the server starts)
        self.registry: list[list] = []  # every vehicle the frames numbered (Frames.build)
        self.recent: deque[list] = deque(maxlen=RECENT_EVENTS)
        self.last_state: dict[str, str] = {}  # seat → its latest state (for new connections)
        self.connected_once = False
        self.last_left: float | None = None  # [s, wall clock] the last connection closed
        self.stopping = threading.Event()  # the run should end (Ctrl-C, the last seat left)
        self.ended: str | None = None  # the ``end`` message once the run is over
        self.paused: str | None = None  # the ``pause`` message between a study's sittings

    # --- the server's side -----------------------------------------------------------------

    def connect(self, seat: str, loop: asyncio.AbstractEventLoop) -> Mailbox:
        """A new connection of ``seat``: an earlier one of the same seat is closed (a reload
        takes the seat over); it gets the greeting and the seat's current state first."""
        with self._lock:
            for box in self._boxes.values():
                if box.seat == seat and not box.closed:
                    box.closed = True
                    box.loop.call_soon_threadsafe(box.wake.set)
            box = Mailbox(seat, next(self._numbers), loop)
            box.first = list(self.greeting)
            if self.recent:
                box.first.append(protocol.encode("events", items=list(self.recent)))
            if seat in self.last_state:
                box.state = self.last_state[seat]
            for told in (self.paused, self.ended):
                if told is not None:
                    box.notices.append(told)
            self._boxes[box.number] = box
            box.wake.set()  # (called in the server's event loop: the greeting goes at once)
            self.connected_once = True
            self.last_left = None
        return box

    def disconnect(self, box: Mailbox) -> None:
        with self._lock:
            box.closed = True
            self._boxes.pop(box.number, None)
            if not self._boxes:
                self.last_left = time.monotonic()

    def take(self, box: Mailbox) -> list[str]:
        with self._lock:
            return box.take(self.registry)

    def submit(self, item: Inbound) -> bool:
        """Queue an answer for the simulation's thread; False when the queue is full."""
        try:
            self.inbox.put_nowait(item)
        except queue.Full:
            return False
        return True

    # --- the simulation's side -------------------------------------------------------------

    def restart(self, greeting: list[str]) -> None:
        """A new run begins (the next sitting of a study): every page gets ``greeting`` (hello
        and the scene) and the road users numbered from scratch; the run's end, events and
        states are forgotten."""
        with self._lock:
            self.greeting = list(greeting)
            self.registry, self.last_state, self.ended, self.paused = [], {}, None, None
            self.recent.clear()
            for box in self._boxes.values():
                box.first = list(greeting)
                box.frame = box.state = None
                box.notices.clear()
                box.numbered = 0
                self._post(box)

    def seats_online(self) -> set[str]:
        with self._lock:
            return {b.seat for b in self._boxes.values() if not b.closed}

    def _post(self, box: Mailbox) -> None:
        box.loop.call_soon_threadsafe(box.wake.set)

    def register(self, new: list[list]) -> None:
        """Road users the frames numbered for the first time: every page gets each of them
        once, before the first frame that needs them."""
        with self._lock:
            self.registry.extend(new)

    def events(self, text: str, items: list[list]) -> None:
        """New lines of the vehicles' timelines, for every page (and kept for later ones)."""
        with self._lock:
            self.recent.extend(items)
        self.notice(text)

    def frame(self, text: str) -> None:
        """The newest positions for every page (an unsent older frame is replaced)."""
        with self._lock:
            for box in self._boxes.values():
                if box.frame is not None:
                    box.dropped += 1
                box.frame = text
                self._post(box)

    def state(self, seat: str, text: str) -> None:
        """The newest state of ``seat`` (an unsent older one is replaced)."""
        with self._lock:
            self.last_state[seat] = text
            for box in self._boxes.values():
                if box.seat == seat:
                    box.state = text
                    self._post(box)

    def notice(self, text: str, connection: int | None = None) -> None:
        """A notice for one connection (``connection``), or for all."""
        with self._lock:
            for box in self._boxes.values():
                if connection is None or box.number == connection:
                    box.notices.append(text)
                    self._post(box)

    def pause(self, text: str) -> None:
        """Between two runs of a study: every page shows the pause page (``text``) until the
        next run's greeting."""
        self.paused = text
        self.notice(text)

    def end(self, text: str) -> None:
        """The run is over: every page gets ``text`` (and new connections too)."""
        self.ended = text
        self.notice(text)

    def wait(self, timeout: float) -> Inbound | None:
        """The next answer, waiting at most ``timeout`` [s] (None: none came)."""
        try:
            if timeout <= 0:
                return self.inbox.get_nowait()
            return self.inbox.get(timeout=timeout)
        except queue.Empty:
            return None
