"""What the co-simulation costs beside SUMO, per strategy, measured back to back, as JSON lines.

One invocation runs, one after another on the same demand (default
``benchmarks/grid_town_300.toml``): ``baseline`` (each run in its own process,
``process.run_isolated``), plain SUMO on that run folder's ``sumo.sumocfg`` (SUMO's own binary:
the same net, demand, ego and options), ``wait``, ``dcpp``, and a fleet run (``dcpp`` with
the fleet tables of ``scenarios/grid_town_fleet.toml`` and ``[fleet] automated_share =
--share``; not with ``--no-fleet``), and plain SUMO on the wait run folder's ``sumo.sumocfg``
(``plain_sumo_obstacle``: the same traffic with the obstacle standing as a stop as long as it
stood in the run, the ego an ordinary car waiting behind it) and on the fleet run's
(``plain_sumo_fleet``: its obstacles, those the obstacle process made included, as stops);
and the wait run folder's configuration stepped through libsumo by a bare loop
(``libsumo_obstacle``: what libsumo itself costs beside SUMO's binary).
Ratios are only meaningful within one invocation (the machine's load changes). The real-city
case: ``--scenario benchmarks/bologna_pasubio_demand.toml --no-fleet`` (Bologna Pasubio with
its own demand).

- ``{"bench": "cosim_cost", "run": ...}``: per run the wall and CPU time [s] of its process,
  the ratio of both to plain SUMO, and (dcpp-sumo runs) the simulation loop's wall time, the
  time inside SUMO's steps (``timing.sumo_step_s``), the planning time, and
  ``ours_ms_per_sim_s``: the loop's time outside SUMO's steps and outside planning per
  simulated second [ms/s];
- ``{"bench": "cosim_cost_ratio", ...}``: ``dcpp`` / ``wait`` and ``wait`` / plain SUMO (wall
  of the runs' processes) against the targets (≤ 1.15, ≤ 1.3), ``wait`` / plain SUMO with
  the obstacle (``wait_vs_plain_obstacle``), the bare libsumo loop over that and ``wait``
  over it (``libsumo_vs_plain_obstacle``, ``wait_vs_libsumo_obstacle``), and the fleet run /
  its replay in plain SUMO (``fleet_vs_its_replay``).

    python benchmarks/bench_cosim_cost.py [--scenario benchmarks/grid_town_300.toml]
                                          [--end S] [--share 0.3] [--no-fleet] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dcpp_sumo.run.process import run_isolated  # noqa: E402
from dcpp_sumo.study.scenario import load_scenario, parse_scenario  # noqa: E402

FLEET = ROOT / "scenarios" / "grid_town_fleet.toml"
FLEET_TABLES = ("obstacle_process", "operators", "link")
TARGET_DCPP_VS_WAIT = 1.15
TARGET_WAIT_VS_PLAIN = 1.3


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def scenarios(path: Path, end: float | None, share: float):
    """The scenario (shortened to ``end`` [s] when given) and its fleet variant."""
    base = load_scenario(path)
    doc = base.resolved()
    if end is not None:
        doc["simulation"]["end"] = end
    plain = parse_scenario(dict(doc), str(base.source))
    fleet_doc = dict(doc)
    fleet = load_scenario(FLEET).resolved()
    fleet_doc.update({k: fleet[k] for k in FLEET_TABLES})
    fleet_doc["fleet"] = {"automated_share": share}
    return plain, parse_scenario(fleet_doc, str(base.source))


def run_line(name: str, scenario, strategy: str, folder: Path) -> dict:
    """One dcpp-sumo run in its own process, timed."""
    cpu, started = _cpu_children(), time.perf_counter()
    summary = run_isolated(scenario, strategy, folder, replace=True)
    wall, cpu = time.perf_counter() - started, _cpu_children() - cpu
    line = {"bench": "cosim_cost", "run": name, "strategy": strategy, "status": summary["status"],
            "wall_s": round(wall, 3), "cpu_s": round(cpu, 3)}  # fmt: skip
    timing = summary.get("timing")
    if not timing:
        return line
    planning = timing["simulation_wall_s"] - timing["simulation_wall_without_planning_s"]
    planning += timing.get("fleet_planning_s", 0.0)
    ours = timing["simulation_wall_s"] - timing["sumo_step_s"] - planning
    line |= {
        "simulation_wall_s": timing["simulation_wall_s"],
        "sumo_step_s": timing["sumo_step_s"],
        "planning_s": round(planning, 3),
        "simulated_s": timing["simulated_s"],
        "ours_ms_per_sim_s": round(1000.0 * ours / timing["simulated_s"], 2),
    }
    if "fleet" in summary:
        line["automated"] = summary["fleet"].get("automated")
        line["fleet_loop_steps"] = timing.get("fleet_loop_steps")
    return line


def _reference_line(name: str, command: list[str], words: str, folder: Path) -> dict:
    """``command`` run in ``folder`` in a process of its own, timed (wall and CPU [s])."""
    cpu, started = _cpu_children(), time.perf_counter()
    proc = subprocess.run(command, cwd=folder, stdout=subprocess.DEVNULL,
                          stderr=subprocess.DEVNULL, check=False)  # fmt: skip
    wall, cpu = time.perf_counter() - started, _cpu_children() - cpu
    return {"bench": "cosim_cost", "run": name, "command": words, "folder": folder.name,
            "status": "ok" if proc.returncode == 0 else f"exit {proc.returncode}",
            "wall_s": round(wall, 3), "cpu_s": round(cpu, 3)}  # fmt: skip


def plain_line(folder: Path, name: str = "plain_sumo") -> dict:
    """SUMO's own binary on the run folder's ``sumo.sumocfg`` (its replay: the obstacles
    stand as stops for the time they stood in the run, the ego is an ordinary car); the
    replay's outputs go beside the run's (``replay-`` prefix)."""
    command = ["sumo", "-c", str(folder / "sumo.sumocfg")]
    return _reference_line(name, command, "sumo -c sumo.sumocfg", folder)


BARE_LIBSUMO = """
import sys
import libsumo
libsumo.start(["sumo", "-c", sys.argv[1], "--output-prefix", "bare-"])
end = float(sys.argv[2])
while libsumo.simulation.getTime() < end - 1e-9:
    libsumo.simulationStep()
libsumo.close()
"""


def bare_libsumo_line(folder: Path, end: float, name: str) -> dict:
    """The run folder's ``sumo.sumocfg`` stepped through libsumo to ``end`` [s] by a bare
    loop in a process of its own (no subscription, no Python work between the steps): what
    libsumo itself costs beside SUMO's binary."""
    command = [sys.executable, "-c", BARE_LIBSUMO, str(folder / "sumo.sumocfg"), f"{end:g}"]
    return _reference_line(name, command, "libsumo loop on sumo.sumocfg", folder)


def _ratio(lines: dict, run: str, reference: str) -> float | None:
    """Wall time of ``run`` over ``reference``'s (None without both)."""
    if run not in lines or reference not in lines or lines[reference]["wall_s"] <= 0:
        return None
    return round(lines[run]["wall_s"] / lines[reference]["wall_s"], 3)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--scenario", type=Path, default=ROOT / "benchmarks" / "grid_town_300.toml")
    parser.add_argument("--end", type=float, default=None, help="simulated end [s]")
    parser.add_argument("--share", type=float, default=0.3, help="fleet run's automated share")
    parser.add_argument("--no-fleet", action="store_true", help="no fleet run")
    parser.add_argument("--out", type=Path, default=None, help="keep the run folders here")
    args = parser.parse_args()
    scenario, fleet = scenarios(args.scenario, args.end, args.share)
    with tempfile.TemporaryDirectory(prefix="bench_cosim_cost_") as tmp:
        out = args.out if args.out is not None else Path(tmp)
        out.mkdir(parents=True, exist_ok=True)
        lines = {"baseline": run_line("baseline", scenario, "baseline", out / "baseline")}
        lines["plain_sumo"] = plain_line(out / "baseline")
        for strategy in ("wait", "dcpp"):
            lines[strategy] = run_line(strategy, scenario, strategy, out / strategy)
        lines["plain_sumo_obstacle"] = plain_line(out / "wait", "plain_sumo_obstacle")
        lines["libsumo_obstacle"] = bare_libsumo_line(
            out / "wait", scenario.simulation.end, "libsumo_obstacle"
        )
        if not args.no_fleet:
            lines["fleet"] = run_line("fleet", fleet, "dcpp", out / "fleet")
            lines["plain_sumo_fleet"] = plain_line(out / "fleet", "plain_sumo_fleet")
    plain = lines["plain_sumo"]
    for line in lines.values():
        if plain["wall_s"] > 0:
            line["wall_vs_plain"] = round(line["wall_s"] / plain["wall_s"], 3)
            line["cpu_vs_plain"] = round(line["cpu_s"] / max(plain["cpu_s"], 1e-9), 3)
        print(json.dumps(line), flush=True)
    dcpp_wait = round(lines["dcpp"]["wall_s"] / lines["wait"]["wall_s"], 3)
    wait_plain = lines["wait"]["wall_vs_plain"]
    print(json.dumps({
        "bench": "cosim_cost_ratio", "scenario": scenario.name,
        "dcpp_vs_wait": dcpp_wait, "target_dcpp_vs_wait": TARGET_DCPP_VS_WAIT,
        "wait_vs_plain": wait_plain, "target_wait_vs_plain": TARGET_WAIT_VS_PLAIN,
        "wait_vs_plain_obstacle": _ratio(lines, "wait", "plain_sumo_obstacle"),
        "libsumo_vs_plain_obstacle": _ratio(lines, "libsumo_obstacle", "plain_sumo_obstacle"),
        "wait_vs_libsumo_obstacle": _ratio(lines, "wait", "libsumo_obstacle"),
        "fleet_vs_plain": lines["fleet"]["wall_vs_plain"] if "fleet" in lines else None,
        "fleet_vs_its_replay": _ratio(lines, "fleet", "plain_sumo_fleet"),
        "ok": dcpp_wait <= TARGET_DCPP_VS_WAIT and wait_plain <= TARGET_WAIT_VS_PLAIN,
    }), flush=True)  # fmt: skip
    return 1 if any(line["status"] == "failed" for line in lines.values()) else 0


if __name__ == "__main__":  # runs spawn their own processes: they re-import this module
    sys.exit(main())
