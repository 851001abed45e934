"""The road users SUMO collects around a vehicle each step (:class:`Watches`): libsumo's context
subscriptions of the vehicle and person domains, read once a step.

What the geometric safety check reads (:meth:`Watches.around`), and what the vehicle's own
radius queries (``SumoSession.neighbours`` of it) look at instead of every vehicle's position:
SUMO lists every vehicle and person whose position is within the radius of the vehicle's
(its lanes' and parking vehicles alike), sorted by id, as its own vehicle list is.
"""

from __future__ import annotations

import math
from typing import Any

Around = tuple[tuple | None, list[str], list[tuple]]
"""A vehicle's own row, the ids of the road users around it and their rows."""


class Watches:
    """The vehicles watched and their radius [m], and this step's reads of their watches
    (``ts``: the libsumo module, passed in by the session)."""

    def __init__(self) -> None:
        self._radius: dict[str, float] = {}
        self._read: dict[str, tuple] = {}  # this step's: own row, ids, rows, vehicles

    def start(self, ts: Any, vid: str, radius: float) -> None:
        """Position, angle, length and width of every vehicle and person within ``radius``
        [m] of ``vid``, collected by SUMO at each step (no per-vehicle calls from Python)."""
        tc = ts.constants
        variables = [tc.VAR_POSITION, tc.VAR_ANGLE, tc.VAR_LENGTH, tc.VAR_WIDTH]
        ts.vehicle.subscribeContext(vid, tc.CMD_GET_VEHICLE_VARIABLE, radius, variables)
        ts.vehicle.subscribeContext(vid, tc.CMD_GET_PERSON_VARIABLE, radius, variables)
        self._radius[vid] = radius
        self._read.pop(vid, None)

    def stop(self, ts: Any, vid: str) -> None:
        """End :meth:`start` (nothing when ``vid`` has left the network)."""
        tc = ts.constants
        radius = self._radius.pop(vid, None)
        self._read.pop(vid, None)
        if radius is None or vid not in ts.vehicle.getIDList():
            return
        for domain in (tc.CMD_GET_VEHICLE_VARIABLE, tc.CMD_GET_PERSON_VARIABLE):
            ts.vehicle.unsubscribeContext(vid, domain, radius)

    def radius(self, vid: str) -> float:
        """The radius [m] watched around ``vid`` (0: none)."""
        return self._radius.get(vid, 0.0)

    def new_step(self) -> None:
        self._read.clear()

    def around(self, ts: Any, vid: str, radius: float | None = None) -> Around:
        """The road users around ``vid`` as of the last step, those within ``radius`` [m] of
        it (None: all the watch holds): ``vid``'s own row (None when SUMO did not list it),
        the others' ids and their rows, each ``x, y`` [m, front bumper], ``angle`` [deg,
        SUMO's], ``length``, ``width`` [m]."""
        own, ids, rows, _ = self._of(ts, vid)
        if radius is None or own is None:
            return own, ids, rows
        ox, oy = own[0], own[1]
        keep = [i for i, r in enumerate(rows) if math.hypot(r[0] - ox, r[1] - oy) <= radius]
        return own, [ids[i] for i in keep], [rows[i] for i in keep]

    def vehicles(self, ts: Any, vid: str) -> tuple[tuple | None, list[tuple[str, float, float]]]:
        """``vid``'s own row and the vehicles (not the persons) around it as ``(id, x, y)``,
        in the order of SUMO's ids."""
        own, _, _, vehicles = self._of(ts, vid)
        return own, vehicles

    def _of(self, ts: Any, vid: str) -> tuple:
        read = self._read.get(vid)
        if read is not None:
            return read
        tc = ts.constants
        own, ids, rows, vehicles = None, [], [], []
        for other, values in ts.vehicle.getContextSubscriptionResults(vid).items():
            if tc.VAR_POSITION not in values:
                continue  # libsumo files a person's length and width under its type's id
            x, y = values[tc.VAR_POSITION]
            if tc.VAR_LENGTH in values:
                length, width = values[tc.VAR_LENGTH], values[tc.VAR_WIDTH]
                vehicles.append((other, x, y))
            else:  # a person
                length, width = ts.person.getLength(other), ts.person.getWidth(other)
            row = (x, y, values[tc.VAR_ANGLE], length, width)
            if other == vid:
                own = row
            else:
                ids.append(other)
                rows.append(row)
        vehicles.sort()
        self._read[vid] = read = (own, ids, rows, vehicles)
        return read
