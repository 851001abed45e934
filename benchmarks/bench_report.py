"""Report speed: build the report of a synthetic 1,000-run sweep folder; seconds and peak memory.

The synthetic sweep looks like one ``dcpp-sumo sweep`` writes on ``grid_town`` (12 obstacle
locations × 2 ODD profiles × seeds × the four strategies): every run folder has a manifest,
a summary, ``tripinfo.xml`` (``--vehicles`` trips), ``demand.rou.xml`` (their routes),
``blocked_edge.parquet``, ``ssm.xml``; the ``dcpp`` runs ``ego.parquet`` and a round of
candidates (so that every case page draws its executed path); ``runs.parquet`` and
``sweep.json`` as the sweep writes them. The report (with a page per case: ``--runs`` / 4
cases) is built in a fresh process (targets: ≤ 60 s, ≤ 2 GB). Prints one JSON line; ``cases``
and ``s_per_case`` say what the case pages cost.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
LANES = [
    "A0B0_1",
    "A1A2_1",
    "A2B2_1",
    "B0C0_1",
    "B2B3_1",
    "C2D2_1",
    "D0C0_1",
    "D1D2_1",
    "D3C3_1",
    "A3A2_1",
    "B3A3_1",
    "C3C2_1",
]
PROFILES = ["../odd_profiles/urban.toml", "../odd_profiles/paper.toml"]
STRATEGIES = ["baseline", "human", "wait", "dcpp"]
EXTRA = {"baseline": 0.0, "human": 2.0, "wait": 25.0, "dcpp": 6.0}
"""Mean extra time loss [s] per exposed vehicle, by strategy (synthetic)."""


def _tripinfo(path: Path, rng: np.random.Generator, n: int, extra: float) -> None:
    base = np.random.default_rng(0).exponential(8.0, n)  # the same vehicles in every run
    loss = base + rng.exponential(extra, n) * (np.arange(n) % 3 == 0) if extra else base
    lines = ["<tripinfos>"]
    for i, tl in enumerate(loss):
        lines.append(
            f'    <tripinfo id="bg{i}" depart="{i:.2f}" arrival="{i + 100:.2f}" '
            f'duration="100.00" routeLength="900.00" waitingTime="0.00" '
            f'timeLoss="{tl:.2f}" departDelay="0.00" vType="DEFAULT_VEHTYPE"/>'
        )
    lines.append(
        '    <tripinfo id="ego" depart="150.00" arrival="400.00" duration="250.00" '
        'routeLength="450.00" waitingTime="60.00" timeLoss="80.00" departDelay="0.00" '
        'vType="ego_av"/>'
    )
    lines.append("</tripinfos>")
    path.write_text("\n".join(lines))


def _routes(path: Path, n: int) -> None:
    """Every vehicle's route: three edges of grid_town (the same in every run)."""
    from dcpp_sumo.ids import lane_edge

    rng = np.random.default_rng(0)
    edges = sorted({lane_edge(lane) for lane in LANES})
    lines = ["<routes>"]
    for i in range(n):
        route = " ".join(rng.choice(edges, 3, replace=False))
        lines.append(f'    <vehicle id="bg{i}" depart="{i:.2f}"><route edges="{route}"/></vehicle>')
    lines.append("</routes>")
    path.write_text("\n".join(lines))


def _executed(folder: Path, lane: str, pos: float, length: float) -> None:
    """A dcpp run's round of candidates (one path shifted 3 m around the obstacle) and the
    ego's trajectory along it."""
    from dcpp_sumo.network.sumo_reader import read_net
    from dcpp_sumo.report.exposure import point_on_lane

    record = read_net(ROOT / "networks" / "grid_town" / "net.net.xml").lanes[lane]
    shape = record.shape
    at = np.linspace(pos - 30, pos + 30, 61)
    centre = np.array([point_on_lane(shape, record.length, a) for a in at])
    heading = np.gradient(centre, axis=0)
    normal = np.column_stack([-heading[:, 1], heading[:, 0]])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    shift = 3.0 * np.exp(-(((at - pos + length / 2) / 10.0) ** 2))
    path = centre + normal * shift[:, None]
    back, front = (
        point_on_lane(shape, record.length, pos - length),
        point_on_lane(shape, record.length, pos),
    )
    side = normal[30] * 0.95
    polygon = [back - side, front - side, front + side, back + side, back - side]
    (folder / "candidates").mkdir()
    (folder / "candidates" / "round-1.json").write_text(
        json.dumps(
            {
                "schema": 1,
                "obstacles": [{"polygon": [p.tolist() for p in polygon]}],
                "candidates": [
                    {"rank": 1, "recommended": True, "path": [[*p, 0.0, 1] for p in path]}
                ],
            }
        )
    )
    pd.DataFrame(
        {
            "time": 160.0 + np.arange(len(path)),
            "x": path[:, 0],
            "y": path[:, 1],
            "yaw": 0.0,
            "speed": 3.0,
            "lane": lane,
            "pos": at,
            "segment": lane,
            "phase": "executing",
            "assisted": True,
            "odd_parameter": "opposite_lane",
        }
    ).to_parquet(folder / "ego.parquet", index=False)


def _run(
    folder: Path,
    strategy: str,
    lane: str,
    seed: int,
    profile: str,
    n: int,
    rng: np.random.Generator,
) -> dict:
    folder.mkdir(parents=True)
    net = ROOT / "networks" / "grid_town" / "net.net.xml"
    obstacle = {
        "id": "breakdown",
        "lane": lane,
        "pos": 70.0,
        "length": 4.6,
        "begin": 140.0,
        "duration": 400.0,
        "kind": "breakdown",
    }
    scenario = {
        "name": "grid_town",
        "network": {"net": str(net), "additional": []},
        "odd": {"profile": str((ROOT / "sweeps" / profile).resolve())},
        "demand": {"route_files": []},
        "simulation": {"end": 700.0, "seed": seed},
        "obstacle": [obstacle],  # baseline runs keep the obstacle in their manifest too
    }
    (folder / "manifest.json").write_text(json.dumps({"schema": 1, "scenario": scenario}))
    blocked = strategy in ("wait", "dcpp")
    summary = {
        "schema": 1,
        "strategy": strategy,
        "seed": seed,
        "status": {"dcpp": "resolved", "wait": "cleared"}.get(strategy, "no_assistance_needed"),
        "ego": {
            "blocked_at": 160.0 if blocked else None,
            "blocked_s": 20.0 if strategy == "dcpp" else 380.0 if blocked else 0.0,
            "detection_s": 5.0 if strategy == "dcpp" else None,
            "planning_ms": float(rng.uniform(40, 400)) if strategy == "dcpp" else 0.0,
            "operator_s": 9.0 if strategy == "dcpp" else 0.0,
            "execution_s": 15.0 if strategy == "dcpp" else 0.0,
            "resolution_s": 35.0 if strategy == "dcpp" else 380.0 if blocked else None,
            "rounds": 1 if strategy == "dcpp" else 0,
            "rejections": 0,
            "invalid": 0,
            "mrm": 0,
            "arrived": True,
            "arrival": 400.0,
            "time_loss_s": 80.0,
            "executions": 1 if strategy == "dcpp" else 0,
            "odd_modifications": [{"parameter": "opposite_lane", "length_m": 24.0, "count": 1}]
            if strategy == "dcpp"
            else [],
        },
        "traffic": {
            "vehicles": n,
            "arrived": n,
            "time_loss_s": 0.0,
            "mean_time_loss_s": 0.0,
            "obstacle_edge_vehicles": 40,
            "obstacle_edge_time_loss_s": 0.0,
            "max_queue_vehicles": int(rng.integers(0, 12)),
            "teleports": 0,
            "collisions": 0,
            "ego_collisions": 0,
            "emergency_brakes": 0,
            "ego_emergency_brakes": 0,
        },
        "timing": {"wall_s": 5.0, "simulated_s": 700.0},
    }
    (folder / "summary.json").write_text(json.dumps(summary))
    _tripinfo(folder / "tripinfo.xml", rng, n, EXTRA[strategy])
    _routes(folder / "demand.rou.xml", n)
    if strategy == "dcpp":
        _executed(folder, lane, obstacle["pos"], obstacle["length"])
    times = np.repeat(np.arange(140.0, 540.0, 1.0), 3)
    pd.DataFrame(
        {
            "time": times,
            "vehicle": [f"bg{int(t) % n}" for t in times],
            "lane": lane,
            "pos": np.resize(np.linspace(0, 130, 40), len(times)),
            "speed": 8.0,
        }
    ).to_parquet(folder / "blocked_edge.parquet", index=False)
    (folder / "ssm.xml").write_text(
        '<SSMLog><conflict begin="200.0" end="203.0" ego="bg1" foe="bg2"><minTTC time="201.0" '
        'position="10.0,2.0" type="2" value="2.10" speed="5.0"/></conflict></SSMLog>'
    )
    return summary


def build_synthetic(out: Path, runs_count: int, vehicles: int) -> None:
    rng = np.random.default_rng(1)
    rows = []
    combos = runs_count // len(STRATEGIES)
    for c in range(combos):
        lane, profile, seed = LANES[c % 12], PROFILES[(c // 12) % 2], 1 + c // 24
        for strategy in STRATEGIES:
            run_id = f"{c:05d}{strategy}"
            _run(out / "runs" / run_id, strategy, lane, seed, profile, vehicles, rng)
            rows.append(
                {
                    "run_id": run_id,
                    "strategy": strategy,
                    "combination": c,
                    "placement.lane": lane,
                    "odd.profile": profile,
                    "simulation.seed": seed,
                }
            )
    pd.DataFrame(rows).to_parquet(out / "runs.parquet", index=False)
    (out / "sweep.json").write_text(
        json.dumps(
            {
                "schema": 1,
                "name": "synthetic",
                "sweep_id": "synthetic",
                "axes": {
                    "odd.profile": PROFILES,
                    "simulation.seed": sorted({r["simulation.seed"] for r in rows}),
                },
            }
        )
    )


CHILD = """
import json, resource, sys, time
from pathlib import Path
t = time.perf_counter()
from dcpp_sumo.report.document import build_report
build_report(Path(sys.argv[1]), Path(sys.argv[2]))
print(json.dumps({"s": round(time.perf_counter() - t, 2),
                  "peak_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)}))
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--vehicles", type=int, default=400, help="trips per run")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench-report-") as tmp:
        sweep = Path(tmp) / "sweep"
        build_synthetic(sweep, args.runs, args.vehicles)
        proc = subprocess.run(
            [sys.executable, "-c", CHILD, str(sweep), str(Path(tmp) / "report")],
            capture_output=True,
            text=True,
            cwd=ROOT,
        )
        if proc.returncode != 0:
            print(proc.stderr[-2000:], file=sys.stderr)
            return 1
        result = json.loads(proc.stdout.strip().splitlines()[-1])
    print(
        json.dumps(
            {
                "bench": "report",
                "runs": args.runs,
                "cases": args.runs // len(STRATEGIES),
                "vehicles_per_run": args.vehicles,
                **result,
                "s_per_case": round(result["s"] / max(1, args.runs // len(STRATEGIES)), 3),
                "target_s": 60.0,
                "target_peak_mb": 2048.0,
                "ok": result["s"] <= 60.0 and result["peak_mb"] <= 2048.0,
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
