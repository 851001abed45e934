"""Obstacle placement across a network: lanes where a blockage needs remote assistance.

A lane qualifies when a vehicle of the ODD's class blocked on it has no nominal way past: no
other lane of its edge that the class may use and reach by lane changes it may make (a solid
line, a bus lane, a sidewalk close the way). It must be long enough for the obstacle and the
ego's approach, and have an upstream and a downstream edge so that the runner can give the ego
a route through it (preferably straight on). Pure: works on the net's records.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dcpp_sumo.errors import InputError
from dcpp_sumo.network.sumo_reader import ConnectionRecord, LaneRecord, NetRecord

WHERE = {
    "single_lane_roads": "edges with one lane the vehicle class may use",
    "any_driving_lane": "any lane of that class with no nominal way past a blockage",
}
"""``placement.where`` words → which lanes qualify (or a list of lane ids)."""
APPROACH = 40.0
"""Free length [m] a qualifying lane needs besides the obstacle (approach, stop gap, return)."""


@dataclass(frozen=True)
class Placement:
    """An obstacle on ``lane`` with its front at ``pos`` [m] and the ego's route through it."""

    lane: str
    pos: float
    route: tuple[str, str, str]  # upstream edge, the lane's edge, downstream edge


def _reachable_lanes(net: NetRecord, lane: LaneRecord, vclass: str) -> set[str]:
    """The lanes of ``lane``'s edge a ``vclass`` vehicle can change to (transitively)."""
    edge = net.edges[lane.edge]
    by_index = {net.lanes[i].index: net.lanes[i] for i in edge.lanes}
    seen, todo = {lane.id}, [lane]
    while todo:
        cur = todo.pop()
        for step, allowed in ((1, cur.change_left), (-1, cur.change_right)):
            nxt = by_index.get(cur.index + step)
            if nxt is None or nxt.id in seen or vclass not in nxt.allowed:
                continue
            if allowed is not None and vclass not in allowed:
                continue  # a solid line for this class
            seen.add(nxt.id)
            todo.append(nxt)
    return seen


def _straightest(options: list[ConnectionRecord], edge_of) -> str | None:
    """Among connections, the edge of the straight one (SUMO ``dir="s"``), else the first."""
    if not options:
        return None
    straight = [c for c in options if c.direction == "s"]
    return edge_of((straight or options)[0])


def qualifying_lanes(
    net: NetRecord, vclass: str, where: str | Sequence[str], obstacle_length: float
) -> list[Placement]:
    """Every lane of ``where`` that needs assistance when blocked, with its placement."""
    incoming: dict[str, list[ConnectionRecord]] = {}
    outgoing: dict[str, list[ConnectionRecord]] = {}
    normal = {e.id for e in net.edges.values() if e.function == "normal"}
    for c in net.connections:
        a, b = net.lanes.get(c.from_lane), net.lanes.get(c.to_lane)
        if a is None or b is None or a.edge not in normal or b.edge not in normal:
            continue
        if vclass in a.allowed and vclass in b.allowed:
            incoming.setdefault(b.id, []).append(c)
            outgoing.setdefault(a.id, []).append(c)
    listed = None if isinstance(where, str) else list(where)
    lanes = [net.lanes[i] for i in listed] if listed is not None else list(net.lanes.values())
    out = []
    for lane in lanes:
        if lane.edge not in normal or vclass not in lane.allowed:
            continue
        edge_lanes = [net.lanes[i] for i in net.edges[lane.edge].lanes]
        usable = [x for x in edge_lanes if vclass in x.allowed]
        if where == "single_lane_roads" and len(usable) != 1:
            continue
        if len(_reachable_lanes(net, lane, vclass)) > 1:
            continue  # a nominal lane change gets past
        if lane.length < obstacle_length + APPROACH:
            continue
        up = _straightest(incoming.get(lane.id, []), lambda c: net.lanes[c.from_lane].edge)
        down = _straightest(outgoing.get(lane.id, []), lambda c: net.lanes[c.to_lane].edge)
        if up is None or down is None or lane.edge in (up, down):
            continue
        pos = round(min(lane.length / 2.0 + obstacle_length / 2.0, lane.length - 1.0), 2)
        out.append(Placement(lane.id, pos, (up, lane.edge, down)))
    return out


def sample_placements(
    net: NetRecord,
    vclass: str,
    where: str | Sequence[str],
    count: int,
    seed: int,
    obstacle_length: float,
    source: str,
) -> list[Placement]:
    """``count`` placements drawn without replacement with a seeded generator (sorted by lane
    id first, so the same net, words and seed give the same lanes)."""
    if isinstance(where, str) and where not in WHERE:
        raise InputError(
            f"{source}: placement.where: unknown {where!r} (valid: {', '.join(WHERE)} or a list "
            "of lane ids)"
        )
    if not isinstance(where, str):
        missing = [lane for lane in where if lane not in net.lanes]
        if missing:
            raise InputError(f"{source}: placement.where: lanes not in {net.path}: {missing}")
    found = sorted(qualifying_lanes(net, vclass, where, obstacle_length), key=lambda p: p.lane)
    if len(found) < count:
        raise InputError(
            f"{source}: placement.count: {count} asked, but only {len(found)} lane(s) of "
            f"{net.path} qualify ({where if isinstance(where, str) else 'the listed lanes'}: "
            f"no nominal way past, at least {obstacle_length + APPROACH:g} m long, with an "
            "upstream and a downstream edge)"
        )
    if isinstance(where, str):
        rng = np.random.default_rng(seed)
        picks = sorted(rng.choice(len(found), size=count, replace=False).tolist())
        return [found[i] for i in picks]
    return found[:count]
