"""Runs: one scenario with one strategy in real SUMO, each in its own process, and paired runs.

:func:`run_strategy` simulates in the calling process and writes a run folder's contents
(``docs/runs.md``); :func:`run_isolated` does it in a fresh process (libsumo is one simulation
per process, OMPL takes one seed per process, and a crash in either must only end that run)
and renames the folder into place when complete, or records the failure. :func:`run_paired`
runs several strategies of a scenario with the same seed and demand and writes ``paired.json``.
"""

from __future__ import annotations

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
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

from dcpp_sumo import __version__, candidates, demand, runs
from dcpp_sumo.cosim.assistance import AssistanceLoop, Event, Mode, Phase
from dcpp_sumo.cosim.ego import AV_CLASS, AutomatedEgo, open_nominal_lanes
from dcpp_sumo.cosim.session import EGO_ID, SumoSession, sumo_command
from dcpp_sumo.drivable import default_width
from dcpp_sumo.errors import DcppError
from dcpp_sumo.fileio import atomic_dir, write_json, write_text
from dcpp_sumo.network.prepare import prepared_net
from dcpp_sumo.network.segments import SegmentMap, load_segment_map
from dcpp_sumo.scenario import REPO_ROOT, UNTIL_END, Scenario, parse_scenario

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StrategyPlan:
    """What a strategy changes: obstacles placed, the ego automated, the loop's mode."""

    obstacles: bool
    automated: bool
    mode: Mode


STRATEGY_PLANS: dict[str, StrategyPlan] = {
    "baseline": StrategyPlan(obstacles=False, automated=True, mode=Mode.OBSERVE),
    "human": StrategyPlan(obstacles=True, automated=False, mode=Mode.OBSERVE),
    "wait": StrategyPlan(obstacles=True, automated=True, mode=Mode.OBSERVE),
    "nominal_reroute": StrategyPlan(obstacles=True, automated=True, mode=Mode.REROUTE),
    "dcpp": StrategyPlan(obstacles=True, automated=True, mode=Mode.ASSIST),
}
"""Strategy name (``scenario.STRATEGIES``) → how the run is set up."""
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


# --- setting up --------------------------------------------------------------------------------


def net_for(scenario: Scenario) -> Path:
    """The net SUMO loads: the scenario's, prepared with opposite lanes when asked."""
    net = scenario.network.net
    return prepared_net(net, CACHE) if scenario.network.prepare else net


def _demand_files(scenario: Scenario, net: Path, folder: Path) -> list[Path]:
    files = list(scenario.demand.route_files)
    if scenario.demand.random_trips is not None:
        out = folder / "demand.rou.xml"
        seed = scenario.simulation.seed
        demand.random_trips(
            net, scenario.demand.random_trips, seed, out, scenario.odd.vehicle_class,
            cache=DEMAND_CACHE,
        )  # fmt: skip
        files.append(out)
    return files


def _edgedata_file(folder: Path) -> Path:
    path = folder / "edgedata.add.xml"
    write_text(
        path,
        f'<additional>\n    <edgeData id="edgedata" file="{runs.EDGEDATA}" period="60" '
        'excludeEmpty="true"/>\n</additional>\n',
    )
    return path


def _command(scenario: Scenario, net: Path, routes: list[Path], folder: Path) -> list[str]:
    sim = scenario.simulation
    additional = [*scenario.network.additional, _edgedata_file(folder)]
    cmd = sumo_command(net, routes, additional, sim.seed, sim.step_length, sim.end, folder)
    watched = demand.vehicles_using(routes, {o.edge for o in scenario.obstacles})
    cmd += ["--scale", f"{scenario.demand.scale:g}", "--tripinfo-output.write-unfinished", "true"]
    cmd += ["--device.ssm.explicit", ",".join([scenario.ego.id, *watched])]
    cmd += ["--device.ssm.file", str(folder / runs.SSM), *SSM_OPTIONS]
    return [*cmd, "--log", str(folder / runs.SUMO_LOG)]


def _add_types(session: SumoSession, scenario: Scenario, segment_map: SegmentMap) -> None:
    vt = scenario.ego.vtype
    size = {"length": vt.length, "width": vt.width, "max_speed": vt.max_speed,
            "accel": vt.accel, "decel": vt.decel}  # fmt: skip
    session.add_type(HUMAN_TYPE, **size, color=(40, 120, 255, 255))
    session.add_type(AV_TYPE, **size, min_gap=AV_STANDING_GAP, vclass=AV_CLASS,
                     color=(255, 0, 255, 255))  # fmt: skip
    for o in scenario.obstacles:
        width = o.width if o.width is not None else default_width(segment_map[o.lane].width)
        session.add_type(f"obstacle_{o.id}", length=o.length, width=width,
                         color=OBSTACLE_COLOURS[o.kind])  # fmt: skip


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
              segment_map: SegmentMap, automated: bool, rec: RunRecord) -> None:  # fmt: skip
    sim = scenario.simulation
    obstacle_ids = {o.id for o in scenario.obstacles}
    obstacle_edges = sorted({o.edge for o in scenario.obstacles})
    obstacle_lanes = sorted({o.lane for o in scenario.obstacles})
    label = _parameter_labels(segment_map, scenario, ego.route)
    next_sample = 0.0
    while session.time < sim.end - 1e-9:
        session.step()
        now = session.time
        for vid in session.emergency_brakes():
            if vid == EGO_ID:
                rec.ego_emergency_brakes += 1
            elif vid not in obstacle_ids:
                rec.emergency_brakes.add(vid)
        for vid in session.departed():
            if vid == EGO_ID and automated:
                ego.restrict_to_nominal()
            elif vid in obstacle_ids:
                loop.events.append(_event(now, "obstacle_placed", vid))
        for vid in session.arrived():
            if vid == EGO_ID:
                rec.ego_arrived = now
                loop.events.append(_event(now, "arrived"))
            elif vid in obstacle_ids:
                loop.events.append(_event(now, "obstacle_removed", vid))
        if now >= next_sample - 1e-9:
            next_sample = now + EDGE_SAMPLE_PERIOD
            _sample_edges(session, obstacle_edges, now, rec)
        for lane in obstacle_lanes:
            rec.max_queue = max(rec.max_queue, session.halting(lane))
        if rec.ego_arrived is None and session.present(EGO_ID):
            phase = loop.step(now)
            _record_ego(session, segment_map, phase, label, now, rec)
        if session.remaining() == 0:
            break
    rec.end_time = session.time


def _event(now: float, kind: str, details: str = "") -> Event:
    return Event(round(now, 3), kind, details)


def _sample_edges(session: SumoSession, edges: Sequence[str], now: float, rec: RunRecord) -> None:
    for edge in edges:
        for vid in session.on_edge(edge):
            rec.passed_obstacle_edges.add(vid)
            st = session.state(vid)
            rec.edge_samples.append((round(now, 3), vid, st.lane, st.pos, st.speed))


def _record_ego(session, segment_map, phase: Phase, label, now: float, rec: RunRecord) -> None:
    st = session.state(EGO_ID)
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


def traffic_summary(tripinfo, exclude: set[str], rec: RunRecord, stats: Mapping,
                    collisions) -> dict:  # fmt: skip
    """Network-wide figures of everybody but the ego and the obstacles (SUMO's outputs);
    ``collisions``: SUMO's collision output (every collision, the ego's included)."""
    others = tripinfo.loc[[i for i in tripinfo.index if i not in exclude]]
    through = others.loc[[i for i in others.index if i in rec.passed_obstacle_edges]]
    return {
        "vehicles": len(others),
        "arrived": int(others["arrived"].sum()),
        "time_loss_s": round(float(others["timeLoss"].sum()), 3),
        "mean_time_loss_s": round(float(others["timeLoss"].mean()), 3) if len(others) else 0.0,
        "obstacle_edge_vehicles": len(through),
        "obstacle_edge_time_loss_s": round(float(through["timeLoss"].sum()), 3),
        "max_queue_vehicles": rec.max_queue,
        "teleports": int(stats.get("teleports.total", 0)),
        "collisions": len(collisions),
        "ego_collisions": int(
            ((collisions["collider"] == EGO_ID) | (collisions["victim"] == EGO_ID)).sum()
        ),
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
    """The commit of the dcpp_sumo checkout (None when not run from a git checkout)."""
    try:
        proc = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO_ROOT, capture_output=True,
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


def run_strategy(scenario: Scenario, strategy: str, folder: Path,
                 command: Sequence[str] = ()) -> dict[str, Any]:  # fmt: skip
    """Simulate ``scenario`` with ``strategy`` in this process; write the run into ``folder``.

    Returns the summary (also written last, as ``summary.json``).
    """
    plan = STRATEGY_PLANS[strategy]
    started = time.perf_counter()
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / runs.MANIFEST, manifest(scenario, strategy, command))
    net = net_for(scenario)
    routes = _demand_files(scenario, net, folder)
    segment_map = load_segment_map(net, scenario.network.additional)
    placed = scenario.obstacles if plan.obstacles else ()
    rec = RunRecord()
    with SumoSession(_command(scenario, net, routes, folder)) as session:
        _add_types(session, scenario, segment_map)
        if plan.automated:
            open_nominal_lanes(session, segment_map, scenario.odd)
        vtype = AV_TYPE if plan.automated else HUMAN_TYPE
        route = _ego_route(session, scenario, vtype)
        session.add_vehicle(EGO_ID, route, scenario.ego.depart, vtype,
                            depart_lane=str(scenario.ego.depart_lane))  # fmt: skip
        if placed:
            _place_obstacles(session, scenario)
        ego = AutomatedEgo(
            session, segment_map, scenario.odd, scenario.ego.vtype.planning_vehicle(),
            [o.id for o in placed], route=route, step_length=scenario.simulation.step_length,
            seed=scenario.simulation.seed + 1,
        )  # fmt: skip
        operator = scenario.operator.build(scenario.simulation.seed)
        loop = AssistanceLoop(ego, operator, scenario.assistance, plan.mode)
        sim_started = time.perf_counter()
        _simulate(session, scenario, loop, ego, segment_map, plan.automated, rec)
        sim_wall = time.perf_counter() - sim_started
    events = sorted(loop.events, key=lambda e: e.time)
    for i, rnd in enumerate(loop.rounds, start=1):
        write_json(runs.candidates_path(folder, i), candidates.to_json(rnd))
    runs.write_events(folder / runs.EVENTS, events)
    runs.write_trajectory(folder / runs.TRAJECTORY, rec.trajectory, TRAJECTORY_COLUMNS)
    runs.write_trajectory(folder / runs.EDGE_SAMPLES, rec.edge_samples, EDGE_COLUMNS)
    summary = _summary(scenario, strategy, plan, loop, ego, rec, folder)
    planning_s = summary["ego"]["planning_ms"] / 1000.0
    summary["timing"] = {
        "wall_s": round(time.perf_counter() - started, 3),
        "simulation_wall_s": round(sim_wall, 3),
        "simulation_wall_without_planning_s": round(sim_wall - planning_s, 3),
        "simulated_s": round(rec.end_time, 3),
        "sim_s_per_wall_s": round(rec.end_time / sim_wall, 2) if sim_wall > 0 else None,
    }
    runs.write_summary(folder, summary)
    return summary


def _summary(scenario, strategy, plan, loop, ego, rec: RunRecord, folder: Path) -> dict:
    tripinfo = runs.read_tripinfo(folder / runs.TRIPINFO)
    stats = runs.read_statistics(folder / runs.STATISTICS)
    ego_part = ego_summary(
        sorted(loop.events, key=lambda e: e.time), loop.rounds, loop.completed, plan.mode,
        rec.end_time, _moved_at(rec.trajectory), scenario.assistance.blocked_time,
    )  # fmt: skip
    ego_part["arrived"] = rec.ego_arrived is not None
    ego_part["arrival"] = rec.ego_arrived
    ego_part["time_loss_s"] = (
        round(float(tripinfo.loc[EGO_ID, "timeLoss"]), 3) if EGO_ID in tripinfo.index else None
    )
    ego_part["executions"] = len(loop.executed)
    exclude = {EGO_ID, *(o.id for o in scenario.obstacles)}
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
        "traffic": traffic_summary(
            tripinfo, exclude, rec, stats, runs.read_collisions(folder / runs.COLLISIONS)
        ),
    }


# --- isolation and pairing -------------------------------------------------------------------


FAILED_KEEP = frozenset({runs.MANIFEST, runs.RUN_LOG, runs.SUMO_LOG})
"""What stays in the folder of a failed run (besides its summary): no half-written outputs."""
LOG_TAIL = 20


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


def _die_with_parent() -> None:
    """Linux: the kernel kills this process when its parent dies (a sweep killed by SIGKILL
    leaves no orphan simulations behind)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def _child(document: dict, source: str, strategy: str, folder: str, command: list[str],
           parent: int) -> None:  # fmt: skip
    """Entry point of a run's own process: log to run.log, simulate, write the folder (which
    the parent made). Ends at once when the parent is gone already (killed while this process
    started)."""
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
    root.addHandler(handler)
    root.setLevel(logging.INFO)
    try:
        run_strategy(parse_scenario(document, source), strategy, out, command)
    except BaseException:
        log.error("run failed:\n%s", traceback.format_exc())
        handler.flush()
        sys.exit(3)


def _failed(folder: Path, document: Mapping, strategy: str, error: str) -> dict[str, Any]:
    """Record a failed run: keep the manifest and logs, drop partial outputs, write a summary."""
    for path in folder.iterdir() if folder.exists() else ():
        if path.name not in FAILED_KEEP:
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink()
    folder.mkdir(parents=True, exist_ok=True)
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


def _error_of(folder: Path, exitcode: int) -> str:
    """The last error line a failed child left in run.log, or how the process ended."""
    log_file = folder / runs.RUN_LOG
    if exitcode < 0:
        return f"the run's process was killed by signal {-exitcode} (a crash in SUMO or OMPL?)"
    if log_file.is_file():
        lines = [ln for ln in log_file.read_text(errors="replace").splitlines() if ln.strip()]
        if lines:
            return lines[-1].strip()
    return f"the run's process exited with code {exitcode}"


def simulate_document(document: Mapping, source: str, strategy: str, folder: Path,
                      command: Sequence[str] = ()) -> dict[str, Any]:  # fmt: skip
    """Run the scenario ``document`` (a resolved scenario, paths absolute; ``source`` names it)
    in a fresh (spawned) process writing into ``folder``; a failure of any kind is recorded
    there as ``status: "failed"``. Returns the summary. RunCancelled after :func:`cancel_all`."""
    ctx = multiprocessing.get_context("spawn")
    folder.mkdir(parents=True, exist_ok=True)
    proc = ctx.Process(
        target=_child,
        args=(dict(document), source, strategy, str(folder), list(command), os.getpid()),
    )
    with _LIVE_LOCK:
        if CANCELLED.is_set():
            raise RunCancelled(f"{strategy}: cancelled before it started")
        started = time.perf_counter()
        proc.start()
        _LIVE.add(proc)
    try:
        proc.join()
    finally:
        with _LIVE_LOCK:
            _LIVE.discard(proc)
    if proc.exitcode == 0 and runs.is_complete(folder):
        summary = runs.read_summary(folder)
        summary["timing"]["process_s"] = round(time.perf_counter() - started, 3)
        runs.write_summary(folder, summary)  # still in the temporary folder
        return summary
    if CANCELLED.is_set():
        raise RunCancelled(f"{strategy}: cancelled")
    return _failed(folder, document, strategy, _error_of(folder, proc.exitcode or 0))


def simulate_in_process(scenario: Scenario, strategy: str, folder: Path,
                        command: Sequence[str] = ()) -> dict[str, Any]:  # fmt: skip
    """:func:`simulate_document` of a loaded scenario."""
    return simulate_document(scenario.resolved(), str(scenario.source), strategy, folder, command)


def run_isolated(scenario: Scenario, strategy: str, out: Path, command: Sequence[str] = (),
                 replace: bool = False) -> dict[str, Any]:  # fmt: skip
    """One run in its own process, written to ``out`` atomically (temp folder, then rename);
    an existing ``out`` is an error unless ``replace``."""
    with atomic_dir(out, replace=replace) as tmp:
        return simulate_in_process(scenario, strategy, tmp, command)


PAIRED_EGO_KEYS = ("blocked_s", "resolution_s", "arrived", "time_loss_s", "odd_modifications")


def paired_differences(folder: Path, strategies: Sequence[str], baseline: str = "baseline"):
    """``paired.json``: each strategy's figures and their differences to ``baseline``."""
    summaries = {s: runs.read_summary(folder / s) for s in strategies}
    tripinfo = {
        s: runs.read_tripinfo(folder / s / runs.TRIPINFO)
        for s in strategies
        if summaries[s]["status"] != "failed"
    }
    exclude = set().union(*(runs.excluded_ids(folder / s, EGO_ID) for s in strategies))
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
               replace: bool = False, progress=None) -> dict[str, Any]:  # fmt: skip
    """Every strategy of the scenario (same seed and demand), one subfolder and process each,
    ``workers`` at a time, and ``paired.json``; ``out`` is written atomically (an existing one
    is an error unless ``replace``). ``progress(strategy, summary)`` after each run."""
    strategies = scenario.simulation.strategies
    with atomic_dir(out, replace=replace) as tmp:

        def one(strategy: str) -> None:
            summary = simulate_in_process(scenario, strategy, tmp / strategy, command)
            if progress is not None:
                progress(strategy, summary)

        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            list(pool.map(one, strategies))  # each thread waits for its run's process
        paired = paired_differences(tmp, strategies)
        write_json(tmp / runs.PAIRED, paired)
    return paired
