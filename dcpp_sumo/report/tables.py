"""The report's tables: aggregates by strategy with bootstrap confidence intervals, the ego's
timings and ODD modifications, sensitivity to the swept parameters, the headline (pure)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from dcpp_sumo.report.data import Collected, strategies_in

STRATEGY_ORDER = ("baseline", "human", "wait", "nominal_reroute", "dcpp")
BOOTSTRAP = 2000
"""Bootstrap resamples for every 95 % confidence interval."""
REPLICATION_KEYS = frozenset({"simulation.seed", "placement.lane"})
"""Swept keys that replicate a case rather than change it (no sensitivity plot)."""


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


def by_strategy(data: Collected) -> pd.DataFrame:
    """Traffic impact by strategy: runs, the time-loss difference to baseline with its CI,
    affected vehicles, their mean and p95 extra delay, throughput, queue, safety."""
    t = data.table
    rows = []
    for strategy in strategies_in(t, STRATEGY_ORDER):
        g = t[t["strategy"] == strategy]
        ok = g[g["status"] != "failed"]
        mean, lo, hi = bootstrap_ci(_col(ok, "vs_baseline.time_loss_diff_s"))
        rows.append(
            {
                "strategy": strategy,
                "runs": len(g),
                "failed": int((g["status"] == "failed").sum()),
                "time_loss_s": _col(ok, "traffic.time_loss_s").mean(),
                "diff_vs_baseline_s": mean,
                "ci_low_s": lo,
                "ci_high_s": hi,
                "affected": _col(ok, "vs_baseline.affected").mean(),
                "affected_mean_s": _col(ok, "affected_mean_s").mean(),
                "affected_p95_s": _col(ok, "affected_p95_s").mean(),
                "throughput_veh_h": _col(ok, "throughput_veh_h").mean(),
                "max_queue": _col(ok, "traffic.max_queue_vehicles").max(),
                "emergency_brakes": _col(ok, "traffic.emergency_brakes").sum(),
                "ssm_conflicts": _col(ok, "ssm_conflicts").sum(),
                "collisions": _col(ok, "traffic.collisions").sum(),
                "teleports": _col(ok, "traffic.teleports").sum(),
                "missing_vehicles": _col(ok, "vs_baseline.missing").sum(),
            }
        )
    return pd.DataFrame(rows).round(2)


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
                "arrived": int(_col(g, "ego.arrived").fillna(False).astype(bool).sum()),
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


def headline(summary: pd.DataFrame) -> str:
    """The report's first sentence, from the numbers."""
    by = {r["strategy"]: r for r in summary.to_dict("records")}

    def part(strategy: str, text: str) -> str | None:
        r = by.get(strategy)
        if r is None or r["diff_vs_baseline_s"] != r["diff_vs_baseline_s"]:
            return None
        ci = (
            f" (95 % CI {r['ci_low_s']:.0f} to {r['ci_high_s']:.0f} s, {r['runs']} run"
            f"{'s' if r['runs'] != 1 else ''})"
        )
        return f"{text} {r['diff_vs_baseline_s']:.0f} s{ci}"

    parts = [
        p
        for p in (
            part("wait", "An automated vehicle that waits behind the obstacle costs the traffic"),
            part("dcpp", "with DCPP and a remote operator"),
            part("human", "human drivers alone"),
            part("nominal_reroute", "rerouting in the nominal ODD"),
        )
        if p
    ]
    if not parts:
        return "No run has a baseline to compare with: the report shows the runs' own figures."
    text = "; ".join(parts) + " of time loss per blockage, against the baseline without it."
    collisions = summary["collisions"].sum() if "collisions" in summary else 0
    if collisions:
        text += f" Warning: {int(collisions)} collision(s) in SUMO's collision output."
    return text
