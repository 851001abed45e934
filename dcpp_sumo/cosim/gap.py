"""Gap acceptance for the oncoming lane, as pure logic (no simulation, no map object).

Before the ego enters an oncoming lane it accepts a gap only when every vehicle that can reach
the stretch it uses (along the lane, or turning into it at a junction) arrives at the point
where the ego leaves the lane :data:`ONCOMING_MARGIN` after it has left; a vehicle already in
the stretch always blocks. Once the ego is in the lane, the oncoming drivers that would meet it
are held upstream: each is slowed to stop :data:`HOLD_STAND_OFF` short of that point, braking
at :data:`HOLD_DECEL` (:func:`hold_cap`). :mod:`~dcpp_sumo.cosim.manoeuvre` and
:mod:`~dcpp_sumo.cosim.holds` read the state from SUMO and ask these functions.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from dcpp_sumo.dcpp import vehicle_defaults as vd

ONCOMING_RANGE = 250.0
"""Oncoming traffic is looked for this far [m] upstream of the stretch the ego uses."""
ONCOMING_SLACK = 50.0
"""Road users that may come into the ego's oncoming stretch are looked for within
ONCOMING_RANGE plus this [m] of the ego (plus, before it enters, the reach of its gap check):
room for the stretch's own lane and the lane a vehicle upstream is on."""
ONCOMING_MARGIN = 4.0
"""An oncoming vehicle must reach the ego's exit point this much later [s] than the ego
leaves the oncoming lane (gap acceptance)."""
OTHERS_ACCEL = vd.ACCEL
"""Acceleration [m/s²] assumed for the others in gap acceptance (SUMO's passenger car): a
standing car may start."""
OTHERS_DECEL = vd.DECEL
"""Deceleration [m/s²] assumed for a vehicle coming towards the ego (SUMO's passenger car):
the ego keeps out of the way it needs to stop."""
REACTION_TIME = 0.5
"""Time [s] a vehicle coming towards the ego drives on before it brakes."""
COMING_SPEED = 0.5
"""A vehicle heading towards the ego at this speed [m/s] or faster is coming at it (its
footprint is stretched by the way it needs to stop); slower, it is as good as standing."""
HOLD_STAND_OFF = 8.0
"""Oncoming drivers held for the ego stop this far [m] before the point where it leaves
their lane."""
HOLD_DECEL = 3.0
"""Held drivers brake this hard [m/s²] to stop where they should; one who is too close for
that is stopped as hard as SUMO lets it (its ``decel``)."""
HOLD_HYSTERESIS = 0.5
"""A driver not held yet is only slowed when the speed cap is below its speed plus this
[m/s] (no hold for a driver who keeps well below the cap anyway)."""
TOP_SPEED_FLOOR = 0.1
"""The lowest top speed [m/s] :func:`arrival_time` assumes (no division by zero)."""
GONE_BY = 1.0
"""A vehicle in the oncoming lane whose rear is this far [m] past the ego's entry point has
gone by."""


def arrival_time(distance: float, speed: float, top: float, accel: float = OTHERS_ACCEL) -> float:
    """Time [s] a vehicle at ``speed`` [m/s] needs for ``distance`` [m] if it accelerates by
    ``accel`` [m/s²] up to ``top`` [m/s] (the earliest it can be there)."""
    top = max(top, speed, TOP_SPEED_FLOOR)
    t_up = (top - speed) / accel
    d_up = (speed + top) / 2.0 * t_up
    if distance <= d_up:
        return (-speed + math.sqrt(speed**2 + 2.0 * accel * max(distance, 0.0))) / accel
    return t_up + (distance - d_up) / top


@dataclass(frozen=True)
class OncomingStretch:
    """The part of an oncoming lane a path uses: entry and exit [m along that lane], the
    path's arc lengths [m] where it enters and leaves it, and upstream lanes → their distance
    [m] from their end to the lane's start (junction lanes turning into it included)."""

    entry: float
    exit: float
    path_entry: float
    path_exit: float
    upstream: dict[str, float]


def distance_to_exit(
    vehicle_lane: str,
    vehicle_pos: float,
    vehicle_length: float,
    lane: str,
    stretch: OncomingStretch,
    lane_length: Callable[[str], float],
    heads_into: Callable[[], bool],
    counts: Callable[[float], bool] | None = None,
) -> float | None:
    """Distance [m] a vehicle on ``vehicle_lane`` at ``vehicle_pos`` [m, its front] has to go
    to where the ego leaves ``lane`` (≤ 0: it is in the stretch); None when it cannot get
    there: not upstream, gone by (on the lane, its rear GONE_BY past the entry), or, from
    another lane, its route turns away (``heads_into()`` False: asked only then, and with
    ``counts`` only when ``counts(distance)``: None too when the caller would not count it)."""
    if vehicle_lane not in stretch.upstream:
        return None
    if vehicle_lane == lane:
        to_exit = stretch.exit - vehicle_pos
        if to_exit <= 0.0 and vehicle_pos - vehicle_length > stretch.entry + GONE_BY:
            return None  # gone by
        return to_exit
    length = lane_length(vehicle_lane)
    to_exit = stretch.upstream[vehicle_lane] + (length - vehicle_pos) + stretch.exit
    if counts is not None and not counts(to_exit):
        return None
    return to_exit if heads_into() else None


def leave_time(time_to_exit: float) -> float:
    """The time [s] from now before which no oncoming vehicle may reach the exit point: the
    ego's time to leave the stretch plus ONCOMING_MARGIN."""
    return time_to_exit + ONCOMING_MARGIN


def rejects_gap(to_exit: float, speed: float, top: float, need: float) -> bool:
    """Gap acceptance for one vehicle ``to_exit`` [m] from the exit point at ``speed`` [m/s]
    on a lane of speed ``top`` [m/s]: the gap is rejected when it is in the stretch already or
    can reach the exit point sooner than ``need`` [s] (:func:`leave_time`)."""
    return to_exit <= 0.0 or arrival_time(to_exit, speed, top) < need


def meets_ego(to_exit: float, speed: float, top: float, leave: float, held: bool) -> bool:
    """Once the ego is in the oncoming lane: a driver ``to_exit`` [m] upstream of its exit
    point meets it (and is held) when it is held already or could get there before ``leave``
    [s] (``math.inf`` while the ego stands: everybody who comes)."""
    return held or arrival_time(to_exit, speed, top) < leave


def hold_cap(room: float, speed: float, decel: float = HOLD_DECEL) -> tuple[float, bool]:
    """(speed cap [m/s], whether it limits) for a driver at ``speed`` [m/s] with ``room`` [m]
    to its stop point: the speed from which it stops there braking at ``decel``, 0 when it is
    too close for that (SUMO then brakes it as hard as it may). The cap limits the driver when
    it is below its speed + HOLD_HYSTERESIS; a driver not held yet is only held then."""
    comfortable = room >= speed**2 / (2.0 * decel)
    cap = math.sqrt(2.0 * decel * room) if comfortable and room > 0 else 0.0
    return cap, cap < speed + HOLD_HYSTERESIS


def upstream_lanes(
    lane: str,
    predecessors: Mapping[str, object],
    lane_length: Callable[[str], float],
    reach: float = ONCOMING_RANGE,
) -> dict[str, float]:
    """Lanes leading into ``lane`` within ``reach`` [m] → distance [m] from their end to
    ``lane``'s start (``lane`` itself → 0), the nearest way (Dijkstra backwards over
    ``predecessors``: lane → the lanes leading into it)."""
    found, frontier = {lane: 0.0}, [(0.0, lane)]
    while frontier:
        dist, current = heapq.heappop(frontier)
        if dist > found.get(current, math.inf) or dist >= reach:
            continue
        for pred in predecessors.get(current, ()):
            before = dist + (lane_length(current) if current != lane else 0.0)
            if before < found.get(pred, math.inf):
                found[pred] = before
                heapq.heappush(frontier, (before, pred))
    return found
