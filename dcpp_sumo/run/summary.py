"""A run's ``summary.json`` from its events and SUMO's outputs (pure but for
:func:`run_summary` and :func:`fleet_outputs`, which read and write the folder), and its
manifest (versions, git commit)."""

from __future__ import annotations

import logging
import math
import platform
import subprocess
from collections.abc import Iterable, Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from dcpp_sumo import __version__, resources
from dcpp_sumo.cosim import clearance
from dcpp_sumo.cosim.assistance import Mode
from dcpp_sumo.cosim.fleet import Fleet, fleet_event_rows, fleet_summary
from dcpp_sumo.cosim.session import EGO_ID
from dcpp_sumo.operators.control_centre import REQUEST_COLUMNS, ControlCentre
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run.loop import TRAJECTORY_COLUMNS, RunRecord
from dcpp_sumo.run.strategies import Strategy
from dcpp_sumo.study.scenario import Scenario

log = logging.getLogger(__name__)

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
            1
            for e in events
            if e.kind == "operator_decision" and e.details.split(":")[0] == "reject"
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


def write_requests(folder: Path, centre: ControlCentre, end: float) -> None:
    """``requests.csv`` of a run with a control centre that ended at ``end`` [s]."""
    rows = [list(r.values()) for r in centre.records(end)]
    runs.write_rows(folder / runs.REQUESTS, REQUEST_COLUMNS, rows)


def fleet_outputs(folder: Path, scenario: Scenario, plan: Strategy, ego_events,
                   centre: ControlCentre | None, fleet: Fleet | None,
                   rec: RunRecord) -> dict[str, Any]:  # fmt: skip
    """Write ``requests.csv`` and ``fleet_events.csv``; return ``summary.json``'s ``fleet``."""
    if centre is not None:
        centre.close(rec.end_time)
        write_requests(folder, centre, rec.end_time)
    events = {scenario.ego.id: list(ego_events)} if plan.automated else {}
    if fleet is not None:
        events.update(fleet.events())
    runs.write_rows(folder / runs.FLEET_EVENTS, runs.FLEET_EVENT_COLUMNS, fleet_event_rows(events))
    automated = len(fleet.members) if fleet is not None else 0
    out = fleet_summary(centre, events, rec.end_time, automated + int(plan.automated))
    service = fleet.in_service_s(rec.end_time) if fleet is not None else 0.0
    if plan.automated:  # the ego, from its departure to its arrival (or the end)
        arrival = rec.ego_arrived if rec.ego_arrived is not None else rec.end_time
        service += max(arrival - scenario.ego.depart, 0.0)
    out["mean_automated"] = round(service / rec.end_time, 3) if rec.end_time > 0 else 0.0
    if fleet is not None:
        out["contacts"] = len(fleet.contacts)
        out["min_clearance_m"] = (round(fleet.min_clearance, 3)
                                  if math.isfinite(fleet.min_clearance) else None)  # fmt: skip
        out["kept_human"] = fleet.kept_human
        out["peak_automated"] = fleet.peak + int(plan.automated)
    return out


def run_summary(scenario, strategy, plan, loop, ego, rec: RunRecord, folder: Path) -> dict:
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
