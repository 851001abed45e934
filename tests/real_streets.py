"""Real-street Phase II scenes and their independent check (shapely and sumolib only).

The scenes are those of the shared tool ``shared/tools/real_street_check.py``: on the real
networks in ``../shared/networks``, street edges of at least 80 m with one lane for passenger
cars and a reverse edge (to → from, lengths within 5 m) with one such lane; a 5 m × 2 m parked
car with its front at lane length / 2 + 2.5 m; the ego (4.6 × 1.9 m, R_min 5 m) standing 2.5 m
or 8 m behind it. ``bench_phase2_real.py`` and ``test_phase2_real.py`` both use this module.

:func:`check` judges a candidates JSON document (``dcpp_sumo.dcpp.candidates.to_json``) without
any of the project's code: the footprint clears the obstacle by >= 0.1 m, the path gets past
it, heading changes stay within 1.15 / R_min over >= 0.4 m of driving in one direction, and
the oncoming lane is used for <= obstacle length + 30 m, both as the candidate lists it and
recomputed here from the opposite lane's shape and width (metres of path whose centre lies in
that lane's polygon).
"""

from __future__ import annotations

import itertools
import math
import random
from dataclasses import dataclass
from pathlib import Path

import sumolib
from shapely import affinity
from shapely.geometry import LineString, Point, Polygon

NETS = {
    "TAVF-Hamburg": "TAVF-Hamburg/network.net.xml.gz",
    "Doerpfeldstr": "Doerpfeldstr/net.net.xml.gz",
    "bologna-acosta": "bologna/acosta/acosta_buslanes.net.xml",
    "bologna-pasubio": "bologna/pasubio/pasubio_buslanes.net.xml",
    "carla-town03": "carla-town03/Town03.net.xml",
}
"""Network name → net file relative to the shared networks folder."""
GAPS = (2.5, 8.0)
"""Standing gaps [m] between the ego's front and the obstacle's back."""
OBSTACLE_LENGTH, OBSTACLE_WIDTH = 5.0, 2.0
"""The parked car [m]."""
VEHICLE = (4.6, 1.9, 5.0)
"""The ego: length, width, minimum turning radius [m]."""
MIN_STREET = 80.0
"""Shortest street edge [m]."""
MIN_CLEARANCE = 0.1
"""Footprint to obstacle [m]."""
KAPPA_SLACK = 1.15
"""Heading change allowed per metre: this times 1 / R_min."""
KAPPA_STEP = 0.4
"""Driving [m] in one direction over which the heading change is measured."""
ONCOMING_EXTRA = 30.0
"""Oncoming-lane use allowed beyond the obstacle's length [m]."""
PAST_OFF_LANE = 3.0
"""A path ending farther than this [m] from the lane's centre line has left the lane (past)."""
SCENE_SEED, ORDER_SEED = 7, 1
"""The shared tool's random draws: lanes per network, then the order of the scenes."""
SIDE_PARAMETERS = ("sidewalk", "parking", "bus_lane")
"""O+ parameters beside the lane that offer a bypass without the oncoming lane."""


@dataclass(frozen=True)
class Scene:
    """One parked car and the ego behind it, with what the check needs from sumolib."""

    network: str
    net: Path
    lane: str
    gap: float  # [m] ego front → obstacle back
    lane_length: float  # SUMO's lane length [m]
    shape: tuple[tuple[float, float], ...]  # the lane's centre line, net XY [m]
    opposite: str
    opposite_shape: tuple[tuple[float, float], ...]
    opposite_width: float  # [m]
    beside: tuple[str, ...]  # what lies beside the lane on its edge: 'sidewalk', 'parking', ...

    @property
    def obstacle_front(self) -> float:
        """The obstacle's front [m along the lane] (SUMO's ``endPos``)."""
        return self.lane_length / 2 + 2.5

    @property
    def ego_front(self) -> float:
        """The ego's front bumper [m along the lane]."""
        return self.obstacle_front - OBSTACLE_LENGTH - self.gap

    @property
    def label(self) -> str:
        return f"{self.network} {self.lane} gap {self.gap:g} m"


def _car_lanes(edge) -> list:
    return [lane for lane in edge.getLanes() if lane.allows("passenger")]


def _beside(edge, lane) -> tuple[str, ...]:
    """The other lanes of ``lane``'s edge as words (sidewalk, bus_lane, parking, bike_lane)."""
    out = []
    types = (edge.getType() or "").split("|")
    for other in edge.getLanes():
        if other.getID() == lane.getID():
            continue
        kind = types[other.getIndex()] if len(types) == len(edge.getLanes()) else ""
        if other.allows("pedestrian") and not other.allows("passenger"):
            out.append("sidewalk")
        elif other.allows("bus") and not other.allows("passenger"):
            out.append("bus_lane")
        elif other.allows("bicycle") and not other.allows("passenger"):
            out.append("bike_lane")
        elif "parking" in kind:
            out.append("parking")
    return tuple(sorted(set(out)))


def street_lanes(net) -> list[tuple]:
    """(lane, opposite lane) of every street edge: >= 80 m, one car lane, a reverse edge with
    one car lane (the shared tool's rule), in edge id order."""
    out = []
    for edge in sorted(net.getEdges(), key=lambda e: e.getID()):
        if edge.getFunction() or edge.getLength() < MIN_STREET:
            continue
        car = _car_lanes(edge)
        back = [
            o
            for o in edge.getToNode().getOutgoing()
            if o.getToNode() == edge.getFromNode() and abs(o.getLength() - edge.getLength()) < 5
        ]
        if len(car) == 1 and back and len(_car_lanes(back[0])) == 1:
            out.append((car[0], _car_lanes(back[0])[0]))
    return out


def scenes_of(network: str, net_path: Path, count: int) -> list[Scene]:
    """``count`` street lanes of the net (drawn as the shared tool draws them) × both gaps."""
    net = sumolib.net.readNet(str(net_path))
    lanes = street_lanes(net)
    picks = random.Random(SCENE_SEED).sample(lanes, min(count, len(lanes)))
    return [
        Scene(
            network=network,
            net=Path(net_path),
            lane=lane.getID(),
            gap=gap,
            lane_length=lane.getLength(),
            shape=tuple(tuple(p[:2]) for p in lane.getShape()),
            opposite=opp.getID(),
            opposite_shape=tuple(tuple(p[:2]) for p in opp.getShape()),
            opposite_width=opp.getWidth(),
            beside=_beside(lane.getEdge(), lane),
        )
        for lane, opp in picks
        for gap in GAPS
    ]


def all_scenes(networks: Path, count: int, names=None) -> list[Scene]:
    """The scenes of every network found under ``networks`` (``names``: only these)."""
    scenes = []
    for name, rel in NETS.items():
        if (names is None or name in names) and (networks / rel).exists():
            scenes += scenes_of(name, networks / rel, count)
    return scenes


# --- the independent check -------------------------------------------------------------------


def _obstacle(scene: Scene) -> Polygon:
    """The parked car from the lane's shape (SUMO positions scaled to the shape's length)."""
    centre = LineString(scene.shape)
    scale = centre.length / scene.lane_length
    a = centre.interpolate((scene.obstacle_front - OBSTACLE_LENGTH) * scale)
    b = centre.interpolate(scene.obstacle_front * scale)
    return LineString([a.coords[0], b.coords[0]]).buffer(OBSTACLE_WIDTH / 2, cap_style="flat")


def _footprint(length: float, width: float, pose) -> Polygon:
    x, y, yaw = pose[0], pose[1], pose[2]
    box = Polygon([(-length / 2, -width / 2), (length / 2, -width / 2),
                   (length / 2, width / 2), (-length / 2, width / 2)])  # fmt: skip
    return affinity.translate(affinity.rotate(box, yaw, origin=(0, 0), use_radians=True), x, y)


def heading_rate(path) -> float:
    """The largest heading change per metre [rad/m], each measured from a pose over the first
    >= 0.4 m driven on in the same direction."""
    worst = 0.0
    for i in range(len(path)):
        s = 0.0
        for j in range(i + 1, len(path)):
            if path[j][3] != path[i][3]:
                break
            s += math.hypot(path[j][0] - path[j - 1][0], path[j][1] - path[j - 1][1])
            if s >= KAPPA_STEP:
                turn = (path[j][2] - path[i][2] + math.pi) % (2 * math.pi) - math.pi
                worst = max(worst, abs(turn) / s)
                break
    return worst


def oncoming_metres(scene: Scene, path) -> float:
    """Metres of path whose centre lies in the opposite lane (each step by its midpoint)."""
    lane = LineString(scene.opposite_shape).buffer(scene.opposite_width / 2, cap_style="flat")
    total = 0.0
    for p, q in itertools.pairwise(path):
        if lane.contains(Point((p[0] + q[0]) / 2, (p[1] + q[1]) / 2)):
            total += math.hypot(q[0] - p[0], q[1] - p[1])
    return total


def candidate_problems(scene: Scene, vehicle: dict, candidate: dict) -> list[str]:
    """Why ``candidate`` (one entry of the JSON's ``candidates``) fails; empty when it passes."""
    path = candidate["path"]
    obstacle = _obstacle(scene)
    length, width, radius = vehicle["length"], vehicle["width"], vehicle["min_turning_radius"]
    clear = min(_footprint(length, width, q).distance(obstacle) for q in path)
    centre = LineString(scene.shape)
    end = Point(path[-1][0], path[-1][1])
    front = scene.obstacle_front * centre.length / scene.lane_length
    past = centre.project(end) >= front or centre.distance(end) > PAST_OFF_LANE
    kappa = heading_rate(path)
    listed = sum(
        m["length_m"] for m in candidate["odd_modifications"] if m["parameter"] == "opposite_lane"
    )
    measured = oncoming_metres(scene, path)
    limit = OBSTACLE_LENGTH + ONCOMING_EXTRA
    why = []
    if clear < MIN_CLEARANCE:
        why.append(f"clearance {clear:.2f} m")
    if not past:
        why.append("ends before the obstacle")
    if kappa > KAPPA_SLACK / radius:
        why.append(f"heading change {kappa:.2f} rad/m > 1/{radius:g} m")
    if listed > limit:
        why.append(f"{listed:.0f} m in the oncoming lane (listed)")
    if measured > limit:
        why.append(f"{measured:.0f} m in the oncoming lane (measured)")
    return why


def check(scene: Scene, doc: dict) -> tuple[list[dict], list[str]]:
    """The candidates of ``doc`` that pass every test, and the problems of the others."""
    valid, problems = [], []
    for c in doc["candidates"]:
        why = candidate_problems(scene, doc["vehicle"], c)
        if why:
            problems.append(f"candidate {c['rank']}: {', '.join(why)}")
        else:
            valid.append(c)
    if not doc["candidates"]:
        problems.append("no candidates")
    return valid, problems


def parameters(candidate: dict) -> set[str]:
    """The O+ parameters a candidate uses."""
    return {m["parameter"] for m in candidate["odd_modifications"]}


# --- the project's side: what `dcpp-sumo plan` does, in this process -------------------------


def plan(scene: Scene, segment_map, profile, seed: int = 1):
    """FindPathCandidates for ``scene`` as ``dcpp-sumo plan`` runs it (target: the profile's
    ``target_distance`` past the obstacle's front, straight ahead). Raises what it raises."""
    from dcpp_sumo.dcpp import candidates, drivable, routing
    from dcpp_sumo.dcpp.planning import Vehicle

    front, distance = scene.obstacle_front, profile.target_distance
    obstacle = drivable.lane_obstacle(
        segment_map, scene.lane, front, OBSTACLE_LENGTH, OBSTACLE_WIDTH
    )
    ahead = routing.straight_ahead(segment_map, scene.lane, front + distance + 1.0)
    target = routing.target_past(segment_map, ahead, scene.lane, front, distance)
    return candidates.find_path_candidates(
        segment_map,
        [obstacle],
        profile,
        routing.Location(scene.lane, scene.ego_front),
        target,
        vehicle=Vehicle(*VEHICLE),
        seed=seed,
    )
