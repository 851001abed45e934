"""Benchmark: one-shot ``dcpp-sumo plan`` on the real streets with the disk caches warm.

Per real network (``tests/real_streets.py``'s scenes: a parked car on a one-lane street with
an oncoming lane, the ego 2.5 m and 8 m behind it, the urban profile), each call a process of
its own, as a user runs the command: the first call with an empty cache folder
(``$DCPP_SUMO_CACHE``: it builds the segment map and the profile's view and cost graph and
stores them), then every scene with the cache warm. Prints one JSON line per network, nothing
else on stdout: the first (cold) call's ``timing_ms`` (``total`` includes ``prepare``, the
profile-graph cache's read or build; ``load``, the net through the segment-map cache, is
reported beside it) and process wall time; the warm calls' median and p95 of
``timing_ms.total``, their median ``prepare``, ``load``, process wall time and process CPU time
(user + system, imports included); the share of scenes with a candidate the independent check
accepts; whether every scene's candidates (or error) are the same as with an empty cache
(``identical``: the first scene cold, the others planned once more with a fresh cache folder
of their own when ``--cold-all``); with ``--cpu``, the warm median of ``timing_ms.total``
with the command's clock on its CPU time (each warm scene planned once more so: what a busy
machine's other processes do not change); the load average before and after.

    python benchmarks/bench_plan_cache.py [--scenes 10] [--only NAME ...] [--networks DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_phase2_real import _median, _p95  # noqa: E402

from tests import real_streets  # noqa: E402

DEFAULT_NETWORKS = ROOT.parent / "shared" / "networks"
PROFILE = ROOT / "odd_profiles" / "urban.toml"
TARGET_MS = 100.0
"""The warm median of ``timing_ms.total`` asked for [ms]."""


TYPED_MIN_STREET = 50.0
"""Shortest street edge [m] of :func:`typed_street_scenes` (Town03 has 4 street pairs of
>= 80 m, 20 of >= 50 m)."""


def typed_street_scenes(network: str, net_path: Path, count: int) -> list:
    """For a net where the real-street rule finds no street (CARLA's Town03: its streets have
    two driving lanes, or a driving lane beside a parking lane that also admits cars): the
    scenes of the same rule with the lanes counted by their type in the edge's ``type``
    (``sidewalk|shoulder|...|driving``, one per lane): a street edge of >= 50 m
    (:data:`TYPED_MIN_STREET`) with a reverse edge (lengths within 5 m), the parked car on
    its rightmost ``driving`` lane, the reverse edge's leftmost ``driving`` lane as the
    oncoming one; drawn and doubled (both gaps) as
    :func:`tests.real_streets.scenes_of` does."""
    import random

    import sumolib

    def driving(edge) -> list:
        types = (edge.getType() or "").split("|")
        if len(types) != len(edge.getLanes()):
            return []
        return [lane for lane in edge.getLanes() if types[lane.getIndex()] == "driving"]

    net = sumolib.net.readNet(str(net_path))
    pairs = []
    for edge in sorted(net.getEdges(), key=lambda e: e.getID()):
        if edge.getFunction() or edge.getLength() < TYPED_MIN_STREET or not driving(edge):
            continue
        back = [o for o in edge.getToNode().getOutgoing()
                if o.getToNode() == edge.getFromNode() and driving(o)
                and abs(o.getLength() - edge.getLength()) < 5]  # fmt: skip
        if back:
            pairs.append((driving(edge)[0], driving(back[0])[-1]))
    picks = random.Random(real_streets.SCENE_SEED).sample(pairs, min(count, len(pairs)))
    scenes = []
    for lane, opp in picks:
        shape, opposite = tuple(tuple(p[:2]) for p in lane.getShape()), opp.getShape()
        scenes += [real_streets.Scene(network, Path(net_path), lane.getID(), gap,
                                      lane.getLength(), shape, opp.getID(),
                                      tuple(tuple(p[:2]) for p in opposite), opp.getWidth(),
                                      real_streets._beside(lane.getEdge(), lane))
                   for gap in real_streets.GAPS]  # fmt: skip
    return scenes


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


CPU_CLOCK = (
    "import sys, time; time.perf_counter = time.process_time; "
    "from dcpp_sumo.cli import main; sys.exit(main(sys.argv[1:]))"
)
"""The command with its clock on the process's CPU time: the same regions timed, without the
other processes of a busy machine (its time caps count CPU time then, too)."""


def plan(scene, out: Path, cache: Path, cpu_clock: bool = False) -> dict:
    """``dcpp-sumo plan`` for ``scene`` in a process of its own: wall and CPU time [ms], the
    candidates document (None when it failed); ``cpu_clock``: ``timing_ms`` in CPU time."""
    run = ["-c", CPU_CLOCK] if cpu_clock else ["-m", "dcpp_sumo.cli"]
    command = [sys.executable, *run, "plan", "--net", str(scene.net),
               "--odd", str(PROFILE), f"--ego={scene.lane}:{scene.ego_front:.2f}",
               f"--obstacle={scene.lane}:{scene.obstacle_front:.2f}:5:2", "--seed", "1",
               "--out", str(out), "--force"]  # fmt: skip
    env = {**os.environ, "DCPP_SUMO_CACHE": str(cache), "PYTHONPATH": str(ROOT)}
    cpu0, t0 = _children_cpu(), time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, env=env, cwd=ROOT)
    wall, cpu = (time.perf_counter() - t0) * 1000.0, (_children_cpu() - cpu0) * 1000.0
    if done.returncode:
        print(f"{scene.label}: exit {done.returncode}: {done.stderr.strip()[-200:]}",
              file=sys.stderr)  # fmt: skip
        error = done.stderr.strip().splitlines()[-1:]
        return {"wall_ms": wall, "cpu_ms": cpu, "doc": None, "error": error}
    return {"wall_ms": wall, "cpu_ms": cpu, "doc": json.loads(out.read_text())}


def _outcome(row: dict):
    """What a call gave, its timings left out: the candidates document, else its error."""
    if row["doc"] is None:
        return ("error", row.get("error"))
    return {k: v for k, v in row["doc"].items() if k != "timing_ms"}


def _timing(row: dict, key: str) -> float | None:
    return row["doc"]["timing_ms"].get(key) if row["doc"] is not None else None


def measure(name: str, scenes: list, work: Path, cold_all: bool, cpu: bool) -> dict:
    """The JSON line of one network: its first call cold, then every scene warm."""
    cache, out = work / f"cache-{name}", work / "candidates.json"
    load_before = os.getloadavg()[0]
    first = plan(scenes[0], out, cache)
    colds = {0: first}
    warm, valid = [], 0
    for i, scene in enumerate(scenes):
        row = plan(scene, out, cache)
        warm.append(row)
        if row["doc"] is not None:
            ok, problems = real_streets.check(scene, row["doc"])
            valid += bool(ok)
            if not ok:
                print(f"FAIL {scene.label}: {'; '.join(problems)[:200]}", file=sys.stderr)
        if cpu:
            row["cpu_doc"] = plan(scene, out, cache, cpu_clock=True)["doc"]
        if cold_all and i > 0:
            fresh = work / f"fresh-{name}"
            colds[i] = plan(scene, out, fresh)
            shutil.rmtree(fresh, ignore_errors=True)
    same = all(_outcome(cold) == _outcome(warm[i]) for i, cold in colds.items())
    totals = [r["doc"]["timing_ms"]["total"] for r in warm if r["doc"] is not None]
    median = _median(totals)
    return {
        "bench": "plan_cache",
        "network": name,
        "scenes": len(scenes),
        "planned": len(totals),
        "cold_total_ms": _timing(first, "total"),
        "cold_prepare_ms": _timing(first, "prepare"),
        "cold_load_ms": _timing(first, "load"),
        "cold_wall_ms": round(first["wall_ms"], 1),
        "warm_total_median_ms": median,
        "warm_total_p95_ms": _p95(totals),
        "warm_prepare_median_ms": _median([_timing(r, "prepare") for r in warm if r["doc"]]),
        "warm_phase2_median_ms": _median([_timing(r, "phase2") for r in warm if r["doc"]]),
        "warm_load_median_ms": _median([_timing(r, "load") for r in warm if r["doc"]]),
        "warm_wall_median_ms": _median([r["wall_ms"] for r in warm]),
        "warm_cpu_median_ms": _median([r["cpu_ms"] for r in warm]),
        "warm_total_cpu_clock_median_ms": _median(
            [r["cpu_doc"]["timing_ms"]["total"] for r in warm if r.get("cpu_doc")]
        ),
        "valid_share": round(valid / len(scenes), 3),
        "identical": same,
        "identical_scenes": len(colds),
        "target_ms": TARGET_MS,
        "ok": median is not None and median <= TARGET_MS and same,
        "loadavg": [round(load_before, 2), round(os.getloadavg()[0], 2)],
    }


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--networks", type=Path, default=DEFAULT_NETWORKS,
                    help="the real networks' folder (default ../shared/networks)")  # fmt: skip
    ap.add_argument("--scenes", type=int, default=10,
                    help="street lanes per network, two gaps each (default 10)")  # fmt: skip
    ap.add_argument("--only", nargs="+", choices=list(real_streets.NETS), metavar="NAME",
                    help=f"only these networks: {', '.join(real_streets.NETS)}")  # fmt: skip
    ap.add_argument("--cold-all", action="store_true",
                    help="plan every scene also with an empty cache")  # fmt: skip
    ap.add_argument("--cpu", action="store_true",
                    help="plan every warm scene also with timing_ms on CPU time")  # fmt: skip
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.scenes < 1:
        print("--scenes: must be >= 1", file=sys.stderr)
        return 2
    found = 0
    with tempfile.TemporaryDirectory(prefix="bench-plan-cache-") as work:
        for name, rel in real_streets.NETS.items():
            if (args.only and name not in args.only) or not (args.networks / rel).exists():
                continue
            found += 1
            scenes = real_streets.scenes_of(name, args.networks / rel, args.scenes)
            rule = "real-street"
            if not scenes:
                scenes, rule = typed_street_scenes(name, args.networks / rel, args.scenes), "typed"
            if not scenes:
                print(json.dumps({"bench": "plan_cache", "network": name, "scenes": 0,
                                  "error": "no street lane of either rule"}))  # fmt: skip
                continue
            line = {**measure(name, scenes, Path(work), args.cold_all, args.cpu), "rule": rule}
            print(json.dumps(line), flush=True)
    if not found:
        print(f"no real network found in {args.networks}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
