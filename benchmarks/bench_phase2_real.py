"""Phase II on real streets: how many parked-car scenes get a candidate that an independent
check accepts, and how long FindPathCandidates takes there. One JSON line per seed.

The scenes and the check are those of ``tests/real_streets.py`` (the shared tool
``real_street_check.py``'s scenes, checked with shapely and sumolib only): one-lane streets of
the real networks in ``../shared/networks`` with one oncoming lane, a 5 m × 2 m parked car in
the middle, the ego standing 2.5 m and 8 m behind it, the urban profile. Unlike the shared
tool, everything runs in one process per seed, each net's segment map loaded once (every
request restarts OMPL's RNG from its seed; a process per seed keeps the seeds' timings apart).

    python benchmarks/bench_phase2_real.py [--scenes 5] [--seeds 1,2,3] [--networks DIR]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests import real_streets  # noqa: E402

DEFAULT_NETWORKS = ROOT.parent / "shared" / "networks"
PROFILE = ROOT / "odd_profiles" / "urban.toml"
CHOICES = ("opposite_lane", "sidewalk", "parking", "bus_lane")
"""Parameters always listed in ``choices`` (others are added when a valid candidate uses them)."""


def _p95(values: list[float]) -> float | None:
    if not values:
        return None
    return round(sorted(values)[min(len(values) - 1, int(0.95 * len(values)))], 1)


def _median(values: list[float]) -> float | None:
    return round(statistics.median(values), 1) if values else None


def _kinds(problems: list[str]) -> set[str]:
    """The failure kinds named in a scene's problems (for the summary counts)."""
    words = {
        "zero candidates": "zero candidates",
        "clearance": "clearance",
        "heading change": "heading change",
        "ends before": "ends before the obstacle",
        "oncoming lane": "oncoming lane too long",
        "error": "error",
    }
    return {kind for key, kind in words.items() if any(key in p for p in problems)}


def plan_scene(scene, segment_map, profile, seed: int) -> dict:
    """One scene: wall time, the candidates' own total, whether it is valid and what it used."""
    from dcpp_sumo.dcpp import candidates
    from dcpp_sumo.errors import DcppError, NoCandidates

    t0 = time.perf_counter()
    try:
        result = real_streets.plan(scene, segment_map, profile, seed)
    except NoCandidates as exc:
        wall = (time.perf_counter() - t0) * 1000.0
        return {"wall_ms": wall, "valid": False, "problems": [f"zero candidates: {exc}"]}
    except DcppError as exc:
        wall = (time.perf_counter() - t0) * 1000.0
        return {"wall_ms": wall, "valid": False, "problems": [f"error: {exc}"]}
    wall = (time.perf_counter() - t0) * 1000.0
    doc = candidates.to_json(result)
    valid, problems = real_streets.check(scene, doc)
    used = set().union(*(real_streets.parameters(c) for c in valid)) if valid else set()
    return {
        "wall_ms": wall,
        "total_ms": doc["timing_ms"]["total"],
        "valid": bool(valid),
        "problems": problems,
        "used": sorted(used),
    }


def one_seed(seed: int, networks: Path, count: int, only: list[str] | None) -> dict:
    """Every scene with OMPL seeded once with ``seed`` (net by net, in the scenes' order)."""
    from dcpp_sumo.dcpp import odd
    from dcpp_sumo.network.segments import load_segment_map

    profile = odd.load_profile(PROFILE)
    rows = []
    for name in real_streets.NETS:
        if only and name not in only:
            continue
        scenes = real_streets.all_scenes(networks, count, [name])
        if not scenes:
            continue
        segment_map = load_segment_map(scenes[0].net)
        for scene in scenes:
            row = plan_scene(scene, segment_map, profile, seed)
            row["scene"] = scene
            rows.append(row)
            if not row["valid"]:
                print(f"FAIL seed {seed} {scene.label}: {'; '.join(row['problems'])[:300]}",
                      file=sys.stderr, flush=True)  # fmt: skip
    return summary(seed, rows)


def summary(seed: int, rows: list[dict]) -> dict:
    walls = [r["wall_ms"] for r in rows]
    totals = [r["total_ms"] for r in rows if "total_ms" in r]
    per_network: dict[str, dict] = {}
    for name in dict.fromkeys(r["scene"].network for r in rows):
        mine = [r for r in rows if r["scene"].network == name]
        per_network[name] = {
            "scenes": len(mine),
            "valid": sum(r["valid"] for r in mine),
            "median_ms": _median([r["wall_ms"] for r in mine]),
        }
    choices = Counter({p: 0 for p in CHOICES})
    for r in rows:
        choices.update(r.get("used", []))
    fails = Counter(k for r in rows if not r["valid"] for k in _kinds(r["problems"]))
    valid = sum(r["valid"] for r in rows)
    return {
        "bench": "phase2_real",
        "seed": seed,
        "scenes": len(rows),
        "valid": valid,
        "share": round(valid / len(rows), 3) if rows else None,
        "median_ms": _median(walls),
        "p95_ms": _p95(walls),
        "candidates_total_median_ms": _median(totals),
        "candidates_total_p95_ms": _p95(totals),
        "per_network": per_network,
        "choices": dict(choices),
        "failures": dict(sorted(fails.items())),
    }


def _seeds(text: str) -> list[int]:
    try:
        seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected seeds like 1,2,3, got {text!r}") from exc
    if not seeds or min(seeds) < 1:
        raise argparse.ArgumentTypeError(f"seeds must be integers >= 1, got {text!r}")
    return seeds


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--networks",
        type=Path,
        default=DEFAULT_NETWORKS,
        help="folder holding the real networks (default ../shared/networks)",
    )
    ap.add_argument(
        "--scenes", type=int, default=5, help="street lanes per network, two gaps each (default 5)"
    )
    ap.add_argument("--seeds", type=_seeds, default=[1, 2, 3], help="OMPL seeds (default 1,2,3)")
    ap.add_argument(
        "--only",
        nargs="+",
        choices=list(real_streets.NETS),
        metavar="NAME",
        help=f"only these networks: {', '.join(real_streets.NETS)}",
    )
    ap.add_argument("--one-seed", type=int, help=argparse.SUPPRESS)
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.scenes < 1:
        print("--scenes: must be >= 1", file=sys.stderr)
        return 2
    if args.one_seed is not None:
        print(json.dumps(one_seed(args.one_seed, args.networks, args.scenes, args.only)))
        return 0
    if not any((args.networks / rel).exists() for rel in real_streets.NETS.values()):
        print(f"no real network found in {args.networks}", file=sys.stderr)
        return 2
    code = 0
    for seed in args.seeds:
        command = [sys.executable, __file__, "--one-seed", str(seed), "--scenes", str(args.scenes),
                   "--networks", str(args.networks)]  # fmt: skip
        if args.only:
            command += ["--only", *args.only]
        done = subprocess.run(command, stdout=subprocess.PIPE, text=True)
        sys.stdout.write(done.stdout)
        sys.stdout.flush()
        if done.returncode:
            print(f"seed {seed}: exit {done.returncode}", file=sys.stderr)
            code = 1
    return code


if __name__ == "__main__":
    sys.exit(main())
