"""The false-alarm rate of the report's "above the noise" verdict, measured on null comparisons.

A null comparison is two real SUMO runs of ``scenarios/grid_town.toml`` (smoke's short day:
500 s) with the same seed and demand that differ only by one extra vehicle driving one edge
(``--extra-edge``) from t = 0: no effect in expectation, but SUMO's random draws differ from
then on, everywhere. Both runs are the ``baseline`` strategy (no obstacle); onto each pair the
near/far split of each obstacle location of ``sweeps/grid_town_city.toml`` is laid (its
12 placements: the vehicles whose routes pass within 100 m of the location are near, as in the
report), and the report's verdict is taken: above the noise when |Σ near differences| exceeds
the run's noise floor (``exposure.noise_floor``). Locations whose near edges hold the extra
vehicle's edge are left out. ``--seeds`` seeds × 2 runs give seeds × (locations left)
comparisons; the same pairs in groups of ``--group`` seeds test the floor of a mean over
replicates.

Prints JSON lines: ``noise_floor_null`` (per run) and ``noise_floor_null_pooled`` (means over
``--group`` replicates) with ``comparisons``, ``alarms``, ``rate`` and its 95 %
Clopper–Pearson interval, the nominal 5 %, ``runs`` and ``cpu_s``: the CPU time of the run
processes this call simulated (0 when every run was there already). Runs are kept in ``--out`` (a
second call reuses them).
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy import stats as sps

from dcpp_sumo.report import exposure, statistics
from dcpp_sumo.run import folder as runs

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = """
[set]
"simulation.end" = 500.0
"demand.random_trips.end" = 500.0
"ego.depart" = 120.0
"obstacle.begin" = 100.0
"obstacle.duration" = 300.0
"""


def write_sweeps(out: Path, seeds: int, edge: str) -> tuple[Path, Path]:
    """The two sweep files (without and with the extra vehicle) in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "extra.rou.xml").write_text(
        f'<routes>\n    <vehicle id="noise_extra" depart="0.00">\n'
        f'        <route edges="{edge}"/>\n    </vehicle>\n</routes>\n'
    )
    grid = f'\n[grid]\n"simulation.seed" = {list(range(1, seeds + 1))}\n'
    files = []
    for name, extra in (("plain", ""), ("extra", '"demand.route_files" = ["extra.rou.xml"]\n')):
        path = out / f"noise_{name}.toml"
        path.write_text(
            f'name = "noise_{name}"\nscenario = "{ROOT / "scenarios" / "grid_town.toml"}"\n'
            f'strategies = ["baseline"]\n{SETTINGS}{extra}{grid}'
        )
        files.append(path)
    return files[0], files[1]


def simulate(path: Path, out: Path, workers: int) -> dict[int, Path]:
    """Run a sweep file into ``out`` (complete runs are kept): seed → run folder."""
    from dcpp_sumo.sweep import execute, spec

    sweep = spec.load_sweep(path)
    execute.run_sweep(sweep, out, workers=workers, force=True)  # our own folder
    return {dict(s.params)["simulation.seed"]: out / "runs" / s.id for s in spec.expand(sweep)}


def locations() -> list[list[dict]]:
    """The obstacles of each placement of ``sweeps/grid_town_city.toml``."""
    from dcpp_sumo.sweep import spec

    sweep = spec.load_sweep(ROOT / "sweeps" / "grid_town_city.toml")
    seen, out = set(), []
    for s in spec.expand(sweep):
        lane = dict(s.params)["placement.lane"]
        if lane not in seen:
            seen.add(lane)
            out.append(spec.scenario_of(sweep, s)["obstacle"])
    return out


def comparisons(plain: dict[int, Path], extra: dict[int, Path], edge: str):
    """Per seed and location: (seed, location, near sum, noise draws)."""
    net = str(ROOT / "networks" / "grid_town" / "net.net.xml")
    places = []
    for obstacles in locations():
        points = tuple(tuple(map(float, p)) for p in exposure.obstacle_points(net, obstacles))
        edges = exposure.near_edges(net, points, exposure.NEAR_RADIUS)
        if edge not in edges:
            places.append(edges)
    rows = []
    for seed in sorted(plain):
        a, b = plain[seed], extra[seed]
        exclude = runs.excluded_ids(a) | runs.excluded_ids(b) | {"noise_extra"}
        deltas, _, _ = runs.time_loss_deltas(
            runs.read_tripinfo(b / runs.TRIPINFO), runs.read_tripinfo(a / runs.TRIPINFO), exclude
        )
        routes = exposure.read_routes([a / runs.DEMAND_ROUTES])
        for i, edges in enumerate(places):
            near = exposure.Near(frozenset(v for v, e in routes.vehicles.items() if e & edges))
            mask = near.mask(deltas.index)
            far = deltas[~mask].to_numpy(dtype=float)
            draws = exposure.noise_draws(far, int(mask.sum()), f"{seed}/{i}")
            rows.append((seed, i, float(deltas[mask].sum()), draws))
    return rows


def rate_line(name: str, alarms: np.ndarray, **extra) -> dict:
    k, m = int(alarms.sum()), len(alarms)
    lo = sps.beta.ppf(0.025, k, m - k + 1) if k > 0 else 0.0
    hi = sps.beta.ppf(0.975, k + 1, m - k) if k < m else 1.0
    return {"bench": name, "comparisons": m, "alarms": k, "rate": round(k / m, 4),
            "rate_ci95": [round(float(lo), 4), round(float(hi), 4)], "nominal": 0.05,
            **extra}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=24)
    parser.add_argument("--group", type=int, default=4, help="replicates per pooled test")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--extra-edge", default="A0A1")
    parser.add_argument("--out", type=Path, default=None, help="the runs' folder (kept)")
    args = parser.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="noise_floor_"))
    plain_file, extra_file = write_sweeps(out, args.seeds, args.extra_edge)
    plain = simulate(plain_file, out / "plain", args.workers)
    extra = simulate(extra_file, out / "extra", args.workers)
    folders = [*plain.values(), *extra.values()]
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = used.ru_utime + used.ru_stime
    rows = comparisons(plain, extra, args.extra_edge)
    floors = np.array([exposure.noise_floor(d) for _, _, _, d in rows])
    near = np.array([s for _, _, s, _ in rows])
    ps = np.array([statistics.noise_p(s, d) for _, _, s, d in rows])
    common = {"runs": len(folders), "cpu_s": round(cpu, 1), "locations": len({r[1] for r in rows})}
    small_p = round(float((ps <= 0.05).mean()), 4)
    line = rate_line("noise_floor_null", np.abs(near) > floors, p_below_005=small_p, **common)
    print(json.dumps(line))
    pooled = []
    seeds = sorted(plain)
    for i in sorted({r[1] for r in rows}):
        by_seed = {r[0]: r for r in rows if r[1] == i}
        for start in range(0, len(seeds) - args.group + 1, args.group):
            group = [by_seed[s] for s in seeds[start : start + args.group]]
            mean = np.mean([g[2] for g in group])
            floor = exposure.noise_floor(np.mean(np.vstack([g[3] for g in group]), axis=0))
            pooled.append(abs(mean) > floor)
    print(json.dumps(rate_line("noise_floor_null_pooled", np.array(pooled),
                               group=args.group, **common)))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
