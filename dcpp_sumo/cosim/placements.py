"""The placements of a step (``moveToXY``), held until just before the step (:class:`Placements`).

libsumo keeps the vehicles placed by ``moveToXY`` in a table of the process (pointers to them)
that only the next step empties. A simulation closed with a placement pending leaves a dangling
pointer there, and the next simulation in the same process crashes (SIGSEGV) in its first step
once a vehicle of the same id exists (the sittings of a console study, runs one after another in
a test process). So placements, and the speeds set with them, wait here until the step and are
dropped when the simulation closes: what a step does is unchanged, as libsumo applies both only
in the next step anyway.
"""

from __future__ import annotations

from typing import Any


class Placements:
    """This step's placements and the speeds set after them, in their order."""

    def __init__(self) -> None:
        self._commands: list[tuple[str, tuple]] = []  # (libsumo vehicle command, its arguments)
        self._placed: set[str] = set()

    def move(self, vid: str, *args: Any) -> None:
        """``moveToXY(vid, *args)`` in the next step."""
        self._commands.append(("moveToXY", (vid, *args)))
        self._placed.add(vid)

    def speed(self, vid: str, speed: float) -> bool:
        """Hold ``setSpeed`` when ``vid`` was placed in this step (True), else False."""
        if vid not in self._placed:
            return False
        self._commands.append(("setSpeed", (vid, speed)))
        return True

    def send(self, vehicle: Any) -> None:
        """Send the held commands to libsumo's ``vehicle`` domain, in their order."""
        commands, self._commands = self._commands, []
        self._placed.clear()
        for command, args in commands:
            getattr(vehicle, command)(*args)

    def drop(self) -> None:
        """Forget the held commands (the simulation closes before its next step)."""
        self._commands.clear()
        self._placed.clear()
