"""Fleet overhead: automated vehicles with their own Algorithm 1 loops and a shared control
centre, against the same run without automated vehicles, as JSON lines.

The scenario is ``benchmarks/grid_town_300.toml`` (grid_town with 300+ cars in the network:
its route-file demand) with the fleet tables of ``scenarios/grid_town_fleet.toml`` (parked
vehicles appearing on the single-lane streets, a control centre of ``--operators``) and
``[fleet] automated_share = --share`` (0.17: ~350 automated vehicles in the run, up to ~80
in the network at once), and the same run with ``automated_share = 0`` (the ego alone asks
the centre; the human drivers overtake the parked vehicles through the oncoming lane). Each
run is a separate process (``process.run_isolated``).

- ``{"bench": "fleet", "share": ...}``: per run: the simulation loop's wall time, the time
  spent in FindPathCandidates (the ego's and the fleet's), automated vehicles (in the run, and
  at most at once), requests, loop steps taken (the per-step cost: they grow with the vehicles
  in assistance, not with the fleet), vehicles in the run, mean time loss;
- ``{"bench": "fleet_ratio", ...}``: the fleet run's loop wall time over the run without
  automated vehicles, with and without planning (target ≤ 1.5).

    python benchmarks/bench_fleet.py [--share 0.17] [--end 700] [--operators 4]
                                     [--strategy dcpp|wait] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dcpp_sumo.run.process import run_isolated  # noqa: E402
from dcpp_sumo.study.scenario import load_scenario, parse_scenario  # noqa: E402

CITY = ROOT / "benchmarks" / "grid_town_300.toml"
FLEET = ROOT / "scenarios" / "grid_town_fleet.toml"
FLEET_TABLES = ("obstacle_process", "operators", "link")
TARGET_RATIO = 1.5


def _scenario(share: float, end: float, operators: int):
    base, fleet = load_scenario(CITY), load_scenario(FLEET).resolved()
    doc = base.resolved()
    doc.update({k: fleet[k] for k in FLEET_TABLES})
    doc["operators"]["count"] = operators
    doc["fleet"] = {"automated_share": share}
    doc["simulation"]["end"] = end
    return parse_scenario(doc, str(base.source))


def one(share: float, end: float, operators: int, strategy: str, out: Path) -> dict:
    scenario = _scenario(share, end, operators)
    summary = run_isolated(scenario, strategy, out / f"share-{share:g}")
    timing, fleet = summary.get("timing", {}), summary.get("fleet", {})
    planning = timing.get("simulation_wall_s", 0.0) - timing.get(
        "simulation_wall_without_planning_s", 0.0
    )
    planning += timing.get("fleet_planning_s", 0.0)  # the fleet's vehicles' FindPathCandidates
    return {
        "bench": "fleet",
        "share": share,
        "strategy": strategy,
        "status": summary["status"],
        "wall_s": timing.get("simulation_wall_s"),
        "planning_s": round(planning, 3),
        "wall_without_planning_s": round(timing.get("simulation_wall_s", 0.0) - planning, 3),
        "simulated_s": timing.get("simulated_s"),
        "automated": fleet.get("automated"),
        "peak_automated": fleet.get("peak_automated", 1),
        "requests": fleet.get("requests"),
        "resolved": fleet.get("resolved"),
        "loop_steps": timing.get("fleet_loop_steps", 0),
        "vehicles": summary.get("traffic", {}).get("vehicles"),
        "mean_time_loss_s": summary.get("traffic", {}).get("mean_time_loss_s"),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--share", type=float, default=0.17)
    parser.add_argument("--end", type=float, default=700.0)
    parser.add_argument("--operators", type=int, default=4)
    parser.add_argument("--strategy", default="dcpp", choices=("dcpp", "wait"))
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or Path(tmp)
        rows = [one(s, args.end, args.operators, args.strategy, out) for s in (args.share, 0.0)]
    for row in rows:
        print(json.dumps(row), flush=True)
    fleet, alone = rows
    ratio = fleet["wall_s"] / alone["wall_s"]
    ratio_np = fleet["wall_without_planning_s"] / alone["wall_without_planning_s"]
    print(json.dumps({"bench": "fleet_ratio", "strategy": args.strategy,
                      "peak_automated": fleet["peak_automated"], "ratio": round(ratio, 3),
                      "ratio_without_planning": round(ratio_np, 3), "target": TARGET_RATIO,
                      "ok": ratio <= TARGET_RATIO}))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
