"""The report's tables: aggregates by strategy with bootstrap confidence intervals, the ego's
timings and ODD modifications, sensitivity to the swept parameters, the headline (pure)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from dcpp_sumo.report import exposure, statistics
from dcpp_sumo.report.data import Collected, strategies_in
from dcpp_sumo.study import strategies as registry

STRATEGY_ORDER = registry.STRATEGIES
"""The order of the strategies in tables and figures: the registry's (a live view of it)."""
BOOTSTRAP = statistics.RESAMPLES
"""Bootstrap resamples for every 95 % confidence interval."""
REPLICATION_KEYS = frozenset({"simulation.seed", "placement.lane"})
"""Swept keys that replicate a case rather than change it (no sensitivity plot)."""
CI_HALF_WIDTH = 100.0
"""[s] The default 95 % CI half-width the runs needed are computed for."""


def mean_ci(values: Sequence[float], seed: int = 0) -> tuple[float, float, float]:
    """Mean and its 95 % interval by the report's method (:data:`statistics.METHOD`; NaN
    without values, the mean itself for one value)."""
    return statistics.mean_ci(values, seed)


def _col(frame: pd.DataFrame, name: str) -> pd.Series:
    return frame[name] if name in frame.columns else pd.Series(np.nan, index=frame.index)


def runs_needed(values: Sequence[float], half_width: float) -> float:
    """The paired runs for a 95 % interval of half-width ``half_width`` [s]:
    :func:`statistics.runs_needed` (the t quantile, and the runs the benchmark found the
    report's interval to need at the sample's skewness)."""
    return statistics.runs_needed(values, half_width)


def pooled_draws(data: Collected, rows: Sequence[int]) -> np.ndarray:
    """The noise draws of the mean near difference over ``rows`` of the table: the mean of
    their draws, draw by draw (empty without draws)."""
    draws = [data.noise[i] for i in rows if i in data.noise]
    return np.mean(np.vstack(draws), axis=0) if draws else np.zeros(0)


def pooled_noise_floor(data: Collected, rows: Sequence[int]) -> float:
    """The noise floor of the mean near difference over ``rows`` of the table: the
    percentile of the absolute mean of their draws (draw by draw)."""
    draws = pooled_draws(data, rows)
    return exposure.noise_floor(draws) if len(draws) else float("nan")


def _within(near: float, floor: float) -> object:
    return bool(abs(near) <= floor) if near == near and floor == floor else None


def _coverage_columns(d: dict, prefix: str) -> dict:
    """The interval's method, sample skewness, the coverage the benchmark measured for it and
    the runs that reach 95 % there (NaN: none tabulated does)."""
    reach = d["reach"]
    return {
        f"{prefix}ci_method": d["method"] if d["n"] > 1 else "",
        f"{prefix}ci_runs": d["n"],
        f"{prefix}skewness": d["skewness"],
        f"{prefix}ci_coverage": d["coverage"],
        f"{prefix}ci_reach_runs": float(reach) if reach is not None else float("nan"),
    }


def by_strategy(data: Collected, half_width: float = CI_HALF_WIDTH) -> pd.DataFrame:
    """Traffic impact by strategy: runs, the time-loss difference to baseline with its CI,
    the near vehicles' difference with its CI, the far vehicles' (the noise) and the noise
    floor, the runs needed for a CI of ``half_width``, affected vehicles, their mean and p95
    extra delay, throughput, queue."""
    t = data.table
    rows = []
    for strategy in strategies_in(t, STRATEGY_ORDER):
        g = t[t["strategy"] == strategy]
        ok = g[g["status"] != "failed"]
        diffs, near = _col(ok, "vs_baseline.time_loss_diff_s"), _col(ok, "near.diff_s")
        total, close = statistics.describe(diffs), statistics.describe(near)
        floor = pooled_noise_floor(data, list(ok.index))
        rows.append(
            {
                "strategy": strategy,
                "runs": len(g),
                "failed": int((g["status"] == "failed").sum()),
                "time_loss_s": _col(ok, "traffic.time_loss_s").mean(),
                "diff_vs_baseline_s": total["mean"],
                "ci_low_s": total["low"],
                "ci_high_s": total["high"],
                **_coverage_columns(total, ""),
                "near_diff_s": close["mean"],
                "near_ci_low_s": close["low"],
                "near_ci_high_s": close["high"],
                **_coverage_columns(close, "near_"),
                "far_diff_s": _col(ok, "far.diff_s").mean(),
                "noise_floor_s": floor,
                "within_noise": _within(close["mean"], floor),
                "runs_needed": runs_needed(diffs, half_width),
                "near_runs_needed": runs_needed(near, half_width),
                "affected": _col(ok, "vs_baseline.affected").mean(),
                "affected_mean_s": _col(ok, "affected_mean_s").mean(),
                "affected_p95_s": _col(ok, "affected_p95_s").mean(),
                "throughput_veh_h": _col(ok, "throughput_veh_h").mean(),
                "max_queue": _col(ok, "traffic.max_queue_vehicles").max(),
                "missing_vehicles": _col(ok, "vs_baseline.missing").sum(),
            }
        )
    return pd.DataFrame(rows).round(2)


def safety(data: Collected) -> pd.DataFrame:
    """Collisions by strategy, and what the strategy added to the baseline of the same cases:
    SUMO's collisions (every one it saw), the ego's own apart, emergency brakes, SSM conflicts,
    teleports."""
    t = data.table
    rows = []
    for strategy in strategies_in(t, STRATEGY_ORDER):
        ok = t[(t["strategy"] == strategy) & (t["status"] != "failed")]
        more = _col(ok, "vs_baseline.collisions")
        rows.append(
            {
                "strategy": strategy,
                "runs": len(ok),
                "collisions": _col(ok, "traffic.collisions").sum(),
                "collisions_vs_baseline": more.sum(min_count=1),
                "cases_more_collisions": int((more > 0).sum()),
                "ego_collisions": _col(ok, "traffic.ego_collisions").sum(),
                "ego_collisions_vs_baseline": _col(ok, "vs_baseline.ego_collisions").sum(
                    min_count=1
                ),
                "emergency_brakes": _col(ok, "traffic.emergency_brakes").sum(),
                "ssm_conflicts": _col(ok, "ssm_conflicts").sum(),
                "teleports": _col(ok, "traffic.teleports").sum(),
            }
        )
    return pd.DataFrame(rows)


def _statuses(values: pd.Series) -> str:
    counts = values.value_counts()
    if len(values) == 1:
        return str(values.iloc[0])
    return ", ".join(f"{s} ×{n}" for s, n in counts.items())


def cases(data: Collected, baseline: str = "baseline",
          half_width: float = CI_HALF_WIDTH) -> pd.DataFrame:  # fmt: skip
    """One row per case and strategy (the baseline apart): the swept values, the replicates,
    the time-loss difference, near and far, the noise floor, collisions against the
    baseline's, the ego's resolution time (means over the replicates)."""
    t = data.table
    replicated = t.groupby("case")["combination"].nunique().max() > 1 if len(t) else False
    rows = []
    for (case, strategy), g in t.groupby(["case", "strategy"], sort=False):
        if strategy == baseline:
            continue
        ok = g[g["status"] != "failed"]
        base = t[(t["case"] == case) & (t["strategy"] == baseline)]
        near, floor = _col(ok, "near.diff_s").mean(), pooled_noise_floor(data, list(ok.index))
        diffs = _col(ok, "vs_baseline.time_loss_diff_s").dropna().to_numpy(dtype=float)
        row = {"case": int(case), **{k: g[k].iloc[0] for k in data.params if k in g},
               "strategy": strategy, "status": _statuses(g["status"])}  # fmt: skip
        if replicated:
            row["replicates"] = len(g)
        row.update(
            {
                "diff_vs_baseline_s": _col(ok, "vs_baseline.time_loss_diff_s").mean(),
                "near_diff_s": near,
                "noise_floor_s": floor,
                "noise_p": statistics.noise_p(near, pooled_draws(data, list(ok.index))),
                "p_value": float(statistics.sign_flip_p(diffs)[0]) if len(diffs) else np.nan,
                "far_diff_s": _col(ok, "far.diff_s").mean(),
                "collisions": _col(ok, "traffic.collisions").sum(),
                "baseline_collisions": _col(base, "traffic.collisions").sum(),
                "collisions_vs_baseline": _col(ok, "vs_baseline.collisions").sum(min_count=1),
                "ego_collisions": _col(ok, "traffic.ego_collisions").sum(),
                "ego_collisions_vs_baseline": _col(ok, "vs_baseline.ego_collisions").sum(
                    min_count=1
                ),
                "resolution_s": _col(ok, "ego.resolution_s").mean(),
                "near_vehicles": _col(ok, "near.vehicles").mean(),
                "far_vehicles": _col(ok, "far.vehicles").mean(),
            }
        )
        if replicated:
            diffs = _col(ok, "vs_baseline.time_loss_diff_s")
            row["sd_s"] = diffs.std(ddof=1) if diffs.notna().sum() > 1 else float("nan")
            row["runs_needed"] = runs_needed(diffs, half_width)
        rows.append(row)
    if not rows:
        return pd.DataFrame()
    frame = _verdicts(pd.DataFrame(rows))
    exact = frame[P_COLUMNS].round(4)
    frame = frame.round(2)
    frame[P_COLUMNS] = exact
    return frame.sort_values(["case"], kind="stable").reset_index(drop=True)


FDR = 0.05
"""The false discovery rate the cases' verdicts are held to (Benjamini–Hochberg)."""
P_COLUMNS = ["p_value", "q_value", "noise_p", "noise_q"]


def _verdicts(frame: pd.DataFrame) -> pd.DataFrame:
    """The cells' verdicts at :data:`FDR` across every cell of the table: ``q_value`` and
    ``differs`` (the sign-flip test of the replicates' differences), ``noise_q`` and
    ``above_noise`` (the near difference against its noise draws)."""
    q = statistics.benjamini_hochberg(frame["p_value"])
    nq = statistics.benjamini_hochberg(frame["noise_p"])
    at = frame.columns.get_loc("p_value") + 1
    frame.insert(at, "q_value", q)
    frame.insert(at + 1, "differs", [bool(v <= FDR) if v == v else None for v in q])
    at = frame.columns.get_loc("noise_p") + 1
    frame.insert(at, "noise_q", nq)
    frame.insert(at + 1, "above_noise", [bool(v <= FDR) if v == v else None for v in nq])
    return frame


def cells_compared(frame: pd.DataFrame) -> dict:
    """How many cells of :func:`cases` were compared with the baseline and found: ``cells``
    (with a p-value), ``differs``, ``noise_cells``, ``above_noise``."""
    if frame.empty or "p_value" not in frame:
        return {"cells": 0, "differs": 0, "noise_cells": 0, "above_noise": 0}
    return {
        "cells": int(frame["p_value"].notna().sum()),
        "differs": int((frame["differs"] == True).sum()),  # noqa: E712 (None stays out)
        "noise_cells": int(frame["noise_p"].notna().sum()),
        "above_noise": int((frame["above_noise"] == True).sum()),  # noqa: E712
    }


def verdicts_text(cases: pd.DataFrame) -> str:
    """What the cases table's verdict columns are, for the report."""
    n = cells_compared(cases)
    return (
        f"Verdicts across all {n['cells']} cells compared, at a false discovery rate of "
        f"{100 * FDR:.0f} % (Benjamini–Hochberg): p_value, a sign-flip permutation test "
        "of the replicates' paired differences (exact up to 12 replicates; one replicate gives "
        "1), q_value its adjusted value, differs: q_value ≤ 0.05; noise_p, the near "
        "difference against its noise draws, noise_q, above_noise the same. The noise floor "
        "and the case pages' per-run within_noise are unadjusted."
    )


def ego_table(data: Collected) -> pd.DataFrame:
    """The ego by strategy: blocked → resumed split into detection, planning, operator and
    execution; MRM and retry rates; planning time p50/p95."""
    t = data.table
    rows = []
    for strategy in strategies_in(t, STRATEGY_ORDER):
        g = t[(t["strategy"] == strategy) & (t["status"] != "failed")]
        blocked = g[_col(g, "ego.blocked_at").notna()]
        planning = _col(blocked, "ego.planning_ms")
        rows.append(
            {
                "strategy": strategy,
                "runs": len(g),
                "blocked_runs": len(blocked),
                "resolved": int((g["status"] == "resolved").sum()),
                "resolution_s": _col(blocked, "ego.resolution_s").mean(),
                "standstill_s": _col(blocked, "ego.blocked_s").mean(),
                "detection_s": _col(blocked, "ego.detection_s").mean(),
                "planning_s": planning.mean() / 1000.0,
                "operator_s": _col(blocked, "ego.operator_s").mean(),
                "execution_s": _col(blocked, "ego.execution_s").mean(),
                "mrm_rate": (_col(blocked, "ego.mrm") > 0).mean() if len(blocked) else np.nan,
                "retry_rate": (_col(blocked, "ego.rounds") > 1).mean() if len(blocked) else np.nan,
                "planning_p50_ms": planning.quantile(0.5) if planning.notna().any() else np.nan,
                "planning_p95_ms": planning.quantile(0.95) if planning.notna().any() else np.nan,
                "arrived": int(_col(g, "ego.arrived").eq(True).sum()),
            }
        )
    return pd.DataFrame(rows).round(3)


def odd_usage(data: Collected) -> pd.DataFrame:
    """ODD modifications used: per strategy and parameter, the runs using it and the metres."""
    t = data.table
    rows = []
    for column in sorted(c for c in t.columns if c.startswith("odd_m.")):
        for strategy, g in t.groupby("strategy"):
            used = g[g[column].fillna(0) > 0] if column in g else g.iloc[:0]
            if len(used):
                rows.append(
                    {
                        "strategy": strategy,
                        "parameter": column.removeprefix("odd_m."),
                        "runs": len(used),
                        "share_of_runs": round(len(used) / len(g), 3),
                        "metres_mean": round(used[column].mean(), 2),
                    }
                )
    counts = t.get("odd_parameters")
    if counts is not None:  # parameters used as crossings only (solid lines): no metres
        for (strategy, params), n in t.groupby(["strategy", "odd_parameters"]).size().items():
            for p in filter(None, str(params).split("+")):
                if not any(r["strategy"] == strategy and r["parameter"] == p for r in rows):
                    rows.append(
                        {
                            "strategy": strategy,
                            "parameter": p,
                            "runs": int(n),
                            "share_of_runs": round(n / (t["strategy"] == strategy).sum(), 3),
                            "metres_mean": 0.0,
                        }
                    )
    return pd.DataFrame(
        rows, columns=["strategy", "parameter", "runs", "share_of_runs", "metres_mean"]
    )


def sensitivity(data: Collected) -> dict[str, pd.DataFrame]:
    """Swept parameter → mean time-loss difference (and CI) by value and strategy."""
    out = {}
    t = data.table
    for key in data.params:
        if key in REPLICATION_KEYS or key not in t.columns or t[key].nunique() < 2:
            continue
        rows = []
        for (value, strategy), g in t.groupby([key, "strategy"]):
            d = statistics.describe(_col(g, "vs_baseline.time_loss_diff_s"))
            rows.append(
                {
                    key: value,
                    "strategy": strategy,
                    "runs": len(g),
                    "diff_vs_baseline_s": d["mean"],
                    "ci_low_s": d["low"],
                    "ci_high_s": d["high"],
                    **_coverage_columns(d, ""),
                }
            )
        out[key] = pd.DataFrame(rows)
    return out


STRATEGY_WORDS = {
    "wait": "An automated vehicle that waits behind the obstacle costs the traffic",
    "dcpp": "with DCPP and a remote operator",
    "human": "human drivers alone",
    "nominal_reroute": "rerouting in the nominal ODD",
}


def _number(value: float) -> bool:
    return isinstance(value, int | float) and value == value


def _described(r: dict, prefix: str, runs: int) -> dict:
    """An interval of the summary table back in :func:`statistics.describe`'s form."""
    reach = r.get(f"{prefix}ci_reach_runs")
    method = r.get(f"{prefix}ci_method")
    return {"low": r[f"{prefix}ci_low_s"], "high": r[f"{prefix}ci_high_s"], "n": runs,
            "method": method if isinstance(method, str) and method else statistics.METHOD,
            "skewness": r.get(f"{prefix}skewness", float("nan")),
            "coverage": r.get(f"{prefix}ci_coverage", float("nan")),
            "reach": int(reach) if _number(reach) else None}  # fmt: skip


def _interval(r: dict, prefix: str = "", with_runs: bool = True) -> str:
    """A row's interval in words: its method, bounds and measured coverage (and its runs)."""
    runs = r.get(f"{prefix}ci_runs")
    runs = int(runs) if _number(runs) else int(r.get("runs", 0) - r.get("failed", 0))
    words = statistics.interval_words(_described(r, prefix, runs))
    return words if with_runs else words.rsplit(", ", 1)[0]


def _noise_sentence(by: dict, radius: float) -> str | None:
    """The near vehicles' difference per strategy against its noise floor; the rest's."""
    parts, rest = [], []
    for strategy in STRATEGY_WORDS:
        r = by.get(strategy)
        if r is None or not _number(r.get("near_diff_s")) or not _number(r.get("noise_floor_s")):
            continue
        within = abs(r["near_diff_s"]) <= r["noise_floor_s"]
        verdict = "within the noise" if within else "above the noise"
        ci = _interval(r, "near_", with_runs=False)
        parts.append(
            f"{strategy} {r['near_diff_s']:.0f} s ({ci}; {verdict}, unadjusted, floor "
            f"{r['noise_floor_s']:.0f} s)"
        )
        if _number(r.get("far_diff_s")):
            rest.append(f"{strategy} {r['far_diff_s']:.0f} s")
    if not parts:
        return None
    text = f"Of that, the vehicles whose routes pass within {radius:g} m of the obstacle: "
    text += "; ".join(parts) + ". The floor is the 95th percentile of what as many far "
    alarms, comparisons = exposure.FALSE_ALARMS
    city, city_alarms, city_comparisons = exposure.FALSE_ALARMS_REAL_CITY
    text += "vehicles drawn at random lose together, scaled for their correlation: chance alone "
    text += f"exceeded it in {100 * alarms / comparisons:.1f} % of {comparisons} null "
    text += "comparisons on grid_town held out from the fit of that correlation and in "
    text += f"{100 * city_alarms / city_comparisons:.1f} % of {city_comparisons} on {city} "
    text += "(not measured on other networks; docs/statistics.md)."
    if rest:
        text += " The rest of the traffic (routes farther away: the noise, and queues that "
        text += "reach farther): " + ", ".join(rest) + "."
    return text


def _count(runs: float) -> str:
    top = statistics.coverage_table.N[-1]
    return f"more than {top}" if runs == float("inf") else f"{runs:.0f}"


def _runs_needed_sentence(by: dict, half_width: float) -> str | None:
    method = statistics.METHODS[statistics.METHOD]
    parts = []
    for strategy in STRATEGY_WORDS:
        r = by.get(strategy)
        if r is None or not _number(r.get("runs_needed")):
            continue
        near = r.get("near_runs_needed")
        extra = f" ({_count(near)} for the near vehicles' delay)" if _number(near) else ""
        parts.append(f"{strategy} {_count(r['runs_needed'])}{extra}")
    if not parts:
        return None
    return (f"Runs needed for a 95 % CI half-width of {half_width:g} s (the t quantile, the "
            f"variance seen, and at least the runs at which the {method} interval covered 95 % "
            f"at the skewness seen): {', '.join(parts)}.")  # fmt: skip


def _collision_sentence(safety: pd.DataFrame | None) -> str | None:
    if safety is None or safety.empty:
        return None
    by = {r["strategy"]: r for r in safety.to_dict("records")}
    more = [
        f"{s} {int(r['collisions_vs_baseline']):+d} ({int(r['collisions'])} against "
        f"{int(r['collisions'] - r['collisions_vs_baseline'])})"
        for s, r in by.items()
        if _number(r.get("collisions_vs_baseline")) and r["collisions_vs_baseline"] > 0
    ]
    ego = [f"{s} {int(r['ego_collisions'])}" for s, r in by.items()
           if _number(r.get("ego_collisions")) and r["ego_collisions"] > 0]  # fmt: skip
    text = []
    if more:
        text.append("Warning: more collisions than the baseline of the same cases: "
                    + ", ".join(more) + ".")  # fmt: skip
    elif safety["collisions"].fillna(0).sum() > 0:
        seen = ", ".join(f"{s} {int(r['collisions'])}" for s, r in by.items())
        text.append(f"SUMO's drivers collide in the baseline too ({seen} collisions); no "
                    "strategy has more than the baseline of its cases.")  # fmt: skip
    if ego:
        text.append("Warning: the ego collided: " + ", ".join(ego) + ".")
    return " ".join(text) or None


def _cells_sentence(cells: pd.DataFrame | None) -> str | None:
    """How many cells (case × strategy) were compared with the baseline and what was found
    at the false discovery rate :data:`FDR`."""
    if cells is None:
        return None
    n = cells_compared(cells)
    if not n["cells"]:
        return None
    fdr = f"{100 * FDR:.0f} %"
    return (
        f"Across the {n['cells']} cells (case × strategy) compared with their baseline, at a "
        f"false discovery rate of {fdr} (Benjamini–Hochberg): {n['differs']} differ from it "
        "(sign-flip permutation test of the replicates' paired differences; a cell of one run "
        f"cannot), {n['above_noise']} of {n['noise_cells']} are above the noise (the near "
        "vehicles' difference against its noise draws)."
    )


def headline_sentences(
    summary: pd.DataFrame,
    safety: pd.DataFrame | None = None,
    radius: float = exposure.NEAR_RADIUS,
    half_width: float = CI_HALF_WIDTH,
    cells: pd.DataFrame | None = None,
) -> list[str]:
    """The report's first paragraph, sentence by sentence, from the numbers: the time-loss
    difference per strategy with its CI (method and measured coverage); the near vehicles'
    against the noise floor and the rest's; the runs needed; the verdicts across ``cells``
    (:func:`cases`); the collisions caused."""
    by = {r["strategy"]: r for r in summary.to_dict("records")}

    def part(strategy: str, text: str) -> str | None:
        r = by.get(strategy)
        if r is None or r["diff_vs_baseline_s"] != r["diff_vs_baseline_s"]:
            return None
        return f"{text} {r['diff_vs_baseline_s']:.0f} s ({_interval(r)})"

    parts = [p for p in (part(s, words) for s, words in STRATEGY_WORDS.items()) if p]
    if not parts:
        first = "No run has a baseline to compare with: the report shows the runs' own figures."
        return [first, *filter(None, [_collision_sentence(safety)])]
    first = "; ".join(parts) + " of time loss per run, against the baseline without its obstacles."
    first = first[0].upper() + first[1:]  # (a sweep without wait begins with dcpp's words)
    rest = (_noise_sentence(by, radius), _runs_needed_sentence(by, half_width),
            _cells_sentence(cells), _collision_sentence(safety))  # fmt: skip
    return [first, *filter(None, rest)]


def headline(
    summary: pd.DataFrame,
    safety: pd.DataFrame | None = None,
    radius: float = exposure.NEAR_RADIUS,
    half_width: float = CI_HALF_WIDTH,
    cells: pd.DataFrame | None = None,
) -> str:
    """:func:`headline_sentences` as one paragraph."""
    return " ".join(headline_sentences(summary, safety, radius, half_width, cells))
