"""Coverage of 95 % intervals of a mean on small skewed samples: every method of
``dcpp_sumo.report.statistics`` on textbook shapes and on the paired differences real sweeps
produced (``benchmarks/data/*.csv``).

For every shape and n in 5, 10, 20, 30, 50: ``--reps`` samples of n drawn from the shape
(textbook shapes: from the distribution, whose mean is known; real shapes: with replacement
from one cell's differences, whose mean is the cell's mean), each method's interval (the
bootstrap ones from the same ``--resamples`` resamples of each sample), and one JSON line
per shape, n and method: ``coverage`` (share of intervals holding the mean), ``median_width``
[s] (relative to the shape's standard deviation for textbook shapes), ``reps``, the shape's
``skewness`` and ``zero_share``. Then one ``interval_choice`` line: per method the mean
|coverage − 0.95| and the lowest coverage over the real shapes at n ≥ 10, and the method
closest to 95 % there (the report's). ``--write-table`` writes that choice and the coverage
by n and the shape's skewness (the mean over the shapes in a skewness bin, each weighted
alike) into ``dcpp_sumo/report/coverage_table.py``, which the report reads.

``--regenerate SWEEP_DIR NAME`` first reads a finished sweep folder with the report's reader
and writes its paired differences to ``benchmarks/data/NAME.csv`` (how the bundled ones were
made: ``benchmarks/data/README.md``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from dcpp_sumo.report import statistics

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "benchmarks" / "data"
TABLE = ROOT / "dcpp_sumo" / "report" / "coverage_table.py"
SIZES = (5, 10, 20, 30, 50)
SKEW_EDGES = (0.5, 1.0, 2.0)
"""Bins of |sample skewness| in the written table: < 0.5, 0.5–1, 1–2, ≥ 2."""
CHOICE_FROM = 10
"""The report's method is chosen on the real shapes at n from this on."""


def regenerate(folder: Path, name: str) -> Path:
    """The paired differences of a finished sweep folder as ``benchmarks/data/<name>.csv``:
    one row per run that is not the baseline (``case``, ``strategy``, ``replicate``,
    ``seed``, ``diff_s``: the time-loss difference to its baseline, ``near_diff_s``)."""
    from dcpp_sumo.report.data import collect

    t = collect(folder).table
    t = t[(t["strategy"] != "baseline") & (t["status"] != "failed")]
    out = pd.DataFrame(
        {
            "case": t["case"].astype(int),
            "strategy": t["strategy"],
            "replicate": t["replicate"].astype(int),
            "seed": t.get("seed", pd.Series(np.nan, index=t.index)),
            "diff_s": t["vs_baseline.time_loss_diff_s"].round(2),
            "near_diff_s": t["near.diff_s"].round(2),
        }
    ).sort_values(["case", "strategy", "replicate"])
    path = DATA / f"{name}.csv"
    out.to_csv(path, index=False)
    return path


def real_shapes(data: Path = DATA) -> dict[str, np.ndarray]:
    """Per data file: each cell's differences (case × strategy against the baseline, and
    dcpp − wait paired by replicate) with at least 10 runs; for files with one run per case,
    the pooled differences per strategy (what a sweep's strategy row averages)."""
    shapes = {}
    for path in sorted(data.glob("*.csv")):
        frame = pd.read_csv(path)
        per_case = frame.groupby(["case", "strategy"]).size().max()
        wide = frame.pivot_table(index=["case", "replicate"], columns="strategy", values="diff_s")
        if {"wait", "dcpp"} <= set(wide.columns):
            wide["dcpp-wait"] = wide["dcpp"] - wide["wait"]
        groups = wide.groupby(level="case") if per_case >= 10 else [("pooled", wide)]
        for case, g in groups:
            for strategy in wide.columns:
                values = g[strategy].dropna().to_numpy()
                if len(values) >= 10:
                    shapes[f"{path.stem}/{case}/{strategy}"] = values
    return shapes


def textbook(name: str, rng: np.random.Generator, size: tuple[int, int]) -> np.ndarray:
    if name == "normal":
        return rng.standard_normal(size)
    if name == "lognormal_1":
        return rng.lognormal(0.0, 1.0, size)
    if name == "lognormal_1.5":
        return rng.lognormal(0.0, 1.5, size)
    if name == "gamma_2":
        return rng.gamma(2.0, 1.0, size)
    values = rng.lognormal(0.0, 1.0, size)  # zero_inflated: 60 % zeros
    return np.where(rng.random(size) < 0.6, 0.0, values)


TEXTBOOK = {  # name → (mean, sd, skewness, zero share)
    "normal": (0.0, 1.0, 0.0, 0.0),
    "lognormal_1": (np.exp(0.5), np.sqrt((np.e - 1) * np.e), (np.e + 2) * np.sqrt(np.e - 1), 0.0),
}
_W = np.exp(2.25)  # lognormal σ = 1.5: exp(σ²)
TEXTBOOK["lognormal_1.5"] = (np.exp(1.125), np.sqrt((_W - 1) * _W), (_W + 2) * np.sqrt(_W - 1), 0.0)
TEXTBOOK["gamma_2"] = (2.0, np.sqrt(2.0), 2 / np.sqrt(2.0), 0.0)
_M1, _M2, _M3 = 0.4 * np.exp(0.5), 0.4 * np.exp(2.0), 0.4 * np.exp(4.5)  # raw moments
_VAR = _M2 - _M1**2
TEXTBOOK["zero_inflated"] = (_M1, np.sqrt(_VAR), (_M3 - 3 * _M1 * _M2 + 2 * _M1**3) / _VAR**1.5,
                             0.6)  # fmt: skip


def measure(samples: np.ndarray, mean: float, scale: float, resamples: int,
            rng: np.random.Generator) -> dict[str, dict]:  # fmt: skip
    """Coverage and median width (÷ ``scale``) of every method on the rows of ``samples``,
    and per method the covered flags (for the table by sample skewness)."""
    boot = statistics.resample(samples, resamples, rng)
    out = {}
    for method in statistics.METHODS:
        lo, hi = statistics.bounds(samples, method, boot=boot)
        covered = (lo <= mean) & (mean <= hi)
        out[method] = {
            "coverage": round(float(covered.mean()), 4),
            "median_width": round(float(np.median(hi - lo)) / scale, 4),
            "covered": covered,
        }
    return out


def run(reps: int, resamples: int, seed: int) -> tuple[list[dict], dict]:
    """Every JSON line (but the choice) and, per method, n and bin of the shape's skewness,
    the coverages of the shapes there (for the table)."""
    rng = np.random.default_rng(seed)
    shapes: dict[str, tuple] = {}
    for name, (mean, sd, skew, zeros) in TEXTBOOK.items():
        shapes[name] = ("textbook", mean, sd, skew, zeros, None)
    for name, values in real_shapes().items():
        sd = float(values.std(ddof=0))
        skew = statistics.skewness(values)
        zeros = float((values == 0).mean())
        shapes[name] = ("real", float(values.mean()), sd, skew, zeros, values)
    lines, binned = [], {}
    for name, (kind, mean, sd, skew, zeros, values) in shapes.items():
        for n in SIZES:
            if values is None:
                samples = textbook(name, rng, (reps, n))
            else:
                samples = values[rng.integers(0, len(values), size=(reps, n))]
            result = measure(samples, mean, sd if kind == "textbook" else 1.0, resamples, rng)
            b = int(np.searchsorted(SKEW_EDGES, abs(skew), side="right"))
            for method, r in result.items():
                r.pop("covered")
                binned.setdefault((method, n, b), []).append(r["coverage"])
                lines.append({"bench": "interval_coverage", "shape": name, "kind": kind,
                              "skewness": round(float(skew), 2), "zero_share": round(zeros, 2),
                              "n": n, "method": method, **r, "reps": reps,
                              "resamples": resamples})  # fmt: skip
    return lines, binned


def choose(lines: list[dict]) -> dict:
    """Per method, over the real shapes at n ≥ :data:`CHOICE_FROM`: the mean |coverage −
    0.95| and the lowest coverage; the method with the smallest mean deviation."""
    real = [r for r in lines if r["kind"] == "real" and r["n"] >= CHOICE_FROM]
    scores = {}
    for method in statistics.METHODS:
        cov = np.array([r["coverage"] for r in real if r["method"] == method])
        scores[method] = {"mean_abs_dev": round(float(np.abs(cov - 0.95).mean()), 4),
                          "min_coverage": round(float(cov.min()), 4)}  # fmt: skip
    best = min(scores, key=lambda m: scores[m]["mean_abs_dev"])
    shapes = len({r["shape"] for r in real})
    return {"bench": "interval_choice", "from_n": CHOICE_FROM, "real_shapes": shapes,
            "scores": scores, "method": best}  # fmt: skip


def write_table(choice: dict, binned: dict, reps: int) -> None:
    """``coverage_table.py``: the chosen method and the coverage by n and skewness bin: the
    mean coverage of the shapes (real and textbook, each weighted alike) whose skewness lies
    in the bin (a bin without shapes takes the value of the bin below it)."""
    rows = {}
    for method in statistics.METHODS:
        table = []
        for b in range(len(SKEW_EDGES) + 1):
            row = []
            for i, n in enumerate(SIZES):
                shares = binned.get((method, n, b))
                value = round(float(np.mean(shares)), 3) if shares else table[b - 1][i]
                row.append(value)
            table.append(tuple(row))
        rows[method] = tuple(table)
    body = ",\n".join(f"    {json.dumps(m)}: (\n" + "".join(f"        {r},\n" for r in t) + "    )"
                      for m, t in rows.items())  # fmt: skip
    TABLE.write_text(
        '"""What ``benchmarks/bench_interval_coverage.py --write-table`` measured (written by it;\n'
        "do not edit): the interval method the report uses and every method's coverage of a\n"
        f"nominal 95 % interval of the mean ({reps} samples per shape and n), by the runs n\n"
        "(columns: :data:`N`) and the |skewness| of the shape sampled (rows: below 0.5, 0.5 to\n"
        "1, 1 to 2, 2 and more; :data:`SKEW_EDGES`): the mean over the real and textbook shapes\n"
        'of that skewness (the report looks a sample\'s skewness up)."""\n\n'
        f"METHOD = {json.dumps(choice['method'])}\n"
        '"""Closest to 95 % on the real sweeps\' paired differences at n ≥ 10."""\n'
        f"N = {SIZES}\nSKEW_EDGES = {SKEW_EDGES}\nCOVERAGE = {{\n{body},\n}}\n",
        encoding="utf-8",
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=2000, help="samples per shape and n")
    parser.add_argument("--resamples", type=int, default=1000, help="bootstrap resamples")
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--regenerate", nargs=2, metavar=("SWEEP_DIR", "NAME"))
    parser.add_argument("--write-table", action="store_true")
    args = parser.parse_args(argv)
    if args.regenerate:
        path = regenerate(Path(args.regenerate[0]), args.regenerate[1])
        print(f"wrote {path}", file=sys.stderr)
    start = time.process_time()
    lines, binned = run(args.reps, args.resamples, args.seed)
    for line in lines:
        print(json.dumps(line))
    choice = choose(lines)
    print(json.dumps({**choice, "cpu_s": round(time.process_time() - start, 1)}))
    if args.write_table:
        write_table(choice, binned, args.reps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
