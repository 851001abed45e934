"""The report's tables: aggregates by strategy with bootstrap confidence intervals, the ego's
timings and ODD modifications, sensitivity to the swept parameters, the headline (pure)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pandas as pd

from dcpp_sumo.report import exposure
from dcpp_sumo.report.data import Collected, strategies_in
from dcpp_sumo.study import strategies as registry

STRATEGY_ORDER = registry.STRATEGIES
"""The order of the strategies in tables and figures: the registry's (a live view of it)."""
BOOTSTRAP = 2000
"""Bootstrap resamples for every 95 % confidence interval."""
REPLICATION_KEYS = frozenset({"simulation.seed", "placement.lane"})
"""Swept keys that replicate a case rather than change it (no sensitivity plot)."""
CI_HALF_WIDTH = 100.0
"""[s] The default 95 % CI half-width the runs needed are computed for."""
Z95 = 1.959964
"""The standard normal quantile of a two-sided 95 % interval."""


def bootstrap_ci(
    values: Sequence[float], seed: int = 0, resamples: int = BOOTSTRAP
) -> tuple[float, float, float]:
    """Mean and its 95 % percentile-bootstrap interval (NaN without values; the mean itself
    for a single value)."""
    x = np.asarray([v for v in values if v == v], dtype=float)
    if len(x) == 0:
        return (float("nan"),) * 3
    if len(x) == 1:
        return (float(x[0]),) * 3
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, len(x), size=(resamples, len(x)))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(x.mean()), float(lo), float(hi)


def _col(frame: pd.DataFrame, name: str) -> pd.Series:
    return frame[name] if name in frame.columns else pd.Series(np.nan, index=frame.index)


def runs_needed(values: Sequence[float], half_width: float) -> float:
    """The paired runs for a 95 % CI of the mean of half-width ``half_width`` [s]:
    n = (z·s / X)² rounded up, s the sample standard deviation of ``values`` (NaN for fewer
    than two values)."""
    x = np.asarray([v for v in values if v == v], dtype=float)
    if len(x) < 2 or not half_width > 0:
        return float("nan")
    return float(max(1, math.ceil((Z95 * x.std(ddof=1) / half_width) ** 2)))


def pooled_noise_floor(data: Collected, rows: Sequence[int]) -> float:
    """The noise floor of the mean near difference over ``rows`` of the table: the
    percentile of the absolute mean of their draws (draw by draw)."""
    draws = [data.noise[i] for i in rows if i in data.noise]
    if not draws:
        return float("nan")
    return exposure.noise_floor(np.mean(np.vstack(draws), axis=0))


def _within(near: float, floor: float) -> object:
    return bool(abs(near) <= floor) if near == near and floor == floor else None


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
        mean, lo, hi = bootstrap_ci(diffs)
        near_mean, near_lo, near_hi = bootstrap_ci(near)
        floor = pooled_noise_floor(data, list(ok.index))
        rows.append(
            {
                "strategy": strategy,
                "runs": len(g),
                "failed": int((g["status"] == "failed").sum()),
                "time_loss_s": _col(ok, "traffic.time_loss_s").mean(),
                "diff_vs_baseline_s": mean,
                "ci_low_s": lo,
                "ci_high_s": hi,
                "near_diff_s": near_mean,
                "near_ci_low_s": near_lo,
                "near_ci_high_s": near_hi,
                "far_diff_s": _col(ok, "far.diff_s").mean(),
                "noise_floor_s": floor,
                "within_noise": _within(near_mean, floor),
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
        row = {"case": int(case), **{k: g[k].iloc[0] for k in data.params if k in g},
               "strategy": strategy, "status": _statuses(g["status"])}  # fmt: skip
        if replicated:
            row["replicates"] = len(g)
        row.update(
            {
                "diff_vs_baseline_s": _col(ok, "vs_baseline.time_loss_diff_s").mean(),
                "near_diff_s": near,
                "noise_floor_s": floor,
                "within_noise": _within(near, floor),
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
    return pd.DataFrame(rows).sort_values(["case"], kind="stable").round(2).reset_index(drop=True)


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
            mean, lo, hi = bootstrap_ci(_col(g, "vs_baseline.time_loss_diff_s"))
            rows.append(
                {
                    key: value,
                    "strategy": strategy,
                    "runs": len(g),
                    "diff_vs_baseline_s": mean,
                    "ci_low_s": lo,
                    "ci_high_s": hi,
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


def _interval(low: float, high: float, runs: int | None = None) -> str:
    """``95 % CI a to b s`` (with the runs), or only the runs when there is one."""
    count = "" if runs is None else f"{runs} run{'s' if runs != 1 else ''}"
    if runs == 1 or low == high:
        return count or "1 run"
    text = f"95 % CI {low:.0f} to {high:.0f} s"
    return f"{text}, {count}" if count else text


def _noise_sentence(by: dict, radius: float) -> str | None:
    """The near vehicles' difference per strategy against its noise floor; the rest's."""
    parts, rest = [], []
    for strategy in STRATEGY_WORDS:
        r = by.get(strategy)
        if r is None or not _number(r.get("near_diff_s")) or not _number(r.get("noise_floor_s")):
            continue
        within = abs(r["near_diff_s"]) <= r["noise_floor_s"]
        verdict = "within the noise" if within else "above the noise"
        ci = _interval(r["near_ci_low_s"], r["near_ci_high_s"])
        parts.append(
            f"{strategy} {r['near_diff_s']:.0f} s ({ci}; {verdict}, floor "
            f"{r['noise_floor_s']:.0f} s)"
        )
        if _number(r.get("far_diff_s")):
            rest.append(f"{strategy} {r['far_diff_s']:.0f} s")
    if not parts:
        return None
    text = f"Of that, the vehicles whose routes pass within {radius:g} m of the obstacle: "
    text += "; ".join(parts) + "."
    if rest:
        text += " The rest of the traffic (routes farther away: the noise, and queues that "
        text += "reach farther): " + ", ".join(rest) + "."
    return text


def _runs_needed_sentence(by: dict, half_width: float) -> str | None:
    parts = []
    for strategy in STRATEGY_WORDS:
        r = by.get(strategy)
        if r is None or not _number(r.get("runs_needed")):
            continue
        near = r.get("near_runs_needed")
        extra = f" ({near:.0f} for the near vehicles' delay)" if _number(near) else ""
        parts.append(f"{strategy} {r['runs_needed']:.0f}{extra}")
    if not parts:
        return None
    return (f"Runs needed for a 95 % CI half-width of {half_width:g} s, from the variance "
            f"seen: {', '.join(parts)}.")  # fmt: skip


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


def headline_sentences(
    summary: pd.DataFrame,
    safety: pd.DataFrame | None = None,
    radius: float = exposure.NEAR_RADIUS,
    half_width: float = CI_HALF_WIDTH,
) -> list[str]:
    """The report's first paragraph, sentence by sentence, from the numbers: the time-loss
    difference per strategy with its CI; the near vehicles' against the noise floor and the
    rest's; the runs needed; the collisions caused."""
    by = {r["strategy"]: r for r in summary.to_dict("records")}

    def part(strategy: str, text: str) -> str | None:
        r = by.get(strategy)
        if r is None or r["diff_vs_baseline_s"] != r["diff_vs_baseline_s"]:
            return None
        ci = _interval(r["ci_low_s"], r["ci_high_s"], int(r["runs"]))
        return f"{text} {r['diff_vs_baseline_s']:.0f} s ({ci})"

    parts = [p for p in (part(s, words) for s, words in STRATEGY_WORDS.items()) if p]
    if not parts:
        first = "No run has a baseline to compare with: the report shows the runs' own figures."
        return [first, *filter(None, [_collision_sentence(safety)])]
    first = "; ".join(parts) + " of time loss per run, against the baseline without its obstacles."
    first = first[0].upper() + first[1:]  # (a sweep without wait begins with dcpp's words)
    rest = (_noise_sentence(by, radius), _runs_needed_sentence(by, half_width),
            _collision_sentence(safety))  # fmt: skip
    return [first, *filter(None, rest)]


def headline(
    summary: pd.DataFrame,
    safety: pd.DataFrame | None = None,
    radius: float = exposure.NEAR_RADIUS,
    half_width: float = CI_HALF_WIDTH,
) -> str:
    """:func:`headline_sentences` as one paragraph."""
    return " ".join(headline_sentences(summary, safety, radius, half_width))
