"""The false-alarm rate of the report's "above the noise" verdict, measured on null comparisons.

A null comparison is two real SUMO runs of the base scenario of ``--sweep`` (default
``sweeps/grid_town_city.toml``: ``scenarios/grid_town.toml`` on smoke's short day, 500 s;
another sweep's null runs take its ``[set]``, not its grid or placements) with the same seed
and demand that differ only by one extra vehicle driving one edge (``--extra-edge``, an edge
of the sweep's net a passenger car may drive) from t = 0: no effect in expectation, but
SUMO's random draws differ from then on, everywhere. Both runs are the ``baseline`` strategy
(no obstacle); onto each pair the near/far split of each obstacle location of the sweep is
laid (its placements, grid_town_city's 12: the vehicles whose routes pass within 100 m of the
location are near, as in the report), and the report's verdict is taken: above the noise when
|Σ near differences| exceeds the run's noise floor (``exposure.noise_floor``). Locations whose
near edges hold the extra vehicle's edge are left out. ``--seeds`` seeds × 2 runs give
seeds × (locations left) comparisons; the same pairs in groups of ``--group`` seeds test the
floor of a mean over replicates. A wrong ``--extra-edge`` or ``--sweep`` is refused with one
line (exit code 2) before anything runs.

Prints JSON lines (benchmarks/README.md): the false-alarm rate of the floor without the near
vehicles' correlation, of the floor calibrated from each run's own far vehicles (an edge
random-effects model), the correlation ρ that brings it to 5 % on these comparisons, the rate
with the committed ρ (``exposure.NEAR_CORRELATION``, fitted on the seeds
``exposure.NEAR_CORRELATION_SEEDS``) per run and over groups of ``--group`` replicates, and
the same with each half of the seeds judged by the ρ fitted on the other half; each with its
95 % Clopper–Pearson interval, ``runs``, ``cpu_s`` (the CPU of the run processes this call
simulated: 0 when every run was there already), the seeds, ``held_out`` (none of them a
seed of the fit: ``--first-seed`` past them, or another sweep, measures the committed ρ out
of sample), ``sweep`` and ``net``. Runs
are kept in ``--out`` (a second call reuses them); ``--save-diffs`` writes each pair's total
difference for ``bench_interval_coverage.py``.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import stats as sps

from dcpp_sumo.errors import InputError
from dcpp_sumo.report import exposure, statistics
from dcpp_sumo.run import folder as runs
from dcpp_sumo.validate import read_toml

ROOT = Path(__file__).resolve().parents[1]
FIT_SWEEP = ROOT / "sweeps" / "grid_town_city.toml"
"""The sweep whose locations the committed ρ was fitted on (the default ``--sweep``)."""
FIT_DAY = """
[set]
"simulation.end" = 500.0
"demand.random_trips.end" = 500.0
"ego.depart" = 120.0
"obstacle.begin" = 100.0
"obstacle.duration" = 300.0
"""
"""The null runs' day on :data:`FIT_SWEEP` (smoke's 500 s, the day ρ was fitted on, shorter
than the sweep's own ``[set]``); other sweeps' null runs take their own ``[set]``."""


@dataclass(frozen=True)
class Null:
    """What the null comparisons of a sweep are made of: its name, its base scenario, the
    ``[set]`` table of the null sweeps, the net and the obstacles of each location."""

    sweep: str
    scenario: Path
    settings: str
    net: str
    locations: tuple[tuple[dict, ...], ...]
    route_files: tuple[str, ...] = ()  # the sweep's own, kept beside the extra vehicle's

    @property
    def net_name(self) -> str:
        """The net's path from its ``networks`` folder on (no path of this machine)."""
        parts = Path(self.net).parts
        last = max((i for i, p in enumerate(parts) if p == "networks"), default=len(parts) - 1)
        return "/".join(parts[last:])


def _toml(value: object) -> str:
    """A TOML value (strings, numbers, booleans, arrays and inline tables of them)."""
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_toml(v)}" for k, v in value.items()) + " }"
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return json.dumps(value)


def null_of(path: Path) -> Null:
    """The null comparisons' setting of the sweep file ``path``: its base scenario with its
    ``[set]`` (paths made absolute; :data:`FIT_DAY` on :data:`FIT_SWEEP`), without its grid
    and placements; the obstacles of each placement (or the base's obstacles) as locations.

    Raises
    ------
    InputError
        The sweep file cannot be read or is not valid (``spec.load_sweep``).
    """
    from dcpp_sumo.sweep import spec

    sweep = spec.load_sweep(path)
    data = read_toml(sweep.source)
    if sweep.source == FIT_SWEEP.resolve():
        settings = FIT_DAY
    else:
        fixed = {k: _absolute(k, v, sweep.folder) for k, v in data.get("set", {}).items()
                 if k != "demand.route_files"}  # fmt: skip
        settings = "\n[set]\n" + "".join(f"{json.dumps(k)} = {_toml(v)}\n"
                                          for k, v in fixed.items())  # fmt: skip
    seen, places = set(), []
    for s in spec.expand(sweep):
        obstacles = spec.scenario_of(sweep, s)["obstacle"]
        key = dict(s.params).get(spec.PLACEMENT_KEY) or json.dumps(obstacles, sort_keys=True)
        if key not in seen:
            seen.add(key)
            places.append(tuple(obstacles))
    return Null(sweep=sweep.name, scenario=(sweep.folder / data["scenario"]).resolve(),
                settings=settings, net=str(sweep.base_doc["network"]["net"]),
                locations=tuple(places),
                route_files=tuple(sweep.base_doc["demand"]["route_files"]))  # fmt: skip


def _absolute(key: str, value: object, folder: Path) -> object:
    """A ``[set]`` value with the paths of path keys made absolute (relative to ``folder``)."""
    from dcpp_sumo.sweep import spec

    if key not in spec.PATH_KEYS:
        return value
    if isinstance(value, list):
        return [str((folder / v).resolve()) for v in value]
    return str((folder / str(value)).resolve())


def check_edge(null: Null, edge: str) -> None:
    """``edge`` is a normal edge of the null's net with a lane a passenger car may drive (a
    one-edge route for the extra vehicle).

    Raises
    ------
    InputError
        It is not.
    """
    from dcpp_sumo.network.sumo_reader import read_net

    net = read_net(null.net)
    found = net.edges.get(edge)
    if found is None or found.function not in ("normal", ""):
        raise InputError(f"--extra-edge {edge!r}: no such edge in {null.net_name}")
    if not any("passenger" in net.lanes[lane].allowed for lane in found.lanes):
        raise InputError(f"--extra-edge {edge!r}: no lane of it allows passenger cars")


def write_sweeps(out: Path, seeds: range, edge: str, null: Null) -> tuple[Path, Path]:
    """The two sweep files (without and with the extra vehicle) of ``seeds`` in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "extra.rou.xml").write_text(
        f'<routes>\n    <vehicle id="noise_extra" depart="0.00">\n'
        f'        <route edges="{edge}"/>\n    </vehicle>\n</routes>\n'
    )
    grid = f'\n[grid]\n"simulation.seed" = {list(seeds)}\n'
    files = []
    for name, files_of in (("plain", list(null.route_files)),
                           ("extra", [*null.route_files, "extra.rou.xml"])):  # fmt: skip
        extra = f'"demand.route_files" = {_toml(files_of)}\n' if files_of else ""
        path = out / f"noise_{name}.toml"
        path.write_text(
            f'name = "noise_{name}"\nscenario = {json.dumps(str(null.scenario))}\n'
            f'strategies = ["baseline"]\n{null.settings}{extra}{grid}'
        )
        files.append(path)
    return files[0], files[1]


def simulate(path: Path, out: Path, workers: int) -> dict[int, Path]:
    """Run a sweep file into ``out`` (complete runs are kept): seed → run folder."""
    from dcpp_sumo.sweep import execute, spec

    sweep = spec.load_sweep(path)
    execute.run_sweep(sweep, out, workers=workers, force=True)  # our own folder
    return {dict(s.params)["simulation.seed"]: out / "runs" / s.id for s in spec.expand(sweep)}


def edge_design_effect(far: np.ndarray, far_routes: list, near_routes: list) -> float:
    """The design effect of the near sum that an edge random-effects model fitted to the far
    vehicles alone predicts (a calibration from the run's own data): every edge adds one
    random amount to each vehicle through it (variance τ), each vehicle its own (σ²); τ by
    least squares on the products of far pairs' centred differences against the edges they
    share, σ² from the rest of their variance. The predicted Var(near sum) = τ·Σₑ nₑ² + k·σ²
    (nₑ near vehicles through edge e) over what k independent far draws give (at least 1)."""
    from scipy import sparse

    index: dict[str, int] = {}
    cells = [[(j, index.setdefault(e, len(index))) for j, r in enumerate(rs) for e in r]
             for rs in (far_routes, near_routes)]  # fmt: skip

    def incidence(pairs: list, count: int) -> sparse.csr_matrix:
        rows, cols = (list(c) for c in zip(*pairs, strict=True)) if pairs else ([], [])
        return sparse.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(count, len(index)))

    mf, mn = incidence(cells[0], len(far_routes)), incidence(cells[1], len(near_routes))
    x = far - far.mean()
    length = np.asarray(mf.sum(axis=1)).ravel()
    per_edge = mf.T @ x
    cross = float(per_edge @ per_edge - (x**2 * length).sum())  # Σ_{j≠l} shared_jl x_j x_l
    shared = mf.T @ mf
    squares = float(shared.multiply(shared).sum() - (length**2).sum())  # Σ_{j≠l} shared_jl²
    tau = max(cross / squares, 0.0) if squares > 0 else 0.0
    sigma2 = max(float((x**2).mean() - tau * length.mean()), 0.0)
    n_e = np.asarray(mn.sum(axis=0)).ravel()
    independent = len(near_routes) * float(x.var())
    model = tau * float((n_e**2).sum()) + len(near_routes) * sigma2
    return max(model / independent, 1.0) if independent > 0 else 1.0


def comparisons(plain: dict[int, Path], extra: dict[int, Path], edge: str,
                null: Null) -> list[tuple]:  # fmt: skip
    """Per seed and location: (seed, location, near sum, near count, the raw noise draws:
    unscaled sums of as many far vehicles, and the edge model's design effect)."""
    net = null.net
    places = []
    for obstacles in null.locations:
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
            k = int(mask.sum())
            draws = exposure.noise_draws(far, k, f"{seed}/{i}", correlation=0.0)
            ids = deltas.index.astype(str)
            design = edge_design_effect(far, [routes.edges(v) for v in ids[~mask]],
                                        [routes.edges(v) for v in ids[mask]])  # fmt: skip
            rows.append((seed, i, float(deltas[mask].sum()), k, draws, design))
    return rows


def save_diffs(plain: dict[int, Path], extra: dict[int, Path], path: Path) -> None:
    """Each pair's total time-loss difference [s] (extra − plain) as a CSV of
    ``bench_interval_coverage.py``'s data (case 0, strategy ``chance``, the seed as replicate):
    the shape of differences made by chance alone."""
    import pandas as pd

    rows = []
    for seed in sorted(plain):
        exclude = runs.excluded_ids(plain[seed]) | runs.excluded_ids(extra[seed]) | {"noise_extra"}
        deltas, _, _ = runs.time_loss_deltas(runs.read_tripinfo(extra[seed] / runs.TRIPINFO),
                                             runs.read_tripinfo(plain[seed] / runs.TRIPINFO),
                                             exclude)  # fmt: skip
        total = round(float(deltas.sum()), 2)
        rows.append({"case": 0, "strategy": "chance", "replicate": seed, "seed": seed,
                     "diff_s": total, "near_diff_s": float("nan")})  # fmt: skip
    pd.DataFrame(rows).to_csv(path, index=False)


def alarms(rows: list[tuple], rho: float) -> np.ndarray:
    """Per comparison: |near sum| above the floor of draws scaled for correlation ``rho``."""
    return np.array([abs(s) > exposure.noise_floor(d * np.sqrt(1 + (k - 1) * rho))
                     for _, _, s, k, d, _ in rows])  # fmt: skip


def pooled_alarms(rows: list[tuple], rho: float, group: int) -> tuple[np.ndarray, list]:
    """Per location and group of ``group`` seeds: the mean near sum above the floor of the
    mean of the scaled draws (the report's floor over replicates); and each group's first
    seed."""
    out, firsts = [], []
    for i in sorted({r[1] for r in rows}):
        mine = sorted((r for r in rows if r[1] == i), key=lambda r: r[0])
        for start in range(0, len(mine) - group + 1, group):
            g = mine[start : start + group]
            draws = np.mean([d * np.sqrt(1 + (k - 1) * rho) for _, _, _, k, d, _ in g], axis=0)
            out.append(abs(np.mean([r[2] for r in g])) > exposure.noise_floor(draws))
            firsts.append(g[0][0])
    return np.array(out), firsts


def fit(rows: list[tuple]) -> float:
    """The smallest ρ (a step of 0.001) whose false-alarm rate on ``rows`` is at most 5 %."""
    for rho in np.arange(0.0, 1.0005, 0.001):
        if alarms(rows, rho).mean() <= 0.05:
            return round(float(rho), 3)
    return 1.0


def seed_interval(flags: np.ndarray, seeds: list) -> list[float]:
    """A 95 % percentile interval of the rate over 2,000 resamples of whole seeds (the
    comparisons of one seed share its two runs, so they are not independent)."""
    ids = sorted(set(seeds))
    per = {i: flags[[j for j, s in enumerate(seeds) if s == i]] for i in ids}
    hits, counts = np.array([per[i].sum() for i in ids]), np.array([len(per[i]) for i in ids])
    pick = np.random.default_rng(0).integers(0, len(ids), size=(2000, len(ids)))
    rates = hits[pick].sum(axis=1) / counts[pick].sum(axis=1)
    return [round(float(q), 4) for q in np.percentile(rates, [2.5, 97.5])]


def rate_line(name: str, flags: np.ndarray, clusters: list, **extra) -> dict:
    """The false-alarm rate with its Clopper–Pearson interval (comparisons independent) and
    the interval over resampled seeds."""
    k, m = int(flags.sum()), len(flags)
    lo = sps.beta.ppf(0.025, k, m - k + 1) if k > 0 else 0.0
    hi = sps.beta.ppf(0.975, k + 1, m - k) if k < m else 1.0
    return {"bench": name, "comparisons": m, "alarms": k, "rate": round(k / m, 4),
            "rate_ci95": [round(float(lo), 4), round(float(hi), 4)],
            "rate_ci95_seeds": seed_interval(flags, clusters), "nominal": 0.05,
            **extra}  # fmt: skip


def edge_model_alarms(rows: list[tuple]) -> np.ndarray:
    """Per comparison: |near sum| above the floor of the draws scaled by the edge model's
    design effect (about their mean: k × the far mean)."""
    out = []
    for _, _, s, _, d, design in rows:
        centre = d.mean()
        out.append(abs(s) > exposure.noise_floor(centre + (d - centre) * np.sqrt(design)))
    return np.array(out)


def report(rows: list[tuple], group: int, common: dict) -> None:
    """The JSON lines: the floor without the correlation, the fitted ρ, and the false-alarm
    rate of the committed ρ (per run and pooled), and cross-validated: each half of the seeds
    judged with the ρ fitted on the other half; the floor of the edge model."""
    seeds = [r[0] for r in rows]
    print(json.dumps(rate_line("noise_floor_null_uncorrected", alarms(rows, 0.0), seeds,
                               rho=0.0, **common)))  # fmt: skip
    designs = [r[5] for r in rows]
    print(json.dumps(rate_line("noise_floor_null_edge_model", edge_model_alarms(rows), seeds,
                               design_effect_median=round(float(np.median(designs)), 2),
                               **common)))  # fmt: skip
    rho = exposure.NEAR_CORRELATION
    print(json.dumps({"bench": "noise_floor_fit", "rho": fit(rows), "committed_rho": rho,
                      "near_vehicles_median": float(np.median([r[3] for r in rows])),
                      **common}))  # fmt: skip
    ps = np.array([statistics.noise_p(s, d * np.sqrt(1 + (k - 1) * rho))
                   for _, _, s, k, d, _ in rows])  # fmt: skip
    small_p = round(float((ps <= 0.05).mean()), 4)
    line = rate_line("noise_floor_null", alarms(rows, rho), seeds, rho=rho, p_below_005=small_p,
                     **common)  # fmt: skip
    print(json.dumps(line))
    print(json.dumps(rate_line("noise_floor_null_pooled", *pooled_alarms(rows, rho, group),
                               rho=rho, group=group, **common)))  # fmt: skip
    ordered = sorted(set(seeds))
    halves = [set(ordered[0::2]), set(ordered[1::2])]
    held, held_pooled, fitted = [], [], []
    for judged, other in (halves, halves[::-1]):
        rho_other = fit([r for r in rows if r[0] in other])
        fitted.append(rho_other)
        mine = [r for r in rows if r[0] in judged]
        held.append((alarms(mine, rho_other), [r[0] for r in mine]))
        held_pooled.append(pooled_alarms(mine, rho_other, group))
    for name, parts, more in (("noise_floor_null_crossvalidated", held, {}),
                              ("noise_floor_null_pooled_crossvalidated", held_pooled,
                               {"group": group})):  # fmt: skip
        flags, firsts = np.concatenate([f for f, _ in parts]), [s for _, g in parts for s in g]
        print(json.dumps(rate_line(name, flags, firsts, rho_halves=fitted, **more, **common)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sweep", type=Path, default=FIT_SWEEP,
                        help="the sweep of the scenario and obstacle locations")  # fmt: skip
    parser.add_argument("--seeds", type=int, default=24)
    parser.add_argument("--first-seed", type=int, default=1)
    parser.add_argument("--group", type=int, default=4, help="replicates per pooled test")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--extra-edge", default="A0A1")
    parser.add_argument("--out", type=Path, default=None, help="the runs' folder (kept)")
    parser.add_argument("--fit-on", nargs=4, action="append", default=[],
                        metavar=("DIR", "FIRST_SEED", "SEEDS", "EDGE"),
                        help="fit ρ on these runs too (simulated if missing)")  # fmt: skip
    parser.add_argument("--save-diffs", type=Path, default=None,
                        help="write each pair's time-loss difference to this CSV")  # fmt: skip
    args = parser.parse_args(argv)
    try:
        null = null_of(args.sweep)
        for edge in [args.extra_edge] + [f[3] for f in args.fit_on]:
            check_edge(null, edge)
    except InputError as exc:
        print(f"bench_noise_floor: {exc}", file=sys.stderr)
        return 2
    out = args.out or Path(tempfile.mkdtemp(prefix="noise_floor_"))
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    plain, extra, rows = pairs(out, seeds, args.extra_edge, args.workers, null)
    if args.save_diffs:
        save_diffs(plain, extra, args.save_diffs)
    if args.fit_on:
        fit_rows, fit_seeds = [], []
        for folder, first, count, edge in args.fit_on:
            more = range(int(first), int(first) + int(count))
            fit_rows += pairs(Path(folder), more, edge, args.workers, null)[2]
            fit_seeds.append([more[0], more[-1], edge])
        print(json.dumps({"bench": "noise_floor_fit_on", "rho": fit(fit_rows),
                          "comparisons": len(fit_rows), "seeds": fit_seeds}))  # fmt: skip
    used = resource.getrusage(resource.RUSAGE_CHILDREN)
    fitted_on = {s for a, b in exposure.NEAR_CORRELATION_SEEDS for s in range(a, b + 1)}
    if args.sweep.resolve() != FIT_SWEEP.resolve():
        fitted_on = set()  # ρ was fitted on another sweep's net: every seed is held out
    common = {"runs": len(plain) + len(extra), "cpu_s": round(used.ru_utime + used.ru_stime, 1),
              "locations": len({r[1] for r in rows}), "seeds": [seeds[0], seeds[-1]],
              "extra_edge": args.extra_edge,
              "held_out": not set(seeds) & fitted_on, "sweep": null.sweep,
              "net": null.net_name}  # fmt: skip
    report(rows, args.group, common)
    return 0


def pairs(out: Path, seeds: range, edge: str, workers: int,
          null: Null) -> tuple[dict, dict, list]:  # fmt: skip
    """The runs without and with the extra vehicle on ``edge`` of ``seeds`` in ``out``
    (simulated where missing) and their comparisons."""
    plain_file, extra_file = write_sweeps(out, seeds, edge, null)
    plain = simulate(plain_file, out / "plain", workers)
    extra = simulate(extra_file, out / "extra", workers)
    return plain, extra, comparisons(plain, extra, edge, null)


if __name__ == "__main__":
    sys.exit(main())
