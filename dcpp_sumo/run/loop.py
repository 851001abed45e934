"""The simulation loop of one run: :class:`RunRecord` and :func:`simulate`."""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from dcpp_sumo.cosim import clearance
from dcpp_sumo.cosim.assistance import AssistanceLoop, Phase
from dcpp_sumo.cosim.ego import AutomatedEgo
from dcpp_sumo.cosim.fleet import Fleet
from dcpp_sumo.cosim.scene import SceneRecorder
from dcpp_sumo.cosim.session import SumoSession
from dcpp_sumo.dcpp import oncoming
from dcpp_sumo.errors import InputError
from dcpp_sumo.events import Event, EventKind
from dcpp_sumo.ids import DEFAULT_EGO_ID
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
WATCH_RADIUS = 60.0
"""While the ego drives its manoeuvre, SUMO collects the road users within this distance [m] of
it each step (else within SAFETY_RADIUS: no query of its reads a wider watch then, and SUMO
collects it inside every step): the safety check takes those within SAFETY_RADIUS, and its radius
queries (the gap checks of its manoeuvre: at most 8 m + its stopping distance + 20 m, below
this up to 17 m/s; the drivers it keeps in their lanes) look only at them, not every vehicle."""
TRAJECTORY_COLUMNS = (
    "time", "x", "y", "yaw", "speed", "lane", "pos", "segment", "phase", "assisted",
    "odd_parameter",
)  # fmt: skip
EDGE_COLUMNS = ("time", "vehicle", "lane", "pos", "speed")
STATUS_PERIOD = 1.0
"""How often [s, simulated] the run's process updates the vehicles running and the phase."""
PHASES = tuple(Phase)
"""The ego's phases, indexed as the progress reports them."""
PAUSE_ENV = "DCPP_SUMO_PAUSE"
"""``<t>:<path>`` (tests and debugging, docs/runs.md): when the simulation reaches ``t``
[s, simulated], the run opens the named pipe ``path`` for reading and waits until its writer
closes it (opening the pipe for writing returns once a run stands there)."""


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
    sumo_step_s: float = 0.0  # wall-clock time [s] inside SUMO's steps (the rest is ours)
    scene: SceneRecorder | None = None  # the vehicles around the obstacles (fcd.parquet)


def _parameter_labels(segment_map: SegmentMap, scenario: Scenario):
    """(lane, pos [m], yaw [rad]) → the O+ parameter(s) the ego uses there ("" on nominal
    lanes): the lane's area parameters, and ``opposite_lane`` where it is an oncoming one
    (:func:`dcpp_sumo.dcpp.oncoming.is_oncoming`)."""
    cache: dict[str, frozenset[str]] = {}
    params = set(scenario.odd.parameters)
    against = oncoming.lane_test(segment_map)

    def label(lane: str, pos: float, yaw: float) -> str:
        if lane not in cache:
            seg = segment_map.segments.get(lane)
            cache[lane] = frozenset(seg.attributes & params) if seg is not None else frozenset()
        found = cache[lane]
        if against(lane, pos, yaw):
            found = found | {"opposite_lane"}
        return "+".join(sorted(found))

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
    run = _Steps(session, scenario, loop, ego, segment_map, automated, rec, clock, fleet,
                 timetable)  # fmt: skip
    now = session.time  # (it changes only with a step)
    while now < scenario.simulation.end - 1e-9:
        now, remaining = run.step()
        if remaining == 0 and not (timetable is not None and timetable.pending):
            break
        if on_step is not None and on_step(now):
            break
    rec.clearance.pause()
    rec.end_time = session.time


@dataclass
class _Steps:
    """One run's simulation loop, a step at a time: what each step asks of SUMO and records,
    and the state kept between steps (the obstacles standing, the next sample, heartbeat and
    status times, whether the geometric safety check is on, the pending pause)."""

    session: SumoSession
    scenario: Scenario
    loop: AssistanceLoop
    ego: AutomatedEgo
    segment_map: SegmentMap
    automated: bool
    rec: RunRecord
    clock: Any
    fleet: Fleet | None
    timetable: ObstacleTimetable | None

    def __post_init__(self) -> None:
        obstacles = self.scenario.obstacles
        self.obstacle_ids = {o.id for o in obstacles}
        self.obstacle_lane = {o.id: o.lane for o in obstacles}
        self.placed = {o.id: f"on {o.lane} at {o.pos:g} m" for o in obstacles}
        self.standing: set[str] = set()  # obstacles in the network whose stop is not over
        self.obstacle_edges = sorted({o.edge for o in obstacles})
        self.obstacle_lanes = sorted({o.lane for o in obstacles})
        self.label = _parameter_labels(self.segment_map, self.scenario)
        self.ego_id = self.ego.vid
        self.next_sample, self.next_beat, self.next_status = 0.0, HEARTBEAT_PERIOD, 0.0
        self.watching = 0.0  # [m] SUMO's watch around the assisted ego (0: the check is off)
        self.pause = _pause_at(os.environ.get(PAUSE_ENV, ""))

    def step(self) -> tuple[float, int]:
        """One SUMO step and everything after it: (the simulated time [s], the vehicles
        running or to come)."""
        now = self._advance()
        self._count_emergency_brakes()
        self._departed(now)
        self._arrived(now)
        self._sample(now)
        self._drive_ego(now)
        if self.fleet is not None:
            self.fleet.step(now)
        if self.timetable is not None:
            for vid in self.timetable.step(now):
                self._gone(vid, now)
        if self.pause is not None and now >= self.pause[0] - 1e-9:
            _wait_at(self.pause[1], now)
            self.pause = None
        remaining = self.session.remaining()
        if now >= self.next_beat - 1e-9:
            self.next_beat += HEARTBEAT_PERIOD
            log.info("t=%.1f s: %d vehicles running or to come", now, remaining)
        return now, remaining

    def _advance(self) -> float:
        """SUMO's step (timed), the scene's sample and the progress in ``clock``."""
        session, rec, clock = self.session, self.rec, self.clock
        stepped = time.perf_counter()
        session.step()
        rec.sumo_step_s += time.perf_counter() - stepped
        now = session.time
        if rec.scene is not None:
            rec.scene.sample(session, now)
        if clock is not None:
            clock[0] = now
            if now >= self.next_status - 1e-9:
                self.next_status = now + STATUS_PERIOD
                clock[1], clock[2] = session.running(), PHASES.index(self.loop.phase)
        return now

    def _count_emergency_brakes(self) -> None:
        for vid in self.session.emergency_brakes():
            if vid == self.ego_id:
                self.rec.ego_emergency_brakes += 1
            elif vid not in self.obstacle_ids:
                self.rec.emergency_brakes.add(vid)

    def _departed(self, now: float) -> None:
        """The vehicles that entered the network in this step: the ego, obstacles, traffic."""
        session, fleet = self.session, self.fleet
        for vid in session.departed():
            if vid == self.ego_id:
                session.follow(vid)  # its state every step without a call per value
                if self.automated:
                    self.ego.restrict_to_nominal()
            elif vid in self.obstacle_ids:
                session.follow(vid)
                self.standing.add(vid)
                if self.timetable is not None:
                    self.timetable.placed(vid, now)
                self.loop.events.append(
                    _event(now, EventKind.OBSTACLE_PLACED, vehicles=(vid,), note=self.placed[vid])
                )
                if fleet is not None:
                    fleet.obstacle_placed(vid, self.obstacle_lane[vid])
            elif fleet is not None:
                fleet.departed(vid, now)

    def _arrived(self, now: float) -> None:
        """The vehicles that left the network in this step."""
        for vid in self.session.arrived():
            if vid == self.ego_id:
                self.rec.ego_arrived = now
                self.loop.events.append(_event(now, EventKind.ARRIVED))
            elif vid in self.standing:  # it left before its time was over
                if self.timetable is not None:
                    self.timetable.forget(vid)
                self._gone(vid, now)
            elif self.fleet is not None and vid not in self.obstacle_ids:
                self.fleet.arrived(vid, now)

    def _gone(self, vid: str, now: float) -> None:
        """Obstacle ``vid``'s stop is over: from now on it is traffic like any other (it
        drives off to the end of its edge and may queue there)."""
        self.standing.discard(vid)
        self.loop.events.append(_event(now, EventKind.OBSTACLE_REMOVED, vehicles=(vid,)))
        self.ego.obstacle_ids = [o for o in self.ego.obstacle_ids if o != vid]
        if self.fleet is not None:
            self.fleet.obstacle_removed(vid)

    def _sample(self, now: float) -> None:
        """The vehicles on the obstacles' edges (every :data:`EDGE_SAMPLE_PERIOD`) and the
        longest queue on their lanes."""
        if now >= self.next_sample - 1e-9:
            self.next_sample = now + EDGE_SAMPLE_PERIOD
            _sample_edges(self.session, self.obstacle_edges, now, self.rec)
        for lane in self.obstacle_lanes:
            self.rec.max_queue = max(self.rec.max_queue, self.session.halting(lane))

    def _drive_ego(self, now: float) -> None:
        """The ego's assistance loop, its trajectory row, and the geometric safety check on
        while it is assisted (automated runs) and off once it is not or has arrived."""
        session, rec, ego_id = self.session, self.rec, self.ego_id
        if rec.ego_arrived is None and session.observed(ego_id) is not None:
            if self.watching:
                check_clearance(session, now, rec, ego_id)
            phase = self.loop.step(now)
            _record_ego(session, ego_id, self.segment_map, phase, self.label, now, rec)
            reach = 0.0
            if self.automated and phase != Phase.NOMINAL:  # its manoeuvre's gap checks read it
                reach = WATCH_RADIUS if phase == Phase.EXECUTING else SAFETY_RADIUS
            if reach != self.watching:
                self.watching = _watch(session, ego_id, self.watching, reach, rec)
        elif self.watching:
            self.watching = _watch(session, ego_id, self.watching, 0.0, rec)


def _pause_at(value: str) -> tuple[float, str] | None:
    """The time [s] and pipe of :data:`PAUSE_ENV`'s value (None: no pause)."""
    if not value:
        return None
    at, _, path = value.partition(":")
    try:
        return float(at), path
    except ValueError:
        raise InputError(f"{PAUSE_ENV}: {value!r} is not <simulated s>:<named pipe>") from None


def _wait_at(path: str, now: float) -> None:
    """Wait at the pause until the writer of the named pipe ``path`` closes it."""
    log.info("t=%.1f s: paused until %s is closed by its writer", now, path)
    with open(path, "rb") as gate:
        gate.read()


def _watch(session: SumoSession, ego_id: str, before: float, reach: float,
           rec: RunRecord) -> float:  # fmt: skip
    """SUMO's context subscriptions around the ego from radius ``before`` to ``reach`` [m]
    (0: none): the geometric safety check starts, goes on or stops; returns ``reach``."""
    if before:
        session.unwatch_around(ego_id)
        if not reach:
            rec.clearance.pause()
    if reach:
        session.watch_around(ego_id, reach)
    return reach


def check_clearance(session: SumoSession, now: float, rec: RunRecord,
                     ego_id: str = DEFAULT_EGO_ID) -> None:  # fmt: skip
    """The ego's distance to every road user around it (vehicles, obstacles, persons), from
    their footprints (shapely), as of this step."""
    started = time.perf_counter()
    ego, others, rows = session.around(ego_id, SAFETY_RADIUS)
    if ego is None:  # SUMO lists the ego in its own context; should it not
        st = session.state(ego_id)
        ego = (st.x, st.y, st.angle, st.length, st.width)
    rec.clearance.update(now, ego, others, rows)
    rec.safety_s += time.perf_counter() - started


def _event(now: float, kind: EventKind, **fields: Any) -> Event:
    return Event(round(now, 3), kind, **fields)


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
        label(st.lane, st.pos, st.yaw) if segment else "",
    ))  # fmt: skip
