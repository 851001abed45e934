"""The simulation loop of one run: :class:`RunRecord` and :func:`simulate`."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from dcpp_sumo.cosim import clearance
from dcpp_sumo.cosim.assistance import AssistanceLoop, Event, Phase
from dcpp_sumo.cosim.ego import AutomatedEgo
from dcpp_sumo.cosim.fleet import Fleet
from dcpp_sumo.cosim.scene import SceneRecorder
from dcpp_sumo.cosim.session import EGO_ID, SumoSession
from dcpp_sumo.network.segments import SegmentMap
from dcpp_sumo.study.scenario import Scenario

if TYPE_CHECKING:
    from dcpp_sumo.run.setup import ObstacleTimetable

log = logging.getLogger(__name__)

EDGE_SAMPLE_PERIOD = 1.0
"""Vehicles on the obstacles' edges are sampled every this many seconds (blocked_edge.parquet)."""
HEARTBEAT_PERIOD = 60.0
"""run.log gets a line every this many simulated seconds (where a crashed run had got to)."""
SAFETY_RADIUS = 30.0
"""While the ego is assisted, road users within this distance [m] of it (SUMO's position: the
front bumper) enter the geometric safety check (every overlap is within it: a bus overlapping
the ego has its front within the two lengths)."""
TRAJECTORY_COLUMNS = (
    "time", "x", "y", "yaw", "speed", "lane", "pos", "segment", "phase", "assisted",
    "odd_parameter",
)  # fmt: skip
EDGE_COLUMNS = ("time", "vehicle", "lane", "pos", "speed")
STATUS_PERIOD = 1.0
"""How often [s, simulated] the run's process updates the vehicles running and the phase."""
PHASES = tuple(Phase)
"""The ego's phases, indexed as the progress reports them."""


# --- simulating ----------------------------------------------------------------------------


@dataclass
class RunRecord:
    """What the simulation loop collects besides SUMO's own outputs."""

    trajectory: list[tuple] = field(default_factory=list)
    edge_samples: list[tuple] = field(default_factory=list)
    emergency_brakes: set[str] = field(default_factory=set)
    ego_emergency_brakes: int = 0
    max_queue: int = 0
    passed_obstacle_edges: set[str] = field(default_factory=set)
    ego_arrived: float | None = None
    end_time: float = 0.0
    clearance: clearance.ClearanceLog = field(default_factory=clearance.ClearanceLog)
    safety_s: float = 0.0  # wall-clock time [s] of the geometric safety check
    scene: SceneRecorder | None = None  # the vehicles around the obstacles (fcd.parquet)


def _parameter_labels(segment_map: SegmentMap, scenario: Scenario, route: Sequence[str]):
    """lane → the O+ parameter(s) the ego uses there ("" on nominal lanes)."""
    cache: dict[str, str] = {}
    params = set(scenario.odd.parameters)
    route_edges = set(route)

    def label(lane: str) -> str:
        if lane not in cache:
            seg = segment_map.segments.get(lane)
            found = set(seg.attributes & params) if seg is not None else set()
            opposite = segment_map.opposite.get(lane)
            if (
                seg is not None
                and seg.edge not in route_edges
                and opposite is not None
                and segment_map[opposite].edge in route_edges
            ):
                found.add("opposite_lane")
            cache[lane] = "+".join(sorted(found))
        return cache[lane]

    return label


def simulate(session: SumoSession, scenario: Scenario, loop: AssistanceLoop, ego: AutomatedEgo,
              segment_map: SegmentMap, automated: bool, rec: RunRecord,
              clock: Any = None, fleet: Fleet | None = None,
              timetable: ObstacleTimetable | None = None,
              on_step: Callable[[float], bool] | None = None) -> None:  # fmt: skip
    """The simulation loop. ``clock`` (a shared array, when given) holds the simulated time [s]
    of the last completed step, the vehicles running and the index of the ego's phase in
    :data:`PHASES`: the parent process shows them as progress and reads the time when SUMO
    crashes. ``fleet``: the automated vehicles besides the ego (told of departures, arrivals
    and obstacles, and stepped after the ego). ``timetable``: when the obstacles appear and pull
    out (``run.setup.ObstacleTimetable``; None: the run has none). ``on_step(now)``: called
    after every step (``run.hooks``); True ends the run there."""
    sim = scenario.simulation
    obstacle_ids = {o.id for o in scenario.obstacles}
    obstacle_lane = {o.id: o.lane for o in scenario.obstacles}
    placed = {o.id: f"{o.id} on {o.lane} at {o.pos:g} m" for o in scenario.obstacles}
    standing: set[str] = set()  # obstacles in the network whose stop is not over

    def gone(vid: str) -> None:
        """Obstacle ``vid``'s stop is over: from now on it is traffic like any other (it
        drives off to the end of its edge and may queue there)."""
        standing.discard(vid)
        loop.events.append(_event(now, "obstacle_removed", vid))
        ego.obstacle_ids = [o for o in ego.obstacle_ids if o != vid]
        if fleet is not None:
            fleet.obstacle_removed(vid)

    obstacle_edges = sorted({o.edge for o in scenario.obstacles})
    obstacle_lanes = sorted({o.lane for o in scenario.obstacles})
    label = _parameter_labels(segment_map, scenario, ego.route)
    ego_id = ego.vid
    next_sample, next_beat, next_status = 0.0, HEARTBEAT_PERIOD, 0.0
    watching = False  # the geometric safety check is on (the ego is assisted)
    now = session.time  # (it changes only with a step)
    while now < sim.end - 1e-9:
        session.step()
        now = session.time
        if rec.scene is not None:
            rec.scene.sample(session, now)
        if clock is not None:
            clock[0] = now
            if now >= next_status - 1e-9:
                next_status = now + STATUS_PERIOD
                clock[1], clock[2] = session.running(), PHASES.index(loop.phase)
        for vid in session.emergency_brakes():
            if vid == ego_id:
                rec.ego_emergency_brakes += 1
            elif vid not in obstacle_ids:
                rec.emergency_brakes.add(vid)
        for vid in session.departed():
            if vid == ego_id:
                session.follow(vid)  # its state every step without a call per value
                if automated:
                    ego.restrict_to_nominal()
            elif vid in obstacle_ids:
                session.follow(vid)
                standing.add(vid)
                if timetable is not None:
                    timetable.placed(vid, now)
                loop.events.append(_event(now, "obstacle_placed", placed[vid]))
                if fleet is not None:
                    fleet.obstacle_placed(vid, obstacle_lane[vid])
            elif fleet is not None:
                fleet.departed(vid, now)
        for vid in session.arrived():
            if vid == ego_id:
                rec.ego_arrived = now
                loop.events.append(_event(now, "arrived"))
            elif vid in standing:  # it left before its time was over
                if timetable is not None:
                    timetable.forget(vid)
                gone(vid)
            elif fleet is not None and vid not in obstacle_ids:
                fleet.arrived(vid, now)
        if now >= next_sample - 1e-9:
            next_sample = now + EDGE_SAMPLE_PERIOD
            _sample_edges(session, obstacle_edges, now, rec)
        for lane in obstacle_lanes:
            rec.max_queue = max(rec.max_queue, session.halting(lane))
        if rec.ego_arrived is None and session.observed(ego_id) is not None:
            if watching:
                check_clearance(session, now, rec, ego_id)
            phase = loop.step(now)
            _record_ego(session, ego_id, segment_map, phase, label, now, rec)
            if (automated and phase != Phase.NOMINAL) != watching:
                watching = _watch(session, ego_id, not watching, rec)
        elif watching:
            watching = _watch(session, ego_id, False, rec)
        if fleet is not None:
            fleet.step(now)
        if timetable is not None:
            for vid in timetable.step(now):
                gone(vid)
        remaining = session.remaining()
        if now >= next_beat - 1e-9:
            next_beat += HEARTBEAT_PERIOD
            log.info("t=%.1f s: %d vehicles running or to come", now, remaining)
        if remaining == 0 and not (timetable is not None and timetable.pending):
            break
        if on_step is not None and on_step(now):
            break
    rec.clearance.pause()
    rec.end_time = session.time


def _watch(session: SumoSession, ego_id: str, on: bool, rec: RunRecord) -> bool:
    """Start or stop the geometric safety check (SUMO's context subscriptions around the ego)."""
    if on:
        session.watch_around(ego_id, SAFETY_RADIUS)
    else:
        session.unwatch_around(ego_id)
        rec.clearance.pause()
    return on


def check_clearance(session: SumoSession, now: float, rec: RunRecord,
                     ego_id: str = EGO_ID) -> None:  # fmt: skip
    """The ego's distance to every road user around it (vehicles, obstacles, persons), from
    their footprints (shapely), as of this step."""
    started = time.perf_counter()
    ego, others, rows = session.around(ego_id)
    if ego is None:  # SUMO lists the ego in its own context; should it not
        st = session.state(ego_id)
        ego = (st.x, st.y, st.angle, st.length, st.width)
    rec.clearance.update(now, ego, others, rows)
    rec.safety_s += time.perf_counter() - started


def _event(now: float, kind: str, details: str = "") -> Event:
    return Event(round(now, 3), kind, details)


def _sample_edges(session: SumoSession, edges: Sequence[str], now: float, rec: RunRecord) -> None:
    for edge in edges:
        for vid in session.on_edge(edge):
            rec.passed_obstacle_edges.add(vid)
            st = session.state(vid)
            rec.edge_samples.append((round(now, 3), vid, st.lane, st.pos, st.speed))


def _record_ego(session, ego_id: str, segment_map, phase: Phase, label, now: float,
                rec: RunRecord) -> None:  # fmt: skip
    st = session.observed(ego_id)  # as of the step (the commands of this one show in the next)
    cx, cy = st.centre
    segment = st.lane if st.lane in segment_map.segments else ""
    rec.trajectory.append((
        round(now, 3), round(cx, 3), round(cy, 3), round(st.yaw, 4), round(st.speed, 3),
        st.lane, round(st.pos, 3), segment, phase.value, phase == Phase.EXECUTING,
        label(st.lane) if segment else "",
    ))  # fmt: skip
