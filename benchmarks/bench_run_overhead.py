"""A run against SUMO alone, and dcpp against wait, on a shared city net, as JSON lines.

The scenario is a bundled real-city scenario (``scenarios/doerpfeldstr.toml`` by default:
Doerpfeldstr, ~2,750 lanes) with its simulation and random trips lengthened to ``--end``
(700 s), written to a temporary folder. With dcpp_sumo's bytecode compiled (as an installed
package has it; ``--no-compile``: as found) and after one warm-up run (it fills the caches: the
prepared net, the random trips, the segment map; both sides then read the same demand):

- ``plain_sumo``: SUMO's own binary on the warm-up run's ``sumo.sumocfg`` (the same options,
  net, demand and ego as the run: docs/runs.md, "Replaying a run with plain SUMO");
- ``dcpp_sumo_run``: ``dcpp-sumo run SCENARIO --strategy baseline --out DIR`` as a whole,
  fresh process (CLI, validation, the run's own process, every output);

alternately, ``--repeat`` times each; then strategy ``dcpp`` and ``wait`` of the same scenario
(obstacle placed, same seed and demand), each through ``process.run_isolated``, alternately
``--repeat`` times, compared as ``bench_cosim.py`` compares them (the simulation loop's wall
time without the planning time). The last line gives both ratios and their targets.

    python benchmarks/bench_run_overhead.py [--scenario scenarios/doerpfeldstr.toml]
                                            [--end 700] [--repeat 3] [--keep DIR]
                                            [--no-compile]
"""

from __future__ import annotations

import argparse
import gzip
import json
import math
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_cosim import bench_run  # noqa: E402

from dcpp_sumo.network.netconvert import sumo_binary  # noqa: E402
from dcpp_sumo.run import folder as runs  # noqa: E402
from dcpp_sumo.study.scenario import load_scenario  # noqa: E402

DEFAULT_SCENARIO = ROOT / "scenarios" / "doerpfeldstr.toml"
TARGET_SUMO_RATIO = 1.5
"""``dcpp-sumo run --strategy baseline`` (whole process) / plain SUMO, at most."""
TARGET_DCPP_WAIT_RATIO = 1.25
"""dcpp / wait of the simulation loop's wall time without planning, at most."""
PAIR = ("dcpp", "wait")


# --- the scenario ------------------------------------------------------------------------------


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"no TOML for {v!r}")


def to_toml(doc: dict) -> str:
    """A resolved scenario document as TOML (tables, arrays of tables, inline tables)."""
    lines = [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in doc.items() if not _nested(v)]
    for name, value in doc.items():
        tables = [value] if isinstance(value, dict) else value if _nested(value) else []
        for table in tables:
            lines.append(f"[{name}]" if isinstance(value, dict) else f"[[{name}]]")
            lines += [f"{json.dumps(k)} = {_toml_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def _nested(value) -> bool:
    return isinstance(value, dict) or (
        isinstance(value, list) and bool(value) and all(isinstance(t, dict) for t in value)
    )


def write_scenario(base: Path, end: float, folder: Path) -> tuple[Path, dict]:
    """``base`` with ``simulation.end`` and the random trips' end set to ``end`` [s], as a
    TOML file in ``folder`` (paths absolute: the resolved document)."""
    doc = load_scenario(base).resolved()
    doc["name"] = f"{doc['name']}_{end:g}s"
    doc["simulation"]["end"] = float(end)
    trips = doc["demand"].get("random_trips")
    if trips is None:
        raise SystemExit(f"{base}: the benchmark needs random trips ([demand] random_trips)")
    trips["end"] = float(end)
    path = folder / "scenario.toml"
    path.write_text(to_toml(doc), encoding="utf-8")
    load_scenario(path)  # it is valid
    return path, doc


def lane_count(net: Path) -> int:
    opener = gzip.open if net.name.endswith(".gz") else open
    with opener(net, "rb") as f:
        return f.read().count(b"<lane ")


# --- timing subprocesses -----------------------------------------------------------------------


def compile_package() -> str:
    """Compile dcpp_sumo's bytecode (``__pycache__``, checked against each source's hash at
    every import) as an installation has it: pip compiles at install time, Python at the
    first import, but not where ``PYTHONDONTWRITEBYTECODE`` is set (some CI machines), where
    every process would compile every module again. Returns how the bytecode was found."""
    import dcpp_sumo

    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    package = Path(dcpp_sumo.__file__).parent
    cmd = [sys.executable, "-m", "compileall", "-q", "--invalidation-mode", "checked-hash",
           str(package)]  # fmt: skip
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    return "compiled"


def timed(cmd: list[str], cwd: Path | None = None) -> tuple[float, float, int]:
    """Run ``cmd`` to its end: (wall [s], CPU [s] of it and the processes it waited for, exit
    code)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                          text=True, check=False)  # fmt: skip
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-3:]
        print(f"FAIL {' '.join(cmd)}: exit {proc.returncode}: {' | '.join(tail)}", file=sys.stderr)
    return wall, cpu, proc.returncode


def dcpp_sumo_command() -> list[str]:
    """The ``dcpp-sumo`` console script beside this interpreter (else ``python -m``)."""
    script = Path(sys.executable).with_name("dcpp-sumo")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "dcpp_sumo.cli"]


def run_cli(scenario: Path, out: Path) -> tuple[float, float, int]:
    cmd = [*dcpp_sumo_command(), "run", str(scenario), "--strategy", "baseline",
           "--out", str(out), "--force"]  # fmt: skip
    return timed(cmd)


def _median(values: list[float]) -> float | None:
    return round(statistics.median(values), 3) if values else None


# --- the benchmark -----------------------------------------------------------------------------


def measure_overhead(scenario: Path, tmp: Path, repeat: int, lines: dict) -> None:
    """Warm-up, then plain SUMO and ``dcpp-sumo run`` alternately, ``repeat`` times each."""
    warm = tmp / "warmup"
    print("warm-up run (caches: prepared net, demand, segment map) ...", file=sys.stderr)
    wall, cpu, code = run_cli(scenario, warm)
    warm_summary = runs.read_summary(warm) if runs.is_complete(warm) else {}
    lines["warmup"] = {"bench": "run_overhead_warmup", "wall_s": round(wall, 3),
                       "exit_code": code, "status": warm_summary.get("status")}  # fmt: skip
    print(json.dumps(lines["warmup"]), flush=True)
    if code != 0 or not (warm / runs.SUMO_CONFIG).is_file():
        raise SystemExit(1)
    sumo = str(sumo_binary("sumo"))
    plain: dict[str, list[float]] = {"wall": [], "cpu": []}
    cli: dict[str, list[float]] = {"wall": [], "cpu": [], "run": [], "sim": [], "process": []}
    failures = 0
    for i in range(repeat):
        print(f"round {i + 1}/{repeat}: plain sumo, dcpp-sumo run ...", file=sys.stderr)
        wall, cpu, code = timed([sumo, "-c", runs.SUMO_CONFIG], cwd=warm)
        failures += code != 0
        plain["wall"].append(wall)
        plain["cpu"].append(cpu)
        out = tmp / "run"
        wall, cpu, code = run_cli(scenario, out)
        failures += code != 0
        cli["wall"].append(wall)
        cli["cpu"].append(cpu)
        if runs.is_complete(out):
            timing = runs.read_summary(out).get("timing", {})
            cli["run"].append(timing.get("wall_s", math.nan))
            cli["sim"].append(timing.get("simulation_wall_s", math.nan))
            cli["process"].append(timing.get("process_s", math.nan))
    lines["plain"] = {
        "bench": "plain_sumo",
        "command": "sumo -c sumo.sumocfg",
        "wall_s": _median(plain["wall"]),
        "cpu_s": _median(plain["cpu"]),
        "wall_samples_s": [round(v, 3) for v in plain["wall"]],
    }
    lines["cli"] = {
        "bench": "dcpp_sumo_run",
        "command": "dcpp-sumo run SCENARIO --strategy baseline --out DIR",
        "wall_s": _median(cli["wall"]),
        "cpu_s": _median(cli["cpu"]),
        "wall_samples_s": [round(v, 3) for v in cli["wall"]],
        "run_process_s": _median(cli["process"]),
        "run_wall_s": _median(cli["run"]),
        "simulation_wall_s": _median(cli["sim"]),
        "failures": failures,
    }
    print(json.dumps(lines["plain"]), flush=True)
    print(json.dumps(lines["cli"]), flush=True)


def measure_pair(scenario: Path, tmp: Path, repeat: int, lines: dict) -> None:
    """dcpp and wait of the same scenario, alternately, ``repeat`` times each."""
    sc = load_scenario(scenario).with_overrides(strategies=PAIR)
    per: dict[str, list[dict]] = {s: [] for s in PAIR}
    for i in range(repeat):
        for strategy in PAIR:
            print(f"round {i + 1}/{repeat}: {strategy} ...", file=sys.stderr)
            per[strategy].append(bench_run(sc, strategy, tmp / strategy))
    key = "simulation_wall_without_planning_s"
    for strategy, found in per.items():
        last = dict(found[-1])
        last["bench"] = "run_overhead_strategy"
        last[key] = _median([f[key] for f in found if key in f])
        last["samples_s"] = [f.get(key) for f in found]
        for drop in ("peak_running", "blockage_s"):  # bench_cosim's load check, not ours
            last.pop(drop, None)
        lines[strategy] = last
        print(json.dumps(last), flush=True)


def summary_line(lines: dict) -> dict:
    plain, cli = lines["plain"], lines["cli"]
    sumo_ratio = (
        round(cli["wall_s"] / plain["wall_s"], 3) if plain["wall_s"] and cli["wall_s"] else None
    )
    cpu_ratio = round(cli["cpu_s"] / plain["cpu_s"], 3) if plain["cpu_s"] and cli["cpu_s"] else None
    fastest = (
        round(min(cli["wall_samples_s"]) / min(plain["wall_samples_s"]), 3)
        if cli["wall_samples_s"] and plain["wall_samples_s"]
        else None
    )
    key = "simulation_wall_without_planning_s"
    dcpp, wait = lines["dcpp"].get(key), lines["wait"].get(key)
    medians_ratio = round(dcpp / wait, 3) if dcpp and wait else None
    # each round runs dcpp and wait back to back: the median of the rounds' own ratios is
    # what the load of the machine changes least (a busy round slows both of its runs)
    rounds = [a / b for a, b in zip(lines["dcpp"]["samples_s"], lines["wait"]["samples_s"],
                                    strict=False) if a and b]  # fmt: skip
    pair_ratio = round(_median(rounds), 3) if rounds else None
    failed = [s for s in PAIR if lines[s]["status"] == "failed"] + (["baseline"] * cli["failures"])
    return {
        "bench": "run_overhead_summary",
        "scenario": lines["scenario"],
        "lanes": lines["lanes"],
        "simulated_s": lines["end"],
        "plain_sumo_s": plain["wall_s"],
        "dcpp_sumo_run_s": cli["wall_s"],
        "sumo_ratio": sumo_ratio,
        "target_sumo_ratio": TARGET_SUMO_RATIO,
        "sumo_cpu_ratio": cpu_ratio,
        "sumo_ratio_fastest": fastest,
        "dcpp_s": dcpp,
        "wait_s": wait,
        "dcpp_wait_ratio": pair_ratio,
        "dcpp_wait_round_ratios": [round(r, 3) for r in rounds],
        "dcpp_wait_ratio_of_medians": medians_ratio,
        "target_dcpp_wait_ratio": TARGET_DCPP_WAIT_RATIO,
        "failed": failed,
        "ok": (
            not failed
            and sumo_ratio is not None
            and sumo_ratio <= TARGET_SUMO_RATIO
            and pair_ratio is not None
            and pair_ratio <= TARGET_DCPP_WAIT_RATIO
        ),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add = parser.add_argument
    add(
        "--scenario",
        type=Path,
        default=DEFAULT_SCENARIO,
        help="base scenario with random trips (default: scenarios/doerpfeldstr.toml)",
    )
    add(
        "--end",
        type=float,
        default=700.0,
        help="simulated seconds (and random trips until then; default 700)",
    )
    add(
        "--repeat",
        type=int,
        default=3,
        help="timed repetitions of each measurement (medians; default 3)",
    )
    add("--keep", type=Path, default=None, help="keep the scenario and run folders here (replaced)")
    add(
        "--no-compile",
        action="store_true",
        help="leave the package's bytecode as found (default: compile it first, as installed)",
    )
    args = parser.parse_args()
    if args.repeat < 1 or not args.end > 0:
        parser.error("--repeat must be at least 1 and --end positive")
    with tempfile.TemporaryDirectory(prefix="bench_run_overhead_") as tmp_name:
        tmp = Path(tmp_name)
        if args.keep is not None:
            shutil.rmtree(args.keep, ignore_errors=True)
            args.keep.mkdir(parents=True)
            tmp = args.keep
        scenario, doc = write_scenario(args.scenario, args.end, tmp)
        net = Path(doc["network"]["net"])
        lines: dict = {"scenario": doc["name"], "end": args.end, "lanes": lane_count(net)}
        bytecode = "as found" if args.no_compile else compile_package()
        setup = {"bench": "run_overhead_setup", "scenario": doc["name"], "net": net.name,
                 "lanes": lines["lanes"], "simulated_s": args.end, "repeat": args.repeat,
                 "cpus": os.cpu_count(), "bytecode": bytecode}  # fmt: skip
        print(json.dumps(setup), flush=True)
        measure_overhead(scenario, tmp, args.repeat, lines)
        measure_pair(scenario, tmp, args.repeat, lines)
    summary = summary_line(lines)
    print(json.dumps(summary), flush=True)
    return 1 if summary["failed"] else 0


if __name__ == "__main__":  # runs spawn their own processes: they re-import this module
    sys.exit(main())
