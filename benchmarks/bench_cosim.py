"""Co-simulation speed, strategy dcpp vs wait, on grid_town with 300+ cars, as JSON lines.

- ``{"bench": "cosim", "strategy": ...}``: one line per run (dcpp first, then wait), each in
  its own process (``process.run_isolated``): wall times, planning time, simulated seconds per
  wall second, the peak number of vehicles in the network during the blockage, the status;
- ``{"bench": "cosim_ratio", ...}``: dcpp / wait of the simulation loop's wall time without
  the planning time (target ≤ 1.25).

    python benchmarks/bench_cosim.py [--scenario benchmarks/grid_town_300.toml] [--seed 42]
                                     [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dcpp_sumo.run import folder as runs  # noqa: E402
from dcpp_sumo.run.process import run_isolated  # noqa: E402
from dcpp_sumo.study.scenario import load_scenario  # noqa: E402

STRATEGIES = ("dcpp", "wait")
"""Run in this order: dcpp first, so it, not wait, pays for anything the first run warms up."""
TARGET_RATIO = 1.25
TARGET_PEAK = 300


def peak_running(tripinfo, obstacle_ids: set[str], end: float) -> tuple[int, list[float]]:
    """The most vehicles in the network at once (everybody: background, ego, obstacles) while
    an obstacle stands, and that window [s]: from the first obstacle's insertion to the last
    one's removal (``depart``/``arrival`` of tripinfo.xml; still there at the end: ``end``)."""
    obstacles = tripinfo.loc[[i for i in tripinfo.index if i in obstacle_ids]]
    if obstacles.empty:
        return 0, []
    begin = float(obstacles["depart"].min())
    until = float(
        end
        if (~obstacles["arrived"]).any()
        else obstacles.loc[obstacles["arrived"], "arrival"].max()
    )
    changes: list[tuple[float, int]] = []
    for depart, arrival, arrived in tripinfo[["depart", "arrival", "arrived"]].itertuples(
        index=False
    ):
        if depart < 0:
            continue
        changes.append((depart, 1))
        if arrived:
            changes.append((arrival, -1))
    changes.sort(key=lambda c: (c[0], c[1]))  # arrivals of a step before its departures
    running, peak = 0, 0
    for t, change in changes:
        if t > until:
            break
        running += change
        if t >= begin:
            peak = max(peak, running)
    return peak, [round(begin, 3), round(until, 3)]


def bench_run(scenario, strategy: str, folder: Path) -> dict:
    started = time.perf_counter()
    summary = run_isolated(scenario, strategy, folder, replace=True)
    wall = time.perf_counter() - started
    line: dict = {
        "bench": "cosim",
        "scenario": scenario.name,
        "strategy": strategy,
        "seed": scenario.simulation.seed,
        "status": summary["status"],
        "wall_s": round(wall, 3),
    }
    if summary["status"] == "failed":
        line["error"] = summary.get("error")
        return line
    timing, ego, traffic = summary["timing"], summary["ego"], summary["traffic"]
    tripinfo = runs.read_tripinfo(folder / runs.TRIPINFO)
    peak, window = peak_running(tripinfo, {o.id for o in scenario.obstacles}, timing["simulated_s"])
    line |= {
        "run_wall_s": timing["wall_s"],
        "simulation_wall_s": timing["simulation_wall_s"],
        "simulation_wall_without_planning_s": timing["simulation_wall_without_planning_s"],
        "planning_ms": ego["planning_ms"],
        "simulated_s": timing["simulated_s"],
        "sim_s_per_wall_s": timing["sim_s_per_wall_s"],
        "peak_running": peak,
        "blockage_s": window,
        "vehicles": traffic["vehicles"],
        "arrived": traffic["arrived"],
        "teleports": traffic["teleports"],
        "ego_arrived": ego["arrived"],
    }
    return line


def ratio_line(lines: dict[str, dict]) -> dict:
    dcpp, wait = lines["dcpp"], lines["wait"]
    key = "simulation_wall_without_planning_s"
    ratio = (
        round(dcpp[key] / wait[key], 4) if key in dcpp and key in wait and wait[key] > 0 else None
    )
    peaks = [line.get("peak_running", 0) for line in lines.values()]
    return {
        "bench": "cosim_ratio",
        "measure": key,
        "dcpp_s": dcpp.get(key),
        "wait_s": wait.get(key),
        "ratio": ratio,
        "target_ratio": TARGET_RATIO,
        "peak_running_min": min(peaks),
        "target_peak_running": TARGET_PEAK,
        "ok": ratio is not None and ratio <= TARGET_RATIO and min(peaks) >= TARGET_PEAK,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "benchmarks" / "grid_town_300.toml")
    parser.add_argument("--seed", type=int, default=None, help="override simulation.seed")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="keep the run folders in OUT/dcpp and OUT/wait (replaced); default: a temporary "
        "folder, removed at the end",
    )
    args = parser.parse_args()
    scenario = load_scenario(args.scenario).with_overrides(seed=args.seed, strategies=STRATEGIES)
    with tempfile.TemporaryDirectory(prefix="bench_cosim_") as tmp:
        out = args.out if args.out is not None else Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        lines: dict[str, dict] = {}
        for strategy in STRATEGIES:
            print(f"running {scenario.name} with {strategy} ...", file=sys.stderr, flush=True)
            lines[strategy] = bench_run(scenario, strategy, out / strategy)
            print(json.dumps(lines[strategy]), flush=True)
    print(json.dumps(ratio_line(lines)), flush=True)
    return 1 if any(line["status"] == "failed" for line in lines.values()) else 0


if __name__ == "__main__":  # runs spawn their own processes: they re-import this module
    sys.exit(main())
