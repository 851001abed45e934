"""The vehicles on given lanes, read from SUMO's lists of the lanes' vehicles once a step
(:class:`LaneReader`, held by :class:`.session.SumoSession`): what the gap acceptance and the
holds need of the vehicles that can meet an assisted vehicle (:class:`LaneUser`), without
reading the position of every vehicle in the network."""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True, slots=True)
class LaneUser:
    """What the gap acceptance and the holds read of a vehicle on a lane: the ``lane`` its
    front is on, the position [m along it] of its front, its ``speed`` [m/s] and ``length``
    [m] (four getters with its position, where a full state needs seven)."""

    id: str
    lane: str
    pos: float
    speed: float
    length: float


class LaneReader:
    """This step's lists of the lanes' vehicles and the :class:`LaneUser` (with its position)
    of each vehicle read from them; :meth:`clear` after each step."""

    def __init__(self) -> None:
        self._lane_ids: frozenset[str] | None = None  # SUMO's lanes
        self._on_lane: dict[str, tuple[str, ...]] = {}  # lane → its vehicles, this step
        self._users: dict[str, tuple[tuple[float, float], LaneUser]] = {}  # this step's

    def clear(self) -> None:
        """A new step: everything is read again."""
        self._on_lane, self._users = {}, {}

    def changed(self, vid: str) -> None:
        """``vid`` was moved within the step (``moveTo``, which libsumo shows at once): it and
        the lanes' lists are read again."""
        self._users.pop(vid, None)
        self._on_lane = {}

    def users(self, ts: Any, around: tuple[float, float], radius: float, lanes: Iterable[str],
              exclude: Iterable[str] = ()) -> Iterator[LaneUser]:  # fmt: skip
        """The vehicles on ``lanes`` whose front is within ``radius`` [m] of ``around``, as of
        the last step (``ts``: libsumo), lane by lane in the order of ``lanes``, each lane's in
        SUMO's order; only as far as the caller iterates."""
        if self._lane_ids is None:
            self._lane_ids = frozenset(ts.lane.getIDList())
        v, users, on_lane, skip = ts.vehicle, self._users, self._on_lane, set(exclude)
        for lane in lanes:
            ids = on_lane.get(lane)
            if ids is None:
                known = lane in self._lane_ids  # (the map's bus stops, parking strips: not)
                ids = on_lane[lane] = ts.lane.getLastStepVehicleIDs(lane) if known else ()
            for vid in ids:
                if vid in skip:
                    continue
                row = users.get(vid)
                if row is None:
                    user = LaneUser(vid, lane, v.getLanePosition(vid), v.getSpeed(vid),
                                    v.getLength(vid))  # fmt: skip
                    row = users[vid] = (v.getPosition(vid), user)
                (x, y), user = row
                if user.lane == lane and math.hypot(x - around[0], y - around[1]) <= radius:
                    yield user
