"""Sweep benchmarks: scaling with workers, the runner's overhead per run, expansion of 100,000 runs.

Prints JSON lines:

- ``sweep_scaling``: the same sweep (default ``sweeps/smoke.toml``, 8 runs) with 1 worker and
  with 2, into fresh folders; runs per minute of each and the ratio (target ≥ 1.7 on 2 cores).
- ``sweep_overhead``: from the 1-worker sweep, the sweep's wall time less the run processes'
  own wall time (``timing.process_s``), per run, as a share of the mean run (target ≤ 3 %).
- ``sweep_expansion``: ``--dry-run`` work (load, validate, expand, ids) of a sweep with at least
  100,000 rows, in a fresh process: seconds and peak memory (targets ≤ 5 s, ≤ 500 MB).

Run it on an otherwise idle machine: ``python benchmarks/bench_sweep.py``.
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


def timed_sweep(path: Path, out: Path, workers: int) -> dict:
    """The sweep into ``out`` with a cold demand cache of its own (the run processes read
    ``$DCPP_SUMO_CACHE``), so both worker counts pay the same demand generation."""
    import os

    from dcpp_sumo.run import folder as runs
    from dcpp_sumo.sweep import execute, spec

    os.environ["DCPP_SUMO_CACHE"] = str(out.parent / f"cache-{workers}")
    sweep = spec.load_sweep(path)
    started = time.perf_counter()
    outcome = execute.run_sweep(sweep, out, workers=workers)
    wall = time.perf_counter() - started
    processes = [
        runs.read_summary(d)["timing"].get("process_s", 0.0)
        for d in (out / execute.RUNS_DIR).iterdir()
        if not d.name.startswith(".")
    ]
    n = sum(outcome.statuses.values())
    return {
        "workers": workers,
        "runs": n,
        "failed": outcome.failed,
        "wall_s": round(wall, 3),
        "runs_per_min": round(n / wall * 60.0, 3),
        "process_s_total": round(sum(processes), 3),
        "process_s_mean": round(sum(processes) / max(len(processes), 1), 3),
    }


EXPANSION_SWEEP = """
name = "expansion_bench"
scenario = "{scenario}"
strategies = ["baseline", "human", "wait", "dcpp"]

[grid]
"simulation.seed" = {seeds}
"odd.profile" = ["{root}/odd_profiles/urban.toml", "{root}/odd_profiles/paper.toml"]
"operator.response_time.median" = [4.0, 8.0, 16.0]

[placement]
mode = "sample"
count = 24
seed = 1
where = "single_lane_roads"
"""

EXPANSION_CHILD = """
import json, resource, sys, time
t = time.perf_counter()
from dcpp_sumo.sweep import spec
sweep = spec.load_sweep(sys.argv[1])
specs = spec.expand(sweep)
unique = spec.unique_runs(specs)
ids = spec.sweep_id(specs)
rows = list(spec.iter_rows(sweep, specs[:10]))
elapsed = time.perf_counter() - t
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
print(json.dumps({"rows": len(specs), "unique": len(unique), "s": round(elapsed, 3),
                  "peak_mb": round(peak, 1)}))
"""


def expansion(tmp: Path, target_rows: int) -> dict:
    per_seed = 24 * 2 * 3 * 4  # placements × profiles × medians × strategies
    seeds = list(range(1, -(-target_rows // per_seed) + 1))
    path = tmp / "expansion.toml"
    path.write_text(EXPANSION_SWEEP.format(scenario=ROOT / "scenarios" / "grid_town.toml",
                                           seeds=seeds, root=ROOT))  # fmt: skip
    proc = subprocess.run([sys.executable, "-c", EXPANSION_CHILD, str(path)], capture_output=True,
                          text=True, check=True, cwd=ROOT)  # fmt: skip
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sweep", type=Path, default=ROOT / "sweeps" / "smoke.toml")
    parser.add_argument("--rows", type=int, default=100_000, help="rows of the expansion sweep")
    parser.add_argument("--skip-runs", action="store_true", help="only the expansion benchmark")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:
        tmp = Path(tmp)
        if not args.skip_runs:
            one = timed_sweep(args.sweep, tmp / "w1", 1)
            two = timed_sweep(args.sweep, tmp / "w2", 2)
            ratio = two["runs_per_min"] / one["runs_per_min"] if one["runs_per_min"] else None
            print(json.dumps({"bench": "sweep_scaling", "sweep": args.sweep.name, "one": one,
                              "two": two, "ratio": round(ratio, 3) if ratio else None,
                              "target_ratio": 1.7, "ok": bool(ratio and ratio >= 1.7)}),
                  flush=True)  # fmt: skip
            overhead = (one["wall_s"] - one["process_s_total"]) / max(one["runs"], 1)
            share = overhead / one["process_s_mean"] if one["process_s_mean"] else None
            print(json.dumps({"bench": "sweep_overhead", "sweep": args.sweep.name,
                              "runs": one["runs"], "overhead_s_per_run": round(overhead, 3),
                              "run_process_s_mean": one["process_s_mean"],
                              "share": round(share, 4) if share is not None else None,
                              "target_share": 0.03,
                              "ok": share is not None and share <= 0.03}), flush=True)  # fmt: skip
        exp = expansion(tmp, args.rows)
        print(json.dumps({"bench": "sweep_expansion", **exp, "target_s": 5.0,
                          "target_peak_mb": 500.0,
                          "ok": exp["s"] <= 5.0 and exp["peak_mb"] <= 500.0}))  # fmt: skip
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(f"driver peak {peak:.0f} MB", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
