"""Runs: one scenario with one strategy in real SUMO, each in its own process, and paired runs.

:func:`run_strategy` simulates in the calling process and writes a run folder's contents
(``docs/runs.md``); :func:`run_isolated` does it in a fresh process (libsumo is one simulation
per process, OMPL takes one seed per process, and a crash in either must only end that run)
and renames the folder into place when complete, or records the failure. :func:`run_paired`
runs several strategies of a scenario with the same seed and demand and writes ``paired.json``.
"""

from __future__ import annotations

import contextlib
import faulthandler
import functools
import logging
import math
import multiprocessing
import os
import platform
import shutil
import signal
import subprocess
import sys
import threading
import time
import traceback
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from dcpp_sumo import __version__, resources
from dcpp_sumo.cosim import clearance
from dcpp_sumo.cosim.assistance import AssistanceLoop, Event, Mode, Phase
from dcpp_sumo.cosim.ego import AV_CLASS, AutomatedEgo, open_nominal_lanes
from dcpp_sumo.cosim.fleet import Fleet, fleet_event_rows, fleet_summary, queue_behind
from dcpp_sumo.cosim.scene import COLUMNS as SCENE_COLUMNS
from dcpp_sumo.cosim.scene import SceneRecorder
from dcpp_sumo.cosim.session import EGO_ID, SumoSession, sumo_command
from dcpp_sumo.dcpp.drivable import calculate_drivable_area, default_width, update_map
from dcpp_sumo.errors import DcppError, ToolError
from dcpp_sumo.fileio import atomic_dir, write_json, write_text
from dcpp_sumo.network.netconvert import sumo_binary
from dcpp_sumo.network.prepare import has_opposites, prepared_net
from dcpp_sumo.network.segments import SegmentMap, load_segment_map
from dcpp_sumo.operators import remote_operator as ro
from dcpp_sumo.operators.control_centre import REQUEST_COLUMNS, ControlCentre, Link
from dcpp_sumo.run import demand
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run.strategies import Strategy
from dcpp_sumo.run.strategies import plan as strategy_plan
from dcpp_sumo.study.scenario import UNTIL_END, Scenario, parse_scenario

log = logging.getLogger(__name__)


AV_TYPE, HUMAN_TYPE = "ego_av", "ego_human"
OBSTACLE_COLOURS = {
    "parked_vehicle": (255, 160, 0, 255),
    "breakdown": (255, 60, 0, 255),
    "construction": (255, 220, 0, 255),
}
"""Obstacle kind (``scenario.OBSTACLE_KINDS``) → colour in sumo-gui; every kind is a standing
vehicle of the obstacle's size on its lane (SUMO's drivers treat it as a stopped vehicle)."""
AV_STANDING_GAP = 12.0
"""The automated ego stops this far [m] behind a standing vehicle: room to manoeuvre."""
EDGE_SAMPLE_PERIOD = 1.0
"""Vehicles on the obstacles' edges are sampled every this many seconds (blocked_edge.parquet)."""
SSM_OPTIONS = ["--device.ssm.measures", "TTC DRAC PET", "--device.ssm.thresholds", "3.0 3.0 2.0"]
HEARTBEAT_PERIOD = 60.0
"""run.log gets a line every this many simulated seconds (where a crashed run had got to)."""
SAFETY_RADIUS = 30.0
"""While the ego is assisted, road users within this distance [m] of it (SUMO's position: the
front bumper) enter the geometric safety check (every overlap is within it: a bus overlapping
the ego has its front within the two lengths)."""
REPLAY_PREFIX = "replay-"
"""``sumo -c sumo.sumocfg`` writes its outputs with this prefix (the run's own stay intact)."""
TRAJECTORY_COLUMNS = (
    "time", "x", "y", "yaw", "speed", "lane", "pos", "segment", "phase", "assisted",
    "odd_parameter",
)  # fmt: skip
EDGE_COLUMNS = ("time", "vehicle", "lane", "pos", "speed")
CACHE_ROOT = Path(os.environ.get("DCPP_SUMO_CACHE", Path.home() / ".cache" / "dcpp_sumo"))
"""Where prepared nets and generated demand are kept (``$DCPP_SUMO_CACHE`` to move it)."""
CACHE = CACHE_ROOT / "prepared"
"""Prepared nets (with opposite lanes) are cached here by content hash."""
DEMAND_CACHE = CACHE_ROOT / "demand"
"""Generated random trips, by net content, options, seed and class (shared by paired runs)."""
SEGMENT_CACHE = CACHE_ROOT / "segments"
"""Segment maps, by the content of the net and additional files and the code that builds them
(``segments.load_segment_map``)."""


# --- setting up --------------------------------------------------------------------------------


def net_for(scenario: Scenario) -> Path:
    """The net SUMO loads: the scenario's, prepared with opposite lanes when asked."""
    net = scenario.network.net
    return prepared_net(net, CACHE) if scenario.network.prepare else net


def _demand_files(scenario: Scenario, net: Path, folder: Path) -> list[Path]:
    files = list(scenario.demand.route_files)
    if scenario.demand.random_trips is not None:
        out = folder / runs.DEMAND_ROUTES
        seed = scenario.simulation.seed
        demand.random_trips(
            net, scenario.demand.random_trips, seed, out, scenario.odd.vehicle_class,
            cache=DEMAND_CACHE,
        )  # fmt: skip
        files.append(out)
    return files


def _edgedata_file(folder: Path) -> Path:
    path = folder / runs.EDGEDATA_ADDITIONAL
    write_text(
        path,
        f'<additional>\n    <edgeData id="edgedata" file="{runs.EDGEDATA}" period="60" '
        'excludeEmpty="true"/>\n</additional>\n',
    )
    return path


def ssm_vehicles(scenario: Scenario, plan: Strategy, routes: Sequence[Path],
                 opposites: bool) -> list[str]:  # fmt: skip
    """The vehicles that carry SUMO's SSM device.

    SUMO 1.28's SSM device crashes SUMO (signal 11) when the vehicle carrying it overtakes
    through the oncoming lane and its look-ahead reaches an edge without an opposite lane
    (docs/runs.md, "SUMO crashes"). So on a net with opposite lanes (``opposites``) only the
    automated ego carries it: SUMO never drives it into the oncoming lane itself
    (``lcOpposite`` 0; ``moveToXY`` maps it onto that lane as onto any other). Elsewhere the
    ego and every vehicle whose route uses an obstacle's edge carry it.
    """
    if opposites:
        return [scenario.ego.id] if plan.automated else []
    edges = {o.edge for o in scenario.obstacles}
    return [scenario.ego.id, *demand.vehicles_using(routes, edges)]


def _command(scenario: Scenario, net: Path, routes: list[Path], folder: Path,
             ssm: Sequence[str]) -> list[str]:  # fmt: skip
    sim = scenario.simulation
    additional = [*scenario.network.additional, _edgedata_file(folder)]
    cmd = sumo_command(net, routes, additional, sim.seed, sim.step_length, sim.end, folder)
    cmd += ["--scale", f"{scenario.demand.scale:g}", "--tripinfo-output.write-unfinished", "true"]
    if ssm:
        cmd += ["--device.ssm.explicit", ",".join(ssm)]
        cmd += ["--device.ssm.file", str(folder / runs.SSM), *SSM_OPTIONS]
    return [*cmd, "--log", str(folder / runs.SUMO_LOG)]


def _types(scenario: Scenario, segment_map: SegmentMap) -> dict[str, dict[str, Any]]:
    """Vehicle type id → the parameters the run gives it (copied from SUMO's default type)."""
    vt = scenario.ego.vtype
    size = {"length": vt.length, "width": vt.width, "max_speed": vt.max_speed,
            "accel": vt.accel, "decel": vt.decel}  # fmt: skip
    types = {
        HUMAN_TYPE: {**size, "color": (40, 120, 255, 255)},
        AV_TYPE: {**size, "min_gap": AV_STANDING_GAP, "vclass": AV_CLASS,
                  "color": (255, 0, 255, 255)},
    }  # fmt: skip
    for o in scenario.obstacles:
        width = o.width if o.width is not None else default_width(segment_map[o.lane].width)
        types[f"obstacle_{o.id}"] = {"length": o.length, "width": width,
                                     "color": OBSTACLE_COLOURS[o.kind]}  # fmt: skip
    return types


TYPE_ATTRIBUTES = {"length": "length", "width": "width", "max_speed": "maxSpeed",
                   "accel": "accel", "decel": "decel", "min_gap": "minGap", "vclass": "vClass",
                   "color": "color"}  # fmt: skip
"""A :func:`_types` parameter → its ``<vType>`` attribute."""


def _vtype(type_id: str, params: Mapping[str, Any], **extra: str) -> ET.Element:
    attrs = {"id": type_id}
    for key, value in params.items():
        if isinstance(value, tuple):
            value = ",".join(str(v) for v in value)
        attrs[TYPE_ATTRIBUTES.get(key, key)] = value if isinstance(value, str) else f"{value:g}"
    return ET.Element("vType", {**attrs, **extra})


def replay_routes(scenario: Scenario, plan: Strategy, types: Mapping[str, Mapping[str, Any]],
                  route: Sequence[str]) -> str:  # fmt: skip
    """``replay.rou.xml``: what the run adds through libsumo, as plain SUMO input: the ego's
    and the obstacles' types, the obstacles (inserted where and when the run inserts them,
    with their stops) and the ego on its route. The automated ego gets the ODD profile's
    vehicle class (the permissions of its own class are set through libsumo) and keeps
    ``lcOpposite="0"``; nobody drives it (it waits where the run's ego would be assisted)."""
    root = ET.Element("routes")
    root.append(ET.Comment(" written by dcpp_sumo for sumo.sumocfg (docs/runs.md) "))
    vtype = AV_TYPE if plan.automated else HUMAN_TYPE
    ego_type = dict(types[vtype])
    extra = {}
    if plan.automated:
        ego_type["vclass"] = scenario.odd.vehicle_class
        extra["lcOpposite"] = "0"
    root.append(_vtype(vtype, ego_type, **extra))
    vehicles = []
    ego = ET.Element("vehicle", {"id": scenario.ego.id, "type": vtype,
                                 "depart": f"{scenario.ego.depart:g}",
                                 "departLane": str(scenario.ego.depart_lane)})  # fmt: skip
    ET.SubElement(ego, "route", {"edges": " ".join(route)})
    vehicles.append((scenario.ego.depart, ego))
    for o in scenario.obstacles if plan.obstacles else ():
        root.append(_vtype(f"obstacle_{o.id}", types[f"obstacle_{o.id}"]))
        duration = scenario.simulation.end + 1.0 if o.duration == UNTIL_END else o.duration
        car = ET.Element("vehicle", {"id": o.id, "type": f"obstacle_{o.id}",
                                     "depart": f"{o.begin:g}",
                                     "departPos": f"{max(o.pos - 0.5, o.length):g}",
                                     "departLane": str(o.lane_index)})  # fmt: skip
        ET.SubElement(car, "route", {"edges": o.edge})
        ET.SubElement(car, "stop", {"lane": o.lane, "endPos": f"{o.pos:g}",
                                    "duration": f"{duration:g}"})  # fmt: skip
        vehicles.append((o.begin, car))
    for _, element in sorted(vehicles, key=lambda v: v[0]):  # SUMO wants them by departure
        root.append(element)
    ET.indent(root, space="    ")
    return ET.tostring(root, encoding="unicode") + "\n"


STRING_PATHS = ("device.ssm.file",)
"""Options that name files but that SUMO's ``--save-configuration.relative`` leaves alone."""


def write_replay_config(cmd: Sequence[str], folder: Path) -> Path | None:
    """``sumo.sumocfg``: SUMO's own configuration of the run's command line ``cmd`` (SUMO
    writes it: ``--save-configuration``, paths relative to the folder) with ``replay.rou.xml``
    added to the route files and the outputs prefixed ``replay-``. None (and a warning) when
    SUMO cannot write it: the run goes on without."""
    return ReplayConfig(cmd, folder).finish()


class ReplayConfig:
    """:func:`write_replay_config` in two halves: SUMO starts writing the file at once, in a
    process of its own (a run starts its simulation meanwhile: SUMO does not read the files
    it names), and :meth:`finish` waits for it and completes it. :meth:`cancel` (a run that
    failed before) removes what it wrote."""

    def __init__(self, cmd: Sequence[str], folder: Path) -> None:
        args = list(cmd[1:])
        extra = str((folder / runs.REPLAY_ROUTES).resolve())
        if "-r" in args:
            args[args.index("-r") + 1] += f",{extra}"
        else:
            args += ["-r", extra]
        self.out = (folder / runs.SUMO_CONFIG).resolve()
        args += ["--output-prefix", REPLAY_PREFIX, "--save-configuration", str(self.out),
                 "--save-configuration.relative", "true"]  # fmt: skip
        self.done = False
        self.error: Exception | None = None
        self.proc: subprocess.Popen | None = None
        try:
            command = [str(sumo_binary("sumo")), *args]
            self.proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                         text=True)  # fmt: skip
        except (DcppError, OSError) as exc:
            self.error = exc

    def finish(self) -> Path | None:
        """The finished ``sumo.sumocfg``; None (and a warning) when SUMO could not write it."""
        self.done = True
        try:
            if self.error is not None:
                raise self.error
            assert self.proc is not None
            stdout, stderr = self.proc.communicate()
            if self.proc.returncode != 0:
                tail = " | ".join((stderr or stdout).strip().splitlines()[-3:])
                raise ToolError(f"sumo --save-configuration failed (exit "
                                f"{self.proc.returncode}): {tail}")  # fmt: skip
            tree = ET.parse(self.out)
            for element in tree.getroot().iter():
                if element.tag in STRING_PATHS and element.get("value"):  # SUMO left them so
                    path = Path(element.get("value")).resolve()
                    element.set("value", os.path.relpath(path, self.out.parent))
            tree.write(self.out, encoding="UTF-8", xml_declaration=True)
        except (DcppError, OSError, ET.ParseError) as exc:
            log.warning("no %s: %s", runs.SUMO_CONFIG, exc)
            return None
        return self.out

    def cancel(self) -> None:
        """Unless finished: wait for SUMO and remove the file (the run never got to it)."""
        if self.done:
            return
        self.done = True
        if self.proc is not None:
            self.proc.communicate()
        self.out.unlink(missing_ok=True)


def _add_types(session: SumoSession, types: Mapping[str, Mapping[str, Any]]) -> None:
    for type_id, params in types.items():
        session.add_type(type_id, **params)


def _place_obstacles(session: SumoSession, scenario: Scenario) -> None:
    """Each obstacle is a vehicle inserted at its stop at ``begin``, standing ``duration``."""
    for o in scenario.obstacles:
        duration = scenario.simulation.end + 1.0 if o.duration == UNTIL_END else o.duration
        session.add_vehicle(o.id, [o.edge], depart=o.begin, vtype=f"obstacle_{o.id}",
                            depart_pos=f"{max(o.pos - 0.5, o.length):g}",
                            depart_lane=str(o.lane_index))  # fmt: skip
        session.park(o.id, o.lane, o.pos, duration)


def _ego_route(session: SumoSession, scenario: Scenario, vtype: str) -> list[str]:
    ego = scenario.ego
    if ego.route is not None:
        return list(ego.route)
    route = session.find_route(ego.from_edge, ego.to_edge, vtype)
    if not route:
        raise DcppError(f"ego: SUMO finds no route from {ego.from_edge} to {ego.to_edge}")
    return route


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


def _simulate(session: SumoSession, scenario: Scenario, loop: AssistanceLoop, ego: AutomatedEgo,
              segment_map: SegmentMap, automated: bool, rec: RunRecord,
              clock: Any = None, fleet: Fleet | None = None) -> None:  # fmt: skip
    """The simulation loop. ``clock`` (a shared array, when given) holds the simulated time [s]
    of the last completed step, the vehicles running and the index of the ego's phase in
    :data:`PHASES`: the parent process shows them as progress and reads the time when SUMO
    crashes. ``fleet``: the automated vehicles besides the ego (told of departures, arrivals
    and obstacles, and stepped after the ego)."""
    sim = scenario.simulation
    obstacle_ids = {o.id for o in scenario.obstacles}
    obstacle_lane = {o.id: o.lane for o in scenario.obstacles}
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
                loop.events.append(_event(now, "obstacle_placed", vid))
                if fleet is not None:
                    fleet.obstacle_placed(vid, obstacle_lane[vid])
            elif fleet is not None:
                fleet.departed(vid)
        for vid in session.arrived():
            if vid == ego_id:
                rec.ego_arrived = now
                loop.events.append(_event(now, "arrived"))
            elif vid in obstacle_ids:
                loop.events.append(_event(now, "obstacle_removed", vid))
                if fleet is not None:
                    fleet.obstacle_removed(vid)
            elif fleet is not None:
                fleet.arrived(vid, now)
        if now >= next_sample - 1e-9:
            next_sample = now + EDGE_SAMPLE_PERIOD
            _sample_edges(session, obstacle_edges, now, rec)
        for lane in obstacle_lanes:
            rec.max_queue = max(rec.max_queue, session.halting(lane))
        if rec.ego_arrived is None and session.observed(ego_id) is not None:
            if watching:
                _check_clearance(session, now, rec, ego_id)
            phase = loop.step(now)
            _record_ego(session, ego_id, segment_map, phase, label, now, rec)
            if (automated and phase != Phase.NOMINAL) != watching:
                watching = _watch(session, ego_id, not watching, rec)
        elif watching:
            watching = _watch(session, ego_id, False, rec)
        if fleet is not None:
            fleet.step(now)
        remaining = session.remaining()
        if now >= next_beat - 1e-9:
            next_beat += HEARTBEAT_PERIOD
            log.info("t=%.1f s: %d vehicles running or to come", now, remaining)
        if remaining == 0:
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


def _check_clearance(session: SumoSession, now: float, rec: RunRecord,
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


# --- the summary ---------------------------------------------------------------------------


def _first(events, kind: str, after: float = -math.inf) -> float | None:
    return next((e.time for e in events if e.kind == kind and e.time >= after), None)


def _spans(events, start: str, end: str, until: float) -> float:
    """Total time [s] between each ``start`` event and the next ``end`` (or ``until``)."""
    total, opened = 0.0, None
    for e in events:
        if e.kind == start and opened is None:
            opened = e.time
        elif e.kind in end.split("|") and opened is not None:
            total, opened = total + e.time - opened, None
    return total + (until - opened if opened is not None else 0.0)


def main_blockage(events, min_s: float) -> float | None:
    """Time [s] of the first ``blocked`` episode that counts: it lasted ``min_s`` [s] (the
    assistance's ``blocked_time``), led to a request or a reroute, or lasted to the end.
    Shorter episodes (a moment in a queue, creeping behind the obstacle) do not count."""
    opened = None
    for e in events:
        if e.kind == "blocked":
            opened = e.time
        elif opened is not None and e.kind == "cleared":
            if e.time - opened >= min_s:
                return opened
            opened = None
        elif opened is not None and e.kind in ("assistance_requested", "rerouted",
                                                "reroute_failed"):  # fmt: skip
            return opened
    return opened


def ego_summary(events, rounds, completed, mode: Mode, end: float, moved_at=None,
                min_blocked: float = 0.0) -> dict[str, Any]:  # fmt: skip
    """The ego's status and timings [s] from the event timeline, and the ODD modifications of
    the candidates it drove to the end (pure). ``moved_at(t)``: when the ego first moved
    after ``t`` [s] (None: never), from its trajectory; ``blocked_s`` is the standstill. The
    timings start at the :func:`main_blockage` (episodes shorter than ``min_blocked`` [s] that
    cleared by themselves are ignored)."""
    blocked = main_blockage(events, min_blocked)
    if blocked is not None:
        events = [e for e in events if e.time >= blocked]
    resumed = _first(events, "resumed")
    cleared = _first(events, "cleared")
    rerouted = _first(events, "rerouted")
    done = [t for t in (resumed, cleared, rerouted) if t is not None]
    if blocked is None:
        status = "no_assistance_needed"
    elif resumed is not None or rerouted is not None:
        status = "resolved"
    elif cleared is not None:
        status = "cleared"
    elif mode == Mode.ASSIST and any(e.kind == "mrm" for e in events):
        status = "mrm"
    else:
        status = "unresolved"
    requested = _first(events, "assistance_requested")
    return {
        "status": status,
        "blocked_at": blocked,
        "blocked_s": 0.0 if blocked is None else round(_standstill(blocked, moved_at, end), 3),
        "detection_s": None if None in (requested, blocked) else round(requested - blocked, 3),
        "planning_ms": round(sum(r.timing_ms.get("total", 0.0) for r in rounds), 3),
        "operator_s": round(_spans(events, "candidates_ready", "operator_decision", end), 3),
        "execution_s": round(_spans(events, "executing", "resumed|mrm", end), 3),
        "resolution_s": round(min(done) - blocked, 3) if blocked is not None and done else None,
        "rounds": len(rounds),
        "rejections": sum(
            1 for e in events if e.kind == "operator_decision" and e.details == "reject"
        ),
        "invalid": sum(1 for e in events if e.kind == "invalid"),
        "mrm": sum(1 for e in events if e.kind == "mrm"),
        "odd_modifications": [
            {"parameter": m.parameter, "length_m": m.length_m, "count": m.count}
            for c in completed
            for m in c.odd_modifications
        ],
    }


def _standstill(blocked: float, moved_at, end: float) -> float:
    moved = moved_at(blocked) if moved_at is not None else None
    return (moved if moved is not None else end) - blocked


def _moved_at(trajectory: Sequence[tuple]):
    """``t`` → the first time [s] at or after ``t`` the ego drove faster than 0.5 m/s."""
    speed_at = TRAJECTORY_COLUMNS.index("speed")

    def moved_at(t: float) -> float | None:
        return next((row[0] for row in trajectory if row[0] >= t and row[speed_at] > 0.5), None)

    return moved_at


def sumo_ego_collisions(collisions: Iterable[Mapping[str, Any]],
                        ego_id: str = EGO_ID) -> list[tuple[float, str]]:  # fmt: skip
    """``(time [s], the other party)`` of each record of SUMO's collision output
    (``runs.collision_records``) that involves the ego (SUMO id ``ego_id``)."""
    return [
        (float(c["time"]), c["victim"] if c["collider"] == ego_id else c["collider"])
        for c in collisions
        if ego_id in (c["collider"], c["victim"])
    ]


def _column_sum(values: Sequence[float]) -> float:
    """The sum of a float column as pandas takes it (NaN left out; numpy's pairwise sum)."""
    return float(np.nansum(np.asarray(values, dtype=float)))


def _column_mean(values: Sequence[float]) -> float:
    """The mean of a float column as pandas takes it (NaN left out)."""
    column = np.asarray(values, dtype=float)
    return float(np.nansum(column) / np.count_nonzero(~np.isnan(column)))


def traffic_summary(tripinfo: Sequence[Mapping[str, Any]], exclude: set[str], rec: RunRecord,
                    stats: Mapping, collisions: Sequence[Mapping[str, Any]],
                    ego_contacts: Sequence[clearance.Contact]) -> dict:  # fmt: skip
    """Network-wide figures of everybody but the ego and the obstacles (SUMO's outputs);
    ``tripinfo``: the trips (``runs.tripinfo_records``); ``collisions``: the records of SUMO's
    collision output (every collision, the ego's included); ``ego_contacts``: the ego's
    distinct contacts (:func:`clearance.merge_contacts`). Sums and means are pandas' of the
    same columns (so read through a frame they agree to the last bit)."""
    others = [trip for trip in tripinfo if trip["id"] not in exclude]
    through = [trip for trip in others if trip["id"] in rec.passed_obstacle_edges]
    loss = [trip["timeLoss"] for trip in others]
    return {
        "vehicles": len(others),
        "arrived": sum(1 for trip in others if trip["arrived"]),
        "time_loss_s": round(_column_sum(loss), 3),
        "mean_time_loss_s": round(_column_mean(loss), 3) if others else 0.0,
        "obstacle_edge_vehicles": len(through),
        "obstacle_edge_time_loss_s": round(_column_sum([t["timeLoss"] for t in through]), 3),
        "max_queue_vehicles": rec.max_queue,
        "teleports": int(stats.get("teleports.total", 0)),
        "collisions": len(collisions),
        "ego_collisions": sum(c.counted for c in ego_contacts),
        "ego_overlaps": sum("geometric" in c.seen_by for c in ego_contacts),
        "emergency_brakes": len(rec.emergency_brakes),
        "ego_emergency_brakes": rec.ego_emergency_brakes,
    }


# --- one run -------------------------------------------------------------------------------


def versions() -> dict[str, str]:
    """Versions of dcpp_sumo, Python and the libraries a run depends on."""
    out = {"dcpp_sumo": __version__, "python": platform.python_version()}
    for dist in ("eclipse-sumo", "libsumo", "ompl", "numpy", "networkx", "shapely", "pandas",
                 "pyarrow", "scipy", "lanelet2"):  # fmt: skip
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return out


def git_commit() -> str | None:
    """The commit of the dcpp_sumo checkout (None when not run from one: an installed package
    never reports the commit of a repository it happens to sit in)."""
    root = resources.source_checkout()
    if root is None:
        return None
    try:
        proc = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=10, check=False)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return proc.stdout.strip() or None if proc.returncode == 0 else None


def manifest(scenario: Scenario, strategy: str, command: Sequence[str]) -> dict[str, Any]:
    return {
        "schema": 1,
        "strategy": strategy,
        "seed": scenario.simulation.seed,
        "scenario": scenario.resolved(),
        "versions": versions(),
        "git_commit": git_commit(),
        "command": list(command),
    }


def run_strategy(scenario: Scenario, strategy: str, folder: Path, command: Sequence[str] = (),
                 clock: Any = None) -> dict[str, Any]:  # fmt: skip
    """Simulate ``scenario`` with ``strategy`` in this process; write the run into ``folder``.

    Before the first step the folder gets ``sumo.sumocfg`` and ``replay.rou.xml`` (plain
    SUMO's replay of the run). ``clock``: see :func:`_simulate`. Returns the summary (also
    written last, as ``summary.json``).
    """
    plan = strategy_plan(strategy)
    started = time.perf_counter()
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / runs.MANIFEST, manifest(scenario, strategy, command))
    net = net_for(scenario)
    routes = _demand_files(scenario, net, folder)
    segment_map = load_segment_map(net, scenario.network.additional, cache=SEGMENT_CACHE)
    if plan.mode == Mode.ASSIST:  # what the profile makes of the map, once, before the clock
        calculate_drivable_area(segment_map, update_map(segment_map, ()), scenario.odd)
    placed = scenario.obstacles if plan.obstacles else ()
    end = scenario.simulation.end
    rec = RunRecord(scene=SceneRecorder.for_obstacles(segment_map, placed, end) if placed else None)
    types = _types(scenario, segment_map)
    ssm = ssm_vehicles(scenario, plan, routes, scenario.network.prepare or has_opposites(net))
    cmd = _command(scenario, net, routes, folder, ssm)
    replay = ReplayConfig(cmd, folder)  # SUMO writes sumo.sumocfg while the simulation starts
    try:
        with SumoSession(cmd) as session:
            _add_types(session, types)
            if plan.automated:
                open_nominal_lanes(session, segment_map, scenario.odd)
            vtype = AV_TYPE if plan.automated else HUMAN_TYPE
            route = _ego_route(session, scenario, vtype)
            write_text(folder / runs.REPLAY_ROUTES,
                       replay_routes(scenario, plan, types, route))  # fmt: skip
            replay.finish()
            session.add_vehicle(scenario.ego.id, route, scenario.ego.depart, vtype,
                                depart_lane=str(scenario.ego.depart_lane))  # fmt: skip
            if placed:
                _place_obstacles(session, scenario)
            planned = plan.mode == Mode.ASSIST  # only dcpp plans (and loads the planner)
            vehicle = scenario.ego.vtype.planning_vehicle() if planned else None
            ego = AutomatedEgo(
                session, segment_map, scenario.odd, vehicle, [o.id for o in placed],
                route=route, step_length=scenario.simulation.step_length,
                accel=scenario.ego.vtype.accel, decel=scenario.ego.vtype.decel,
                max_speed=scenario.ego.vtype.max_speed, seed=scenario.simulation.seed + 1,
                vid=scenario.ego.id,
            )  # fmt: skip
            centre = control_centre(scenario) if scenario.fleet.shared_centre else None
            fleet = _fleet(session, scenario, segment_map, plan, centre)
            if centre is not None:  # the ego asks the shared centre too, over the same link
                on = fleet.obstacles_on if fleet is not None else {}
                operator = centre.port(scenario.ego.id,
                                       lambda: queue_behind(session, ego.vid, on))  # fmt: skip
                loop = AssistanceLoop(ego, operator, scenario.assistance, plan.mode,
                                      link=centre.link)  # fmt: skip
            else:
                operator = scenario.operator.build(scenario.simulation.seed)
                loop = AssistanceLoop(ego, operator, scenario.assistance, plan.mode)
            sim_started = time.perf_counter()
            _simulate(session, scenario, loop, ego, segment_map, plan.automated, rec, clock,
                      fleet)  # fmt: skip
            sim_wall = time.perf_counter() - sim_started
    finally:
        replay.cancel()
    if rec.clearance.steps:
        log.info("safety check: %d steps, %.1f µs a step", rec.clearance.steps,
                 rec.safety_s / rec.clearance.steps * 1e6)  # fmt: skip
    events = sorted(loop.events, key=lambda e: e.time)
    if loop.rounds:  # (candidates loads the planner: only a run that planned needs it)
        from dcpp_sumo.dcpp import candidates

        for i, rnd in enumerate(loop.rounds, start=1):
            write_json(runs.candidates_path(folder, i), candidates.to_json(rnd))
    runs.write_events(folder / runs.EVENTS, events)
    runs.write_trajectory(folder / runs.TRAJECTORY, rec.trajectory, TRAJECTORY_COLUMNS)
    runs.write_trajectory(folder / runs.EDGE_SAMPLES, rec.edge_samples, EDGE_COLUMNS)
    if rec.scene is not None:
        runs.write_trajectory(folder / runs.FCD, rec.scene.rows, SCENE_COLUMNS)
    summary = _summary(scenario, strategy, plan, loop, ego, rec, folder)
    if centre is not None or fleet is not None:
        summary["fleet"] = _fleet_outputs(folder, scenario, plan, events, centre, fleet, rec)
    planning_s = summary["ego"]["planning_ms"] / 1000.0
    summary["timing"] = {
        "wall_s": round(time.perf_counter() - started, 3),
        "simulation_wall_s": round(sim_wall, 3),
        "simulation_wall_without_planning_s": round(sim_wall - planning_s, 3),
        "simulated_s": round(rec.end_time, 3),
        "sim_s_per_wall_s": round(rec.end_time / sim_wall, 2) if sim_wall > 0 else None,
        "safety_check_s": round(rec.safety_s, 3),
    }
    if fleet is not None:
        summary["timing"]["fleet_loop_steps"] = fleet.stepped
        summary["timing"]["fleet_planning_s"] = round(fleet.planning_s(), 3)
    runs.write_summary(folder, summary)
    return summary


CENTRE_LINK_SEED_OFFSET = 6007
"""The link's outages draw from ``seed + this`` (apart from the demand's and the centre's)."""


def control_centre(scenario: Scenario) -> ControlCentre:
    """The run's control centre: ``[operators]`` count and discipline, ``[operator]``'s policy
    and response time, seeded like the ego's own operator; the ``[link]`` (outages drawn over
    the run), else a link with ``[operator]``'s fixed latency."""
    setup, op, sim = scenario.fleet, scenario.operator, scenario.simulation
    if "link" in setup.given:
        link = setup.link.build(sim.end, sim.seed + CENTRE_LINK_SEED_OFFSET)
    else:
        link = Link(ro.Fixed(op.latency) if op.latency > 0 else None)
    params = {"preference_order": op.preference_order} if op.preference_order else {}
    return ControlCentre(setup.operators.count, op.policy, op.response_time, sim.seed,
                         setup.operators.discipline, link, params)  # fmt: skip


def _fleet(session: SumoSession, scenario: Scenario, segment_map: SegmentMap, plan: Strategy,
           centre: ControlCentre | None) -> Fleet | None:  # fmt: skip
    """The automated vehicles besides the ego (None: no ``[fleet] automated_share``, or a
    strategy without automated vehicles)."""
    share = scenario.fleet.fleet.automated_share
    if not plan.automated or share <= 0.0:
        return None
    return Fleet(
        session, segment_map, scenario.odd, scenario.assistance, plan.mode, share,
        scenario.simulation.seed, scenario.simulation.step_length,
        scenario.ego.vtype.min_turning_radius, centre, AV_STANDING_GAP,
        link=centre.link if centre is not None else None,
    )  # fmt: skip


def _fleet_outputs(folder: Path, scenario: Scenario, plan: Strategy, ego_events,
                   centre: ControlCentre | None, fleet: Fleet | None,
                   rec: RunRecord) -> dict[str, Any]:  # fmt: skip
    """Write ``requests.csv`` and ``fleet_events.csv``; return ``summary.json``'s ``fleet``."""
    if centre is not None:
        rows = [[t.record()[c] for c in REQUEST_COLUMNS] for t in centre.tickets]
        runs.write_rows(folder / runs.REQUESTS, REQUEST_COLUMNS, rows)
    events = {scenario.ego.id: list(ego_events)} if plan.automated else {}
    if fleet is not None:
        events.update(fleet.events())
    runs.write_rows(folder / runs.FLEET_EVENTS, runs.FLEET_EVENT_COLUMNS, fleet_event_rows(events))
    automated = len(fleet.members) if fleet is not None else 0
    out = fleet_summary(centre, events, rec.end_time, automated + int(plan.automated))
    if fleet is not None:
        out["kept_human"] = fleet.kept_human
        out["peak_automated"] = fleet.peak + int(plan.automated)
    return out


def _summary(scenario, strategy, plan, loop, ego, rec: RunRecord, folder: Path) -> dict:
    tripinfo = runs.tripinfo_records(folder / runs.TRIPINFO)
    stats = runs.read_statistics(folder / runs.STATISTICS)
    ego_part = ego_summary(
        sorted(loop.events, key=lambda e: e.time), loop.rounds, loop.completed, plan.mode,
        rec.end_time, _moved_at(rec.trajectory), scenario.assistance.blocked_time,
    )  # fmt: skip
    ego_part["arrived"] = rec.ego_arrived is not None
    ego_part["arrival"] = rec.ego_arrived
    ego_id = scenario.ego.id
    ego_trip = next((trip for trip in tripinfo if trip["id"] == ego_id), None)
    ego_part["time_loss_s"] = round(ego_trip["timeLoss"], 3) if ego_trip is not None else None
    ego_part["executions"] = len(loop.executed)
    low = rec.clearance.min_clearance
    ego_part["min_clearance_m"] = None if low is None else round(low, 3)
    collisions = runs.collision_records(folder / runs.COLLISIONS)
    contacts = clearance.merge_contacts(rec.clearance, sumo_ego_collisions(collisions, ego_id))
    exclude = {ego_id, *(o.id for o in scenario.obstacles)}
    status = ego_part.pop("status")
    if not plan.automated:
        status = "no_assistance_needed"  # a human driver never asks
    return {
        "schema": 1,
        "status": status,
        "strategy": strategy,
        "seed": scenario.simulation.seed,
        "scenario": scenario.name,
        "ego": ego_part,
        "traffic": traffic_summary(tripinfo, exclude, rec, stats, collisions, contacts),
        "contacts": [c.as_dict() for c in contacts],
    }


# --- isolation and pairing -------------------------------------------------------------------


FAILED_KEEP = frozenset({runs.MANIFEST, runs.RUN_LOG, runs.SUMO_LOG, *runs.REPLAY_INPUTS})
"""What stays in the folder of a failed run (besides its summary): the manifest, the logs and
what ``sumo -c sumo.sumocfg`` needs to replay it; no half-written outputs."""
LOG_TAIL = 20


WATCH_PERIOD = 0.5
"""How often [s, wall clock] the parent reads a running run's progress."""
STATUS_PERIOD = 1.0
"""How often [s, simulated] the run's process updates the vehicles running and the phase."""
PHASES = tuple(Phase)
"""The ego's phases, indexed as the progress reports them."""
Watch = Callable[[float, int, "Phase | None"], None]
"""``watch(simulated_s, vehicles_running, ego_phase)``: a running run's progress."""


class RunCancelled(DcppError):
    """The run's process was stopped on purpose (a second Ctrl-C): nothing is recorded."""


_LIVE: set[Any] = set()
_LIVE_LOCK = threading.Lock()
CANCELLED = threading.Event()
"""Set by :func:`cancel_all`: runs that end now are cancelled, not failed."""


def cancel_all() -> None:
    """Stop every run process of this interpreter (their folders are not written)."""
    CANCELLED.set()
    with _LIVE_LOCK:
        for proc in list(_LIVE):
            proc.kill()


FORK_UNSAFE_MODULES = ("libsumo", "ompl")
"""A process that has loaded one of these never forks a run: the child would share their
global state (a simulation; OMPL's seeded random generator)."""


def start_method() -> str:
    """How a run's process starts: ``fork`` where that is safe (POSIX, only this process's main
    thread runs, and neither libsumo nor OMPL is loaded here: ``dcpp-sumo run`` of one
    strategy), so that the run begins with the modules and the net this process has loaded
    already instead of importing and reading them again; else ``spawn``, a fresh interpreter
    (the worker threads of paired runs and sweeps, a process that simulated or planned)."""
    if "fork" not in multiprocessing.get_all_start_methods():
        return "spawn"
    if threading.active_count() > 1 or any(m in sys.modules for m in FORK_UNSAFE_MODULES):
        return "spawn"
    return "fork"


def _die_with_parent() -> None:
    """Linux: the kernel kills this process when its parent dies (a sweep killed by SIGKILL
    leaves no orphan simulations behind)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _child(document: dict, source: str, strategy: str, folder: str, command: list[str],
           parent: int, clock: Any = None) -> None:  # fmt: skip
    """Entry point of a run's own process: log to run.log, simulate, write the folder (which
    the parent made). Ends at once when the parent is gone already (killed while this process
    started). A fatal signal writes the Python stack to run.log (faulthandler); ``clock`` is
    the shared value the simulated time goes to. A run that succeeded ends the process at once
    once its files are written and the logs flushed (:func:`_exit_now`): tearing down the
    interpreter with everything a run loads takes a tenth of a second or more."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _die_with_parent()
    out = Path(folder)
    if os.getppid() != parent or not out.is_dir():
        os._exit(4)
    console = os.open(out / runs.SUMO_LOG, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o666)
    os.dup2(console, 1)  # SUMO's messages (and anything else printed) go to sumo.log
    os.dup2(console, 2)
    handler = logging.FileHandler(out / runs.RUN_LOG, encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    for inherited in list(root.handlers):  # a forked run: the parent's console handlers
        root.removeHandler(inherited)
    logging.captureWarnings(False)  # warnings go to stderr (sumo.log), as in a fresh process
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    crash_log = open(out / runs.RUN_LOG, "a", encoding="utf-8")  # noqa: SIM115 (until exit)
    faulthandler.enable(file=crash_log)
    try:
        run_strategy(parse_scenario(document, source), strategy, out, command, clock)
    except BaseException:
        log.error("run failed:\n%s", traceback.format_exc())
        handler.flush()
        sys.exit(3)
    _exit_now(crash_log)


def _exit_now(crash_log) -> None:
    """End the run's process with exit code 0 without interpreter shutdown: every file of the
    run is written and closed; the log handlers, the standard streams and ``crash_log`` (the
    file faulthandler writes to) are flushed and closed first."""
    faulthandler.disable()
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr, crash_log):
        with contextlib.suppress(OSError, ValueError):
            stream.flush()
    crash_log.close()
    os._exit(0)


def _failed(folder: Path, document: Mapping, strategy: str, error: str) -> dict[str, Any]:
    """Record a failed run: keep the manifest, the logs and the replay configuration (with
    copies of the inputs it names from outside the folder: the folder replays anywhere), drop
    partial outputs, write a summary."""
    for path in folder.iterdir() if folder.exists() else ():
        if path.name not in FAILED_KEEP:
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink()
    folder.mkdir(parents=True, exist_ok=True)
    if (folder / runs.SUMO_CONFIG).is_file():
        try:
            runs.bundle_inputs(folder)
        except (OSError, DcppError, ET.ParseError) as exc:
            log.warning("%s: inputs not copied into the failed run's folder: %s", folder, exc)
    tail: list[str] = []
    for name in (runs.RUN_LOG, runs.SUMO_LOG):
        if (folder / name).is_file():
            lines = (folder / name).read_text(encoding="utf-8", errors="replace").splitlines()
            tail += [f"{name}: {line}" for line in lines[-LOG_TAIL:]]
    summary = {
        "schema": 1,
        "status": "failed",
        "strategy": strategy,
        "seed": document["simulation"]["seed"],
        "scenario": document.get("name", ""),
        "error": error,
        "log_tail": tail,
    }
    runs.write_summary(folder, summary)
    return summary


CRASH_MARKERS = ("terminate called", "what():", "Error:", "Fatal Python error")
"""Lines of sumo.log that say why a process died (C++ exceptions, SUMO's errors, faulthandler)."""


def _crash_line(folder: Path) -> str | None:
    """The last line of sumo.log or run.log that tells why the process died, if any."""
    for name in (runs.SUMO_LOG, runs.RUN_LOG):
        path = folder / name
        if not path.is_file():
            continue
        lines = path.read_text(encoding="utf-8", errors="replace").splitlines()[-200:]
        found = [ln.strip() for ln in lines if any(m in ln for m in CRASH_MARKERS)]
        if found:
            return found[-1]
    return None


def crash_message(folder: Path, signum: int, simulated: float | None) -> str:
    """One line on a run whose process died of signal ``signum``: the signal, the simulated
    time [s] of the last completed step (``simulated``; None or < 0: before the first step),
    what SUMO or faulthandler left in the logs, and how to replay."""
    try:
        name = f"{signum} ({signal.Signals(signum).name})"
    except ValueError:
        name = str(signum)
    when = (
        "before the first simulation step"
        if simulated is None or simulated < 0
        else f"after simulated time {simulated:.1f} s (the last step completed)"
    )
    message = f"the run's process was killed by signal {name} {when}: SUMO (or OMPL) crashed"
    cause = _crash_line(folder)
    if cause:
        message += f"; {cause}"
    if (folder / runs.SUMO_CONFIG).is_file():
        message += f"; replay: sumo -c {runs.SUMO_CONFIG} in the run's folder"
    return message


def _error_of(folder: Path, exitcode: int, simulated: float | None = None) -> str:
    """The last error line a failed child left in run.log, or how the process ended."""
    log_file = folder / runs.RUN_LOG
    if exitcode < 0:
        return crash_message(folder, -exitcode, simulated)
    if log_file.is_file():
        lines = [ln for ln in log_file.read_text(errors="replace").splitlines() if ln.strip()]
        if lines:
            return lines[-1].strip()
    return f"the run's process exited with code {exitcode}"


def simulate_document(document: Mapping, source: str, strategy: str, folder: Path,
                      command: Sequence[str] = (),
                      watch: Watch | None = None) -> dict[str, Any]:  # fmt: skip
    """Run the scenario ``document`` (a resolved scenario, paths absolute; ``source`` names it)
    in a process of its own (started as :func:`start_method` says) writing into ``folder``; a
    failure of any kind is recorded there as ``status: "failed"``. Returns the summary.
    ``watch(simulated_s, vehicles_running, ego_phase)`` every :data:`WATCH_PERIOD` s while it
    runs. RunCancelled after :func:`cancel_all`."""
    ctx = multiprocessing.get_context(start_method())
    folder.mkdir(parents=True, exist_ok=True)
    clock = ctx.Array("d", [-1.0, 0.0, -1.0], lock=False)  # time [s], running, phase
    proc = ctx.Process(
        target=_child,
        args=(dict(document), source, strategy, str(folder), list(command), os.getpid(), clock),
    )
    with _LIVE_LOCK:
        if CANCELLED.is_set():
            raise RunCancelled(f"{strategy}: cancelled before it started")
        started = time.perf_counter()
        proc.start()
        _LIVE.add(proc)
    try:
        while proc.is_alive():
            proc.join(WATCH_PERIOD)
            if watch is not None and clock[0] >= 0:
                watch(clock[0], int(clock[1]), PHASES[int(clock[2])] if clock[2] >= 0 else None)
    finally:
        with _LIVE_LOCK:
            _LIVE.discard(proc)
    if proc.exitcode == 0 and runs.is_complete(folder):
        summary = runs.read_summary(folder)
        summary["timing"]["process_s"] = round(time.perf_counter() - started, 3)
        runs.relative_headers(folder)  # SUMO recorded the temporary folder's name
        runs.write_summary(folder, summary)  # still in the temporary folder
        return summary
    if CANCELLED.is_set():
        raise RunCancelled(f"{strategy}: cancelled")
    error = _error_of(folder, proc.exitcode or 0, clock[0])
    return _failed(folder, document, strategy, error)


def simulate_in_process(scenario: Scenario, strategy: str, folder: Path,
                        command: Sequence[str] = (),
                        watch: Watch | None = None) -> dict[str, Any]:  # fmt: skip
    """:func:`simulate_document` of a loaded scenario."""
    return simulate_document(scenario.resolved(), str(scenario.source), strategy, folder,
                             command, watch)  # fmt: skip


def run_isolated(scenario: Scenario, strategy: str, out: Path, command: Sequence[str] = (),
                 replace: bool = False, watch: Watch | None = None) -> dict[str, Any]:  # fmt: skip
    """One run in its own process, written to ``out`` atomically (temp folder, then rename);
    an existing ``out`` is an error unless ``replace``. A failed run never replaces a
    complete one: it is written to ``<out>.failed`` and ``out`` stays as it was. ``watch``:
    see :func:`simulate_document`."""

    def failed(folder: Path) -> bool:
        try:
            return runs.read_summary(folder).get("status") == "failed"
        except (OSError, ValueError, AttributeError):
            return True  # an unreadable summary is no complete run

    def keep_old(tmp: Path) -> bool:
        return failed(tmp) and not failed(out)

    with atomic_dir(out, replace=replace, keep_old_if=keep_old) as tmp:
        return simulate_in_process(scenario, strategy, tmp, command, watch)


PAIRED_EGO_KEYS = ("blocked_s", "resolution_s", "arrived", "time_loss_s", "odd_modifications")


def paired_differences(folder: Path, strategies: Sequence[str], baseline: str = "baseline"):
    """``paired.json``: each strategy's figures and their differences to ``baseline``."""
    summaries = {s: runs.read_summary(folder / s) for s in strategies}
    tripinfo = {
        s: runs.read_tripinfo(folder / s / runs.TRIPINFO)
        for s in strategies
        if summaries[s]["status"] != "failed"
    }
    exclude = set().union(*(runs.excluded_ids(folder / s) for s in strategies))
    out: dict[str, Any] = {"baseline": baseline if baseline in tripinfo else None, "strategies": {}}
    for s in strategies:
        summary = summaries[s]
        entry: dict[str, Any] = {"status": summary["status"]}
        if s in tripinfo:
            entry["ego"] = {k: summary["ego"].get(k) for k in PAIRED_EGO_KEYS}
            entry["traffic"] = summary["traffic"]
            if out["baseline"] and s != baseline:
                entry["vs_baseline"] = runs.time_loss_difference(
                    tripinfo[s], tripinfo[baseline], exclude
                )
        else:
            entry["error"] = summary.get("error")
        out["strategies"][s] = entry
    return out


def run_paired(scenario: Scenario, out: Path, command: Sequence[str] = (), workers: int = 1,
               replace: bool = False, progress=None,
               watch: Callable[[str, float, int, Phase | None], None] | None = None,
               ) -> dict[str, Any]:  # fmt: skip
    """Every strategy of the scenario (same seed and demand), one subfolder and process each,
    ``workers`` at a time, and ``paired.json``; ``out`` is written atomically (an existing one
    is an error unless ``replace``). ``progress(strategy, summary)`` after each run. When a
    strategy failed, a complete ``out`` (every strategy ok) is not replaced: the new folder
    is written to ``<out>.failed`` instead."""
    strategies = scenario.simulation.strategies

    def failed(folder: Path) -> bool:
        try:
            paired = runs.read_json(folder / runs.PAIRED)
            return any(e["status"] == "failed" for e in paired["strategies"].values())
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return True  # an unreadable paired.json is no complete run

    def keep_old(tmp: Path) -> bool:
        return failed(tmp) and not failed(out)

    with atomic_dir(out, replace=replace, keep_old_if=keep_old) as tmp:

        def one(strategy: str) -> None:
            mine = None if watch is None else functools.partial(watch, strategy)
            summary = simulate_in_process(scenario, strategy, tmp / strategy, command, mine)
            if progress is not None:
                progress(strategy, summary)

        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            list(pool.map(one, strategies))  # each thread waits for its run's process
        paired = paired_differences(tmp, strategies)
        write_json(tmp / runs.PAIRED, paired)
    return paired
