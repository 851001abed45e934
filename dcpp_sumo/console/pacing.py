"""The pace of a console run (:class:`Pacer`): simulated time follows the wall clock × speed
while a request is pending or being executed, and runs as fast as it can otherwise (fast
forward), so that a participant does not wait minutes for the first blockage.

The pace is the run's, not the page's: nothing here waits for a browser.
"""

from __future__ import annotations

import time
from collections.abc import Callable

MAX_LAG = 0.5
"""[s, wall clock] When the simulation falls this far behind its pace (a slow step, planning),
the pace starts again from now instead of racing to catch up."""


class Pacer:
    """Holds the simulation to ``speed`` × real time while busy.

    Parameters
    ----------
    speed
        Simulated seconds per wall-clock second (1: real time).
    fast_forward
        Run as fast as possible while not busy (else always at ``speed``).
    wait
        ``wait(seconds)`` blocks for at most that long (the console passes one that returns
        early to handle a page's answer, then is called again for the rest).
    clock
        The wall clock [s] (monotonic).
    """

    def __init__(self, speed: float = 1.0, fast_forward: bool = True,
                 wait: Callable[[float], None] = time.sleep,
                 clock: Callable[[], float] = time.monotonic) -> None:  # fmt: skip
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed, self.fast_forward = speed, fast_forward
        self._wait, self._clock = wait, clock
        self._anchor: tuple[float, float] | None = None  # (wall, simulated) the pace counts from

    def paced(self, busy: bool) -> bool:
        """Whether a step is held to the wall clock now."""
        return busy or not self.fast_forward

    def pace(self, simulated: float, busy: bool) -> None:
        """Called after each step that reached ``simulated`` [s]: wait until the wall clock
        has caught up with it (when paced)."""
        if not self.paced(busy):
            self._anchor = None
            return
        now = self._clock()
        if self._anchor is None:
            self._anchor = (now, simulated)
            return
        due = self._anchor[0] + (simulated - self._anchor[1]) / self.speed
        if now - due > MAX_LAG:
            self._anchor = (now, simulated)
            return
        while now < due:
            self._wait(due - now)
            now = self._clock()
