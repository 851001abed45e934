"""Our Phase II against the CommonRoad reactive planner on the same exported CommonRoad scenes.

Static scenes: the real-street parked-car scenes of ``tests/real_streets.py`` (the shared
``real_street_check.py``'s), planned with ``dcpp-sumo plan`` in this process and exported
with ``export commonroad``. Traffic scenes: the assistance requests of a run or sweep folder
(``--traffic DIR``), exported the same way. Both planners read the same ``scenario.xml``:
ours through ``plan --commonroad``'s import (its moving obstacles left out: Phase II plans
a path in a static map, the co-simulation times it with gap checks), the reactive planner
through commonroad-io (``dcpp_sumo.commonroad.reactive``: configuration in
benchmarks/README.md and docs/commonroad.md).

Every result gets the same independent check, written here on the CommonRoad scenario with
shapely only: footprint ≥ 0.1 m from every static obstacle, the end past the obstacle
(nearer the goal than the obstacle less half its length), heading change ≤ 1.15 / R_min over
≥ 0.4 m of driving in one direction, ≤ obstacle length + 30 m with the centre on a lanelet
heading the other way. The reactive planner's timed trajectory is also checked against the
dynamic obstacles (``dynamic_contacts``). One JSON line per planner and net.

    python benchmarks/bench_vs_commonroad.py [--scenes 5] [--traffic SWEEP_DIR] [--networks DIR]
        [--start-speed M/S] [--time-limit S] [--check-only]

A last line reports the drivability checker's verdicts on every candidate of every exported
scene against our own clearance and ODD-modification figures (``disagreements``: 0 expected).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
warnings.filterwarnings("ignore", "Call to deprecated create function", DeprecationWarning)

from shapely import affinity  # noqa: E402
from shapely.geometry import Point, Polygon  # noqa: E402

from tests import real_streets  # noqa: E402

PROFILE = ROOT / "odd_profiles" / "urban.toml"
VEHICLE = real_streets.VEHICLE


def footprint(x, y, yaw, length, width) -> Polygon:
    box = Polygon([(-length / 2, -width / 2), (length / 2, -width / 2),
                   (length / 2, width / 2), (-length / 2, width / 2)])  # fmt: skip
    return affinity.translate(affinity.rotate(box, yaw, origin=(0, 0), use_radians=True), x, y)


def oncoming_metres(scenario, path) -> float:
    """Metres with the centre on a lanelet whose direction there opposes the path's."""
    total = 0.0
    for p, q in itertools.pairwise(path):
        step = math.hypot(q[0] - p[0], q[1] - p[1])
        if step < 1e-6:
            continue
        mid = Point((p[0] + q[0]) / 2, (p[1] + q[1]) / 2)
        ids = scenario.lanelet_network.find_lanelet_by_position([[mid.x, mid.y]])[0]
        heading = math.atan2(q[1] - p[1], q[0] - p[0])
        for lid in ids:
            centre = scenario.lanelet_network.find_lanelet_by_id(lid).center_vertices
            i = min(range(len(centre) - 1), key=lambda k: Point(centre[k]).distance(mid))
            d = centre[i + 1] - centre[i]
            turn = math.atan2(d[1], d[0]) - heading
            if math.cos(turn) < 0:
                total += step
                break
    return total


def check(scenario, problem, path) -> list[str]:
    """Why ``path`` ([x, y, yaw, dir] of the centre) fails; empty when valid."""
    length, width, radius = VEHICLE
    obstacles = [o.occupancy_at_time(0).shape.shapely_object for o in scenario.static_obstacles]
    goal = problem.goal.state_list[0].position.shapely_object.centroid
    start = Point(path[0][:2])
    why = []
    near = [o for o in obstacles if o.distance(start) < 30]
    clear = min((footprint(*q[:3], length, width).distance(o) for q in path for o in near),
                default=math.inf)  # fmt: skip
    if clear < real_streets.MIN_CLEARANCE:
        why.append("clearance")
    end = Point(path[-1][:2])
    ahead = min(near, key=lambda o: o.distance(start), default=None)
    if ahead is not None:
        half = math.sqrt(ahead.minimum_rotated_rectangle.area) / 2
        if end.distance(goal) >= ahead.centroid.distance(goal) - half:
            why.append("ends before the obstacle")
    if real_streets.heading_rate(path) > real_streets.KAPPA_SLACK / radius:
        why.append("heading change")
    if oncoming_metres(scenario, path) > real_streets.OBSTACLE_LENGTH + real_streets.ONCOMING_EXTRA:
        why.append("oncoming lane too long")
    return why


def dynamic_contacts(scenario, poses) -> int:
    """Time steps at which the footprint overlaps a dynamic obstacle's occupancy."""
    length, width, _ = VEHICLE
    hits = 0
    for k, x, y, yaw, _ in poses:
        me = footprint(x, y, yaw, length, width)
        for o in scenario.dynamic_obstacles:
            occ = o.occupancy_at_time(k)
            if occ is not None and occ.shape.shapely_object.intersects(me):
                hits += 1
                break
    return hits


def ours(scene_xml: Path, scenario, problem) -> dict:
    """Phase II on the imported scenario: planning time and the best valid candidate."""
    from dcpp_sumo.commonroad.importer import request_of
    from dcpp_sumo.dcpp import candidates, odd
    from dcpp_sumo.dcpp.planning import Vehicle
    from dcpp_sumo.errors import DcppError

    t0 = time.perf_counter()
    try:
        r = request_of(scene_xml, VEHICLE[0])
        found = candidates.find_path_candidates(
            r.segment_map, r.obstacles, odd.load_profile(PROFILE), r.ego, r.target,
            vehicle=Vehicle(*VEHICLE), start_pose=r.start, road_users=r.road_users,
        )  # fmt: skip
    except DcppError as exc:
        return {"ms": (time.perf_counter() - t0) * 1000, "valid": False,
                "why": ["zero candidates" if "Zero" in str(exc) else
                        f"error ({str(exc).rsplit(': ', 1)[-1]})"]}  # fmt: skip
    ms = (time.perf_counter() - t0) * 1000
    doc = candidates.to_json(found)
    problems = [check(scenario, problem, c["path"]) for c in doc["candidates"]]
    valid = any(not p for p in problems)
    return {"ms": ms, "valid": valid, "why": [] if valid else problems[0]}


def reactive_run(scenario, problem, start_speed: float | None, time_limit: float) -> dict:
    import copy

    from dcpp_sumo.commonroad import reactive

    if start_speed is not None:
        problem = copy.deepcopy(problem)
        problem.initial_state.velocity = start_speed
    r = reactive.drive(scenario, problem, *VEHICLE, time_limit=time_limit)
    if not r.reached:
        return {"ms": r.wall_s * 1000, "valid": False, "why": [r.failure or "goal not reached"]}
    path = [[x, y, yaw, 1 if v >= 0 else -1] for _, x, y, yaw, v in r.poses]
    why = check(scenario, problem, path)
    contacts = dynamic_contacts(scenario, r.poses)
    if contacts:
        why.append("dynamic obstacle contact")
    return {"ms": r.wall_s * 1000, "valid": not why, "why": why}


def scene_disagreements(folder: Path) -> tuple[int, list[str]]:
    """The candidates of one exported scene and where the checker contradicts our figures."""
    from commonroad.common.file_reader import CommonRoadFileReader
    from commonroad.common.solution import CommonRoadSolutionReader

    from dcpp_sumo.commonroad import check as cr_check

    scenario, _ = CommonRoadFileReader(str(folder / "scenario.xml")).open()
    meta = json.loads((folder / "meta.json").read_text())
    trajs = {
        c["rank"]: CommonRoadSolutionReader.open(str(folder / c["solution"]))
        .planning_problem_solutions[0]
        .trajectory
        for c in meta["candidates"]
    }
    return len(trajs), cr_check.disagreements(scenario, meta, trajs)


def agreement(folders: list[Path]) -> dict:
    """The drivability checker's verdicts against our clearance and ODD-modification figures,
    for every candidate of every exported scene (``check.disagreements``), each scene in a
    process of its own: the checker's triangulation (the ``triangle`` library) can crash the
    process on some lanelet networks, which is then counted, not fatal."""
    candidates, wrong, crashed = 0, [], []
    for folder in folders:
        run = subprocess.run([sys.executable, __file__, "--check-one", str(folder)],
                             capture_output=True, text=True)  # fmt: skip
        lines = [ln for ln in run.stdout.splitlines() if ln.startswith("{")]
        if run.returncode != 0 or not lines:
            crashed.append(f"{folder.name} (exit {run.returncode})")
            continue
        one = json.loads(lines[-1])
        candidates += one["candidates"]
        wrong += [f"{folder.name} {w}" for w in one["disagreements"]]
    return {"bench": "vs_commonroad", "check": "drivability checker vs our figures",
            "scenes": len(folders) - len(crashed), "candidates": candidates,
            "disagreements": len(wrong), "first": wrong[:3],
            "checker_crashed": crashed}  # fmt: skip


def _p(values, q):
    if not values:
        return None
    return round(sorted(values)[min(len(values) - 1, int(q * len(values)))], 1)


def summarise(rows: list[dict]) -> list[dict]:
    out = []
    groups = defaultdict(list)
    for r in rows:
        groups[(r["planner"], r["net"], r["kind"])].append(r)
    for (planner, net, kind), mine in sorted(groups.items()):
        ms = [r["ms"] for r in mine]
        causes = Counter(w.split(":")[0] for r in mine if not r["valid"] for w in r["why"][:1])
        out.append({
            "bench": "vs_commonroad", "planner": planner, "net": net, "scenes": kind,
            "valid": sum(r["valid"] for r in mine), "total": len(mine),
            "median_ms": round(statistics.median(ms), 1), "p95_ms": _p(ms, 0.95),
            "failures": dict(causes.most_common(3)),
        })  # fmt: skip
    return out


def static_scenes(networks: Path, count: int, out: Path) -> list[tuple[str, Path]]:
    """Plan each real-street scene (ours, as `plan` does) and export it; (net name, xml)."""
    from dcpp_sumo.commonroad import export, scenes
    from dcpp_sumo.dcpp import candidates, odd
    from dcpp_sumo.errors import DcppError
    from dcpp_sumo.network.segments import load_segment_map

    profile = odd.load_profile(PROFILE)
    out.mkdir(parents=True, exist_ok=True)
    found = []
    for name in real_streets.NETS:
        picked = real_streets.all_scenes(networks, count, [name])
        if not picked:
            continue
        m = load_segment_map(picked[0].net)
        for i, scene in enumerate(picked):
            try:  # the goal region comes from our candidates' end: where the target lies
                result = real_streets.plan(scene, m, profile)
            except DcppError:
                continue
            path = out / f"{name}-{i}.json"
            path.write_text(json.dumps(candidates.to_json(result)))
            s = scenes.plan_scene(path, scene.net)
            written = export.write_scene(s, m, out, i)
            found.append((name, written.scenario))
    return found


def traffic_scenes(folder: Path, out: Path) -> list[tuple[str, Path]]:
    from dcpp_sumo.commonroad.commands import export

    written = export(folder, out, None, (), True)
    return [(w.meta["scenario_id"].split("_")[1].split("-")[0], w.scenario) for w in written]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--networks", type=Path, default=ROOT.parent / "shared" / "networks")
    ap.add_argument("--scenes", type=int, default=5, help="street lanes per net, two gaps each")
    ap.add_argument("--traffic", type=Path, help="a run or sweep folder with dcpp requests")
    ap.add_argument(
        "--time-limit",
        type=float,
        default=120.0,
        metavar="S",
        help="wall seconds the reactive planner gets per scene (default 120)",
    )
    ap.add_argument(
        "--start-speed",
        type=float,
        metavar="M/S",
        help="the reactive planner starts at this speed (default: the scene's)",
    )
    ap.add_argument(
        "--planners",
        default="dcpp,reactive",
        help="comma-separated planners to run: dcpp, reactive (default both)",
    )
    ap.add_argument("--check-only", action="store_true", help="export and check; no planners")
    ap.add_argument("--check-one", type=Path, help=argparse.SUPPRESS)  # agreement's child
    args = ap.parse_args(argv)
    planners = [p for p in args.planners.split(",") if p]
    if not planners or set(planners) - {"dcpp", "reactive"}:
        ap.error(f"--planners: dcpp and/or reactive, got {args.planners!r}")
    if args.check_one:
        count, wrong = scene_disagreements(args.check_one)
        print(json.dumps({"candidates": count, "disagreements": wrong}), flush=True)
        return 0
    from commonroad.common.file_reader import CommonRoadFileReader

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        todo = []
        if args.scenes > 0:
            found = static_scenes(args.networks, args.scenes, Path(tmp) / "s")
            todo += [("static", *s) for s in found]
        if args.traffic:
            todo += [("traffic", *s) for s in traffic_scenes(args.traffic, Path(tmp) / "t")]
        for kind, net, xml in [] if args.check_only else todo:
            scenario, problems = CommonRoadFileReader(str(xml)).open()
            problem = next(iter(problems.planning_problem_dict.values()))
            results = {}
            if "dcpp" in planners:
                results["dcpp"] = ours(xml, scenario, problem)
            if "reactive" in planners:
                results["reactive"] = reactive_run(
                    scenario, problem, args.start_speed, args.time_limit
                )
            for planner, row in results.items():
                rows.append(row | {"planner": planner, "net": net, "kind": kind})
                state = "ok" if row["valid"] else f"FAIL {row['why']}"
                print(f"{planner} {xml.parent.name}: {row['ms']:.0f} ms {state}", file=sys.stderr,
                      flush=True)  # fmt: skip
        for line in summarise(rows):
            print(json.dumps(line), flush=True)
        print(json.dumps(agreement([xml.parent for _, _, xml in todo])), flush=True)
    return 0


if __name__ == "__main__":
    import os

    code = main()
    sys.stdout.flush()
    os._exit(code)  # OMPL's and the collision checker's bindings report leaks at shutdown
