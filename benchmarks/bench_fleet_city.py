"""The automated fleet at city scale: the Hamburg test field with its own one-hour demand at
0 %, 10 % and 30 % automated, against plain SUMO, as JSON lines.

The scenario is ``benchmarks/hamburg_fleet.toml`` (TAVF-Hamburg of ../shared/networks beside
the repository, the route files of its ``run_simulation.sumocfg``: ~21,000 trips in one hour;
the ego and its double-parked car; parked vehicles appearing on the single-lane streets;
strategy ``dcpp``) with ``[fleet] automated_share`` set to each share and ``simulation.end``
to ``--end`` (default the full hour), written to a temporary folder. After a short warm-up run
(it fills the caches: the prepared net, the segment map), back to back in one invocation:

- ``{"bench": "fleet_city", "share": S}``: ``dcpp-sumo run SCENARIO --strategy dcpp`` as a
  whole, fresh process (wall and CPU [s] of it and its children), with the summary's figures:
  the simulation loop's wall time, SUMO's step within it, planning (the ego's and the
  fleet's), automated vehicles (in the run, at most at once), loop steps taken, requests,
  vehicles;
- ``{"bench": "fleet_city_plain_sumo"}``: SUMO's own binary on the 30 % run's
  ``sumo.sumocfg`` (the same net, demand, options and outputs: docs/runs.md, "Replaying a run
  with plain SUMO");
- ``{"bench": "fleet_city_ratio"}``: the 30 % run's wall time over the 0 % run's (target
  :data:`TARGET_FLEET_RATIO`) and over plain SUMO's (target :data:`TARGET_SUMO_RATIO`); the
  same of the simulation loops, and 10 % over 0 %.

    python benchmarks/bench_fleet_city.py [--end 3600] [--shares 0,0.1,0.3] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_run_overhead import compile_package, dcpp_sumo_command, timed, to_toml  # noqa: E402

from dcpp_sumo.network.netconvert import sumo_binary  # noqa: E402
from dcpp_sumo.run import folder as runs  # noqa: E402
from dcpp_sumo.study.scenario import load_scenario  # noqa: E402

SCENARIO = ROOT / "benchmarks" / "hamburg_fleet.toml"
SHARES = (0.0, 0.1, 0.3)
STRATEGY = "dcpp"
WARMUP_AFTER_EGO = 1.0
"""[s] The warm-up run ends this long after the ego departs (the end must be after it)."""
TARGET_FLEET_RATIO = 1.5
"""Wall time of the run at 30 % automated over the same run with no automated vehicle."""
TARGET_SUMO_RATIO = 2.0
"""Wall time of the run at 30 % automated over plain SUMO on its ``sumo.sumocfg``."""


def write_scenario(share: float, end: float, folder: Path) -> Path:
    """``hamburg_fleet.toml`` with ``automated_share`` and ``simulation.end`` set, as TOML in
    ``folder`` (its paths absolute: the resolved document)."""
    doc = load_scenario(SCENARIO).resolved()
    doc["name"] = f"{doc['name']}_{share:g}_{end:g}s"
    doc["fleet"] = {**doc.get("fleet", {}), "automated_share": float(share)}
    doc["simulation"]["end"] = float(end)
    path = folder / f"hamburg_fleet_{share:g}.toml"
    path.write_text(to_toml(doc), encoding="utf-8")
    load_scenario(path)  # it is valid
    return path


def run_once(scenario: Path, out: Path) -> tuple[float, float, dict]:
    """``dcpp-sumo run`` of ``scenario``: (wall [s], CPU [s], its summary)."""
    cmd = [*dcpp_sumo_command(), "run", str(scenario), "--strategy", STRATEGY,
           "--out", str(out), "--force"]  # fmt: skip
    wall, cpu, code = timed(cmd)
    if code != 0 or not runs.is_complete(out):
        raise SystemExit(f"{scenario.name}: the run failed (exit {code})")
    return wall, cpu, runs.read_summary(out)


def fleet_line(share: float, wall: float, cpu: float, summary: dict) -> dict:
    timing, fleet = summary.get("timing", {}), summary.get("fleet", {})
    planning = timing.get("simulation_wall_s", 0.0) - timing.get(
        "simulation_wall_without_planning_s", 0.0
    )
    planning += timing.get("fleet_planning_s", 0.0)
    return {
        "bench": "fleet_city", "share": share, "strategy": STRATEGY,
        "status": summary.get("status"), "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
        "simulation_wall_s": timing.get("simulation_wall_s"),
        "sumo_step_s": timing.get("sumo_step_s"), "planning_s": round(planning, 3),
        "simulated_s": timing.get("simulated_s"),
        "vehicles": summary.get("traffic", {}).get("vehicles"),
        "automated": fleet.get("automated", 0), "peak_automated": fleet.get("peak_automated"),
        "loop_steps": timing.get("fleet_loop_steps", 0), "requests": fleet.get("requests"),
        "resolved": fleet.get("resolved"),
    }  # fmt: skip


def _ratio(a: float | None, b: float | None) -> float | None:
    return round(a / b, 3) if a and b else None


def ratio_line(lines: dict[float, dict], plain: dict) -> dict:
    top, none = lines[max(lines)], lines[min(lines)]
    fleet_ratio, sumo_ratio = (
        _ratio(top["wall_s"], none["wall_s"]),
        _ratio(top["wall_s"], plain["wall_s"]),
    )
    out = {
        "bench": "fleet_city_ratio", "share": top["share"], "simulated_s": top["simulated_s"],
        "fleet_ratio": fleet_ratio,
        "fleet_ratio_simulation": _ratio(top["simulation_wall_s"], none["simulation_wall_s"]),
        "sumo_ratio": sumo_ratio, "fleet_ratio_cpu": _ratio(top["cpu_s"], none["cpu_s"]),
        "sumo_ratio_cpu": _ratio(top["cpu_s"], plain["cpu_s"]),
        "target_fleet_ratio": TARGET_FLEET_RATIO, "target_sumo_ratio": TARGET_SUMO_RATIO,
    }  # fmt: skip
    for share, line in sorted(lines.items()):
        if share not in (top["share"], none["share"]):
            out[f"fleet_ratio_{share:g}"] = _ratio(line["wall_s"], none["wall_s"])
    out["ok"] = bool(fleet_ratio and sumo_ratio and fleet_ratio <= TARGET_FLEET_RATIO
                     and sumo_ratio <= TARGET_SUMO_RATIO)  # fmt: skip
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--end", type=float, default=3600.0, help="simulation end [s]")
    parser.add_argument(
        "--shares",
        default=",".join(f"{s:g}" for s in SHARES),
        help="automated shares, comma-separated (the smallest: the reference)",
    )
    parser.add_argument("--keep", type=Path, help="keep the runs in this folder")
    args = parser.parse_args(argv)
    shares = [float(s) for s in args.shares.split(",")]
    if not (ROOT.parent / "shared" / "networks" / "TAVF-Hamburg").is_dir():
        raise SystemExit("TAVF-Hamburg not found in ../shared/networks beside the repository")
    # the runs' processes import this checkout's package (not an installed one)
    os.environ["PYTHONPATH"] = os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]
    )
    compile_package()
    with tempfile.TemporaryDirectory() as tmp:
        folder = args.keep or Path(tmp)
        folder.mkdir(parents=True, exist_ok=True)
        print("warm-up run (caches: prepared net, segment map) ...", file=sys.stderr)
        warmup = load_scenario(SCENARIO).ego.depart + WARMUP_AFTER_EGO
        run_once(write_scenario(max(shares), warmup, folder), folder / "warmup")
        lines: dict[float, dict] = {}
        for share in shares:
            print(f"share {share:g}, end {args.end:g} s ...", file=sys.stderr)
            out = folder / f"share-{share:g}"
            wall, cpu, summary = run_once(write_scenario(share, args.end, folder), out)
            lines[share] = fleet_line(share, wall, cpu, summary)
            print(json.dumps(lines[share]), flush=True)
        reference = folder / f"share-{max(shares):g}"
        print("plain sumo ...", file=sys.stderr)
        wall, cpu, code = timed([str(sumo_binary("sumo")), "-c", runs.SUMO_CONFIG], cwd=reference)
        plain = {"bench": "fleet_city_plain_sumo", "command": "sumo -c sumo.sumocfg",
                 "of_share": max(shares), "wall_s": round(wall, 3), "cpu_s": round(cpu, 3),
                 "exit_code": code}  # fmt: skip
        print(json.dumps(plain), flush=True)
        print(json.dumps(ratio_line(lines, plain)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
