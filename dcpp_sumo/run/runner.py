"""One run: :func:`run_strategy` simulates a scenario with one strategy in this process and
writes the run folder's contents (``docs/runs.md``). The set-up is :mod:`.setup`, the loop
:mod:`.loop`, the summary :mod:`.summary`; a run in its own process is :mod:`.process`,
paired runs :mod:`.paired`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from functools import partial
from pathlib import Path
from typing import Any

from dcpp_sumo.cosim.assistance import AssistanceLoop, Mode
from dcpp_sumo.cosim.ego import AutomatedEgo, open_nominal_lanes
from dcpp_sumo.cosim.fleet import queue_behind
from dcpp_sumo.cosim.scene import COLUMNS as SCENE_COLUMNS
from dcpp_sumo.cosim.scene import SceneRecorder
from dcpp_sumo.cosim.session import SumoSession
from dcpp_sumo.dcpp.drivable import calculate_drivable_area, update_map
from dcpp_sumo.fileio import write_json, write_text
from dcpp_sumo.network.prepare import has_opposites
from dcpp_sumo.network.segments import load_segment_map
from dcpp_sumo.resources import segment_cache
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run.hooks import RunContext, RunHooks
from dcpp_sumo.run.loop import EDGE_COLUMNS, TRAJECTORY_COLUMNS, RunRecord, simulate
from dcpp_sumo.run.setup import (
    AV_TYPE,
    HUMAN_TYPE,
    ObstacleTimetable,
    ReplayConfig,
    add_types,
    control_centre,
    demand_files,
    ego_route,
    fleet_for,
    net_for,
    place_obstacles,
    replay_routes,
    run_command,
    ssm_vehicles,
    vehicle_types,
)
from dcpp_sumo.run.summary import fleet_outputs, manifest, run_summary
from dcpp_sumo.study.scenario import Scenario
from dcpp_sumo.study.strategies import plan as strategy_plan

log = logging.getLogger(__name__)


def run_strategy(scenario: Scenario, strategy: str, folder: Path, command: Sequence[str] = (),
                 clock: Any = None, hooks: RunHooks | None = None) -> dict[str, Any]:  # fmt: skip
    """Simulate ``scenario`` with ``strategy`` in this process; write the run into ``folder``.

    Before the first step the folder gets ``sumo.sumocfg`` and ``replay.rou.xml`` (plain
    SUMO's replay of the run). ``clock``: see :func:`.loop.simulate`; ``hooks``: a caller
    that steps along (:mod:`.hooks`). Returns the summary (also written last, as
    ``summary.json``).
    """
    hooks = hooks or RunHooks()
    plan = strategy_plan(strategy)
    started = time.perf_counter()
    folder.mkdir(parents=True, exist_ok=True)
    write_json(folder / runs.MANIFEST, manifest(scenario, strategy, command))
    net = net_for(scenario, folder)
    routes = demand_files(scenario, net, folder)
    segment_map = load_segment_map(net, scenario.network.additional, cache=segment_cache())
    if plan.mode == Mode.ASSIST:  # what the profile makes of the map, once, before the clock
        from dcpp_sumo.dcpp import routing

        routing.prepare(calculate_drivable_area(segment_map, update_map(segment_map, ()),
                                                scenario.odd))  # fmt: skip
    placed = scenario.obstacles if plan.obstacles else ()
    end = scenario.simulation.end
    rec = RunRecord(scene=SceneRecorder.for_obstacles(segment_map, placed, end) if placed else None)
    types = vehicle_types(scenario, segment_map)
    ssm = ssm_vehicles(scenario, plan, routes, scenario.network.prepare or has_opposites(net))
    cmd = run_command(scenario, net, routes, folder, ssm)
    replay = ReplayConfig(cmd, folder)  # SUMO writes sumo.sumocfg while the simulation starts
    try:
        with SumoSession(cmd) as session:
            add_types(session, types)
            if plan.automated:
                open_nominal_lanes(session, segment_map, scenario.odd)
            vtype = AV_TYPE if plan.automated else HUMAN_TYPE
            route = ego_route(session, scenario, vtype)
            write_text(folder / runs.REPLAY_ROUTES,
                       replay_routes(scenario, plan, types, route))  # fmt: skip
            replay.finish()
            session.add_vehicle(scenario.ego.id, route, scenario.ego.depart, vtype,
                                depart_lane=str(scenario.ego.depart_lane))  # fmt: skip
            # those there from the start are inserted with the traffic; the later ones appear
            # when their place is free (a listed one, too, may come while a vehicle passes)
            place_obstacles(session, scenario, [o for o in placed if o.begin <= 0.0])
            timetable = ObstacleTimetable(
                session, segment_map, [o for o in placed if o.begin > 0.0],
                {o.id: o.duration for o in placed}, end,
            )  # fmt: skip
            ego, fleet, centre, loop = _automation(session, scenario, segment_map, plan, placed,
                                                   route, hooks)  # fmt: skip
            ctx = RunContext(scenario, session, segment_map, loop, ego, fleet, centre)
            if hooks.on_start is not None:
                hooks.on_start(ctx)
            on_step = None if hooks.on_step is None else partial(hooks.on_step, ctx)
            sim_started = time.perf_counter()
            simulate(session, scenario, loop, ego, segment_map, plan.automated, rec, clock,
                      fleet, timetable, on_step)  # fmt: skip
            sim_wall = time.perf_counter() - sim_started
    finally:
        replay.cancel()
    summary = _write_outputs(folder, scenario, strategy, plan, loop, ego, rec, centre, fleet)
    summary["timing"] = _timing(summary, rec, fleet, time.perf_counter() - started, sim_wall)
    runs.write_summary(folder, summary)
    return summary


def _automation(session: SumoSession, scenario: Scenario, segment_map, plan, placed, route,
                hooks: RunHooks):  # fmt: skip
    """The automated ego, the fleet and the shared control centre (when the scenario has
    them) and the ego's assistance loop: (ego, fleet, centre, loop)."""
    planned = plan.mode == Mode.ASSIST  # only dcpp plans (and loads the planner)
    vehicle = scenario.ego.vtype.planning_vehicle() if planned else None
    ego = AutomatedEgo(
        session, segment_map, scenario.odd, vehicle, [o.id for o in placed],
        route=route, step_length=scenario.simulation.step_length,
        accel=scenario.ego.vtype.accel, decel=scenario.ego.vtype.decel,
        max_speed=scenario.ego.vtype.max_speed, seed=scenario.simulation.seed + 1,
        vid=scenario.ego.id,
    )  # fmt: skip
    centre = control_centre(scenario, hooks.seat) if scenario.shared_centre else None
    fleet = fleet_for(session, scenario, segment_map, plan, centre)
    if centre is not None:  # the ego asks the shared centre too, over the same link
        on = fleet.obstacles_on if fleet is not None else {}
        operator = centre.port(scenario.ego.id,
                               lambda: queue_behind(session, ego.vid, on))  # fmt: skip
        loop = AssistanceLoop(ego, operator, scenario.assistance, plan.mode,
                              link=centre.link)  # fmt: skip
    else:
        operator = scenario.operator.build(scenario.simulation.seed)
        loop = AssistanceLoop(ego, operator, scenario.assistance, plan.mode)
    return ego, fleet, centre, loop


def _write_outputs(folder: Path, scenario: Scenario, strategy: str, plan, loop: AssistanceLoop,
                   ego: AutomatedEgo, rec: RunRecord, centre, fleet) -> dict[str, Any]:  # fmt: skip
    """Write what the run recorded into ``folder`` (candidates, events, trajectories, the
    scene); return the summary (without its timing)."""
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
    summary = run_summary(scenario, strategy, plan, loop, ego, rec, folder)
    if centre is not None or fleet is not None:
        summary["fleet"] = fleet_outputs(folder, scenario, plan, events, centre, fleet, rec)
    return summary


def _timing(summary: dict[str, Any], rec: RunRecord, fleet, wall_s: float,
            sim_wall: float) -> dict[str, Any]:  # fmt: skip
    """The summary's ``timing``: wall-clock seconds of the run and of its simulation (with and
    without planning), simulated seconds, the safety check's and the fleet's share."""
    planning_s = summary["ego"]["planning_ms"] / 1000.0
    timing = {
        "wall_s": round(wall_s, 3),
        "simulation_wall_s": round(sim_wall, 3),
        "simulation_wall_without_planning_s": round(sim_wall - planning_s, 3),
        "simulated_s": round(rec.end_time, 3),
        "sim_s_per_wall_s": round(rec.end_time / sim_wall, 2) if sim_wall > 0 else None,
        "safety_check_s": round(rec.safety_s, 3),
        "sumo_step_s": round(rec.sumo_step_s, 3),
    }
    if fleet is not None:
        timing["fleet_loop_steps"] = fleet.stepped
        timing["fleet_planning_s"] = round(fleet.planning_s(), 3)
    return timing
