"""Staffing curves of a sweep over ``operators.count``: how many remote operators a fleet of
automated vehicles needs (pure: the report's table in, tables and sentences out).

A *fleet* is one combination of the other swept values (e.g. ``fleet.automated_share``) and
one strategy that asks the control centre; its *staffings* are the operator counts swept.
Per fleet and staffing, over the replicates:

- the waits for an operator are pooled over the runs' requests (a request never assigned
  counts with its wait so far, a lower bound) for the 95th percentile and the share answered
  within :data:`~dcpp_sumo.operators.control_centre.WAIT_TARGET`; their 95 % intervals come
  from a cluster bootstrap that resamples whole runs (requests of one run are not
  independent);
- the traffic's time loss against the baseline of the same case, the automated vehicles'
  blocked time per hour in service and the operators' utilisation are means over the runs
  with the report's interval of a mean (:data:`statistics.METHOD`, whose coverage the
  benchmark measured); the cluster-bootstrap intervals of the p95 wait and the share are
  percentile intervals of nominal level 95 %, their coverage not measured.

The x axis is operators per 100 automated vehicles *in service* (the mean number in the
network, ``fleet.mean_automated``). The headline names, per fleet, the smallest staffing that
answers :data:`ANSWERED_SHARE` of the requests within the target; its interval is the spread
of that smallest staffing over bootstrap resamples of the runs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from dcpp_sumo.operators.control_centre import WAIT_TARGET
from dcpp_sumo.report import statistics
from dcpp_sumo.report.data import Collected
from dcpp_sumo.report.tables import BOOTSTRAP, REPLICATION_KEYS, mean_ci

STAFFING_KEY = "operators.count"
"""The swept key the curves run along."""
ANSWERED_SHARE = 0.95
"""The share of requests the headline's staffing answers within the target wait."""
PER = 100.0
"""Operators are counted per this many automated vehicles in service."""


def applies(data: Collected) -> bool:
    """The report has staffing curves: ``operators.count`` is swept over at least two values
    and some run sent requests (runs of a version before ``fleet.mean_automated`` have none)."""
    t = data.table
    return (
        STAFFING_KEY in data.params
        and {STAFFING_KEY, "fleet.mean_automated", "fleet.blocked_s"} <= set(t.columns)
        and t[STAFFING_KEY].nunique() >= 2
        and "fleet.requests" in t.columns
        and bool((t["fleet.requests"].fillna(0) > 0).any())
    )


def fleet_keys(data: Collected) -> list[str]:
    """The swept keys that tell one fleet from another (not the staffing, not replicates)."""
    return [k for k in data.params if k != STAFFING_KEY and k not in REPLICATION_KEYS]


Waits = tuple[np.ndarray, np.ndarray]
"""One run's requests: their waits [s] and whether each is complete (assigned)."""


def _pooled(waits: Sequence[Waits]) -> tuple[float, float, float, int]:
    """Over the requests of ``waits`` (one pair per run): the 95th percentile and the mean of
    the waits [s], the share answered within the target (of the requests whose wait is known
    to be over or under it), and the requests."""
    if not waits or not sum(len(w) for w, _ in waits):
        return float("nan"), float("nan"), float("nan"), 0
    w = np.concatenate([w for w, _ in waits])
    over = w > WAIT_TARGET
    known = over | np.concatenate([c for _, c in waits])
    share = float((~over & known).sum() / known.sum()) if known.any() else float("nan")
    return float(np.percentile(w, 95)), float(w.mean()), share, len(w)


def _cluster_ci(waits: Sequence[Waits], rng: np.random.Generator,
                resamples: int) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Bootstrap draws of (p95 wait, share within target), resampling whole runs."""
    n = len(waits)
    p95, share = np.full(resamples, np.nan), np.full(resamples, np.nan)
    if n < 2:
        return p95, share
    for b in range(resamples):
        pick = [waits[i] for i in rng.integers(0, n, n)]
        p95[b], _, share[b], _ = _pooled(pick)
    return p95, share


def _interval(draws: np.ndarray, point: float) -> tuple[float, float]:
    draws = draws[draws == draws]
    if len(draws) == 0:
        return point, point
    lo, hi = np.percentile(draws, [2.5, 97.5])
    return float(lo), float(hi)


def _per_hour(g: pd.DataFrame) -> pd.Series:
    """The automated vehicles' blocked time [s] per hour one of them is in service."""
    hours = g["fleet.mean_automated"] * g["simulated_s"] / 3600.0
    return g["fleet.blocked_s"] / hours.where(hours > 0)


def curves(data: Collected, resamples: int = BOOTSTRAP // 4, seed: int = 0
           ) -> tuple[pd.DataFrame, dict[tuple, np.ndarray]]:  # fmt: skip
    """One row per fleet and staffing (the figures with their 95 % intervals), and per row
    the bootstrap draws of the share answered within the target (for :func:`smallest`)."""
    t = data.table
    t = t[(t["status"] != "failed") & t["fleet.requests"].notna()]
    asking = t.groupby("strategy")["fleet.requests"].sum()
    t = t[t["strategy"].isin(asking[asking > 0].index)]
    keys = ["strategy", *fleet_keys(data)]
    waits = {
        rid: (g["wait_s"].to_numpy(dtype=float), g["complete"].to_numpy(dtype=bool))
        for rid, g in data.waits.groupby("run_id")
    }
    rng = np.random.default_rng(seed)
    rows, draws = [], {}
    for key, g in t.groupby([*keys, STAFFING_KEY], sort=True, dropna=False):
        runs_waits = [waits[r] for r in g["run_id"] if r in waits]
        p95, mean_wait, share, requests = _pooled(runs_waits)
        p95_draws, share_draws = _cluster_ci(runs_waits, rng, resamples)
        in_service = float(g["fleet.mean_automated"].mean())
        loss = mean_ci(g.get("vs_baseline.time_loss_diff_s", pd.Series(dtype=float)))
        blocked = mean_ci(_per_hour(g))
        util = mean_ci(g["fleet.operator_utilisation"])
        row = dict(zip(keys, key[:-1], strict=True))
        operators = int(key[-1])
        p95_low, p95_high = _interval(p95_draws, p95)
        share_low, share_high = _interval(share_draws, share)
        row.update(
            {
                "operators": operators,
                "runs": len(g),
                "automated_in_service": round(in_service, 2),
                "operators_per_100": PER * operators / in_service if in_service > 0 else np.nan,
                "requests": requests,
                "mean_wait_s": mean_wait,
                "p95_wait_s": p95,
                "p95_wait_low_s": p95_low,
                "p95_wait_high_s": p95_high,
                "within_target": share,
                "within_target_low": share_low,
                "within_target_high": share_high,
                "time_loss_vs_baseline_s": loss[0],
                "time_loss_low_s": loss[1],
                "time_loss_high_s": loss[2],
                "blocked_s_per_av_h": blocked[0],
                "blocked_low_s": blocked[1],
                "blocked_high_s": blocked[2],
                "utilisation": util[0],
                "utilisation_low": util[1],
                "utilisation_high": util[2],
                "mrm_per_run": float(g["fleet.mrm"].mean()) if "fleet.mrm" in g else np.nan,
            }
        )
        draws[tuple(key)] = np.where(share_draws == share_draws, share_draws, share)
        rows.append(row)
    return pd.DataFrame(rows), draws


def fleets(frame: pd.DataFrame, keys: Sequence[str]) -> list[tuple[tuple, pd.DataFrame]]:
    """The curves' rows fleet by fleet (sorted by staffing)."""
    if frame.empty:
        return []
    groups = frame.groupby(list(keys), sort=True, dropna=False)
    return [(k if isinstance(k, tuple) else (k,), g.sort_values("operators")) for k, g in groups]


def smallest(rows: pd.DataFrame, draws: Mapping[tuple, np.ndarray], keys: Sequence[str],
             share: float = ANSWERED_SHARE) -> tuple[int | None, float, float]:  # fmt: skip
    """The smallest operator count of one fleet's ``rows`` that answers ``share`` of the
    requests within the target, and the 2.5th and 97.5th percentiles of that smallest count
    in operators per 100 automated vehicles in service over the bootstrap draws (inf where a
    draw meets it nowhere); None when no staffing meets it."""
    rows = rows.sort_values("operators")
    met = rows[rows["within_target"] >= share]
    best = int(met["operators"].iloc[0]) if len(met) else None
    per = rows["operators_per_100"].to_numpy(dtype=float)
    stacked = np.vstack([draws[(*(r[k] for k in keys), r["operators"])]
                         for r in rows.to_dict("records")])  # fmt: skip
    ok = stacked >= share  # staffing × draw
    first = np.where(ok.any(axis=0), per[np.argmax(ok, axis=0)], np.inf)
    lo, hi = np.percentile(first, [2.5, 97.5], method="inverted_cdf")  # values of the set
    return best, float(lo), float(hi)


def _label(keys: Sequence[str], values: Sequence) -> str:
    parts = [f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}"
             for k, v in zip(keys, values, strict=True)]  # fmt: skip
    return ", ".join(parts)


def label(keys: Sequence[str], values: Sequence) -> str:
    """A fleet's name in tables and legends: its strategy, then its swept values."""
    strategy, rest = values[0], values[1:]
    name = _label(keys[1:], rest)
    return f"{strategy}: {name}" if name else str(strategy)


CLUSTER = "percentile cluster-bootstrap interval of nominal 95 %, coverage not measured:"
"""How the staffing sentences name the intervals of a pooled share (not a mean)."""


def _pct(value: float) -> str:
    return f"{100.0 * value:.0f} %"


def _per_text(value: float) -> str:
    return "none of the staffings swept" if value == np.inf else f"{value:.1f}"


def sentences(frame: pd.DataFrame, draws: Mapping[tuple, np.ndarray],
              keys: Sequence[str]) -> list[str]:  # fmt: skip
    """The staffing headline: per fleet, the smallest staffing that answers
    :data:`ANSWERED_SHARE` of the requests within the target wait, with its interval."""
    out = []
    target = f"{_pct(ANSWERED_SHARE)} of requests within {WAIT_TARGET:g} s"
    for values, rows in fleets(frame, keys):
        name = label(keys, values)
        in_service = rows["automated_in_service"].mean()
        best, lo, hi = smallest(rows, draws, keys)
        if best is None:
            top = rows.iloc[-1]
            out.append(
                f"{name} ({in_service:.0f} automated vehicles in service): no staffing swept "
                f"answers {target}; {int(top['operators'])} operators answer "
                f"{_pct(top['within_target'])} ({CLUSTER} {_pct(top['within_target_low'])} to "
                f"{_pct(top['within_target_high'])})."
            )
            continue
        row = rows[rows["operators"] == best].iloc[0]
        out.append(
            f"{name} ({in_service:.0f} automated vehicles in service): {best} operator"
            f"{'s' if best != 1 else ''} ({row['operators_per_100']:.1f} per 100 in service) "
            f"answer {target} ({_pct(row['within_target'])}, {CLUSTER} "
            f"{_pct(row['within_target_low'])} to {_pct(row['within_target_high'])}, "
            f"{int(row['runs'])} runs); the smallest such staffing over resampled runs (2.5th "
            f"to 97.5th percentile, coverage not measured): {_per_text(lo)} to {_per_text(hi)} "
            "per 100."
        )
    return out


def table(frame: pd.DataFrame, keys: Sequence[str]) -> pd.DataFrame:
    """The curves for the report: rounded, intervals as ``low–high`` text."""
    if frame.empty:
        return frame

    def span(lo: str, hi: str, digits: int, pct: bool = False) -> pd.Series:
        f = _pct if pct else (lambda v: f"{v:.{digits}f}")
        return frame[lo].map(f) + " to " + frame[hi].map(f)

    return pd.DataFrame(
        {
            **{k: frame[k] for k in keys},
            "operators": frame["operators"],
            "per_100_in_service": frame["operators_per_100"].round(2),
            "runs": frame["runs"],
            "requests": frame["requests"],
            "p95_wait_s": frame["p95_wait_s"].round(1),
            "p95_wait_ci_s": span("p95_wait_low_s", "p95_wait_high_s", 1),
            f"within_{WAIT_TARGET:g}s": frame["within_target"].round(3),
            f"within_{WAIT_TARGET:g}s_ci": span(
                "within_target_low", "within_target_high", 0, pct=True
            ),
            "time_loss_vs_baseline_s": frame["time_loss_vs_baseline_s"].round(0),
            "time_loss_ci_s": span("time_loss_low_s", "time_loss_high_s", 0),
            "mean_ci_method": statistics.METHOD,
            "blocked_s_per_av_h": frame["blocked_s_per_av_h"].round(1),
            "utilisation": frame["utilisation"].round(3),
            "mrm_per_run": frame["mrm_per_run"].round(1),
        }
    )
