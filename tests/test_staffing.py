"""Staffing curves (report.staffing), pure: request waits from requests.csv rows, pooled
percentiles against numpy, the smallest staffing that meets the target, the headline."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from dcpp_sumo.report import staffing
from dcpp_sumo.report.data import Collected, request_waits


def test_request_waits_count_unassigned_requests_until_withdrawn_or_the_end():
    rows = pd.DataFrame(
        {
            "requested": [10.0, 20.0, 30.0],
            "assigned": [15.0, np.nan, np.nan],
            "withdrawn": [np.nan, 26.0, np.nan],
        }
    )
    out = request_waits(rows, end=100.0)
    assert out["wait_s"].tolist() == [5.0, 6.0, 70.0]
    assert out["complete"].tolist() == [True, False, False]


def _collected(waits_by_run: dict[str, list[float]], operators: dict[str, int]) -> Collected:
    """A sweep of one fleet: runs with the given (complete) waits and operator counts."""
    rows = []
    for rid, waits in waits_by_run.items():
        rows.append(
            {
                "run_id": rid,
                "strategy": "dcpp",
                "status": "complete",
                "operators.count": operators[rid],
                "fleet.automated_share": 0.3,
                "fleet.requests": len(waits),
                "fleet.mean_automated": 20.0,
                "fleet.blocked_s": 360.0,
                "fleet.operator_utilisation": 0.5,
                "fleet.mrm": 1,
                "simulated_s": 3600.0,
                "vs_baseline.time_loss_diff_s": 100.0 * operators[rid],
            }
        )
    waits = pd.concat(
        [pd.DataFrame({"run_id": rid, "wait_s": w, "complete": True}) for rid, w in
         waits_by_run.items()],
        ignore_index=True,
    )  # fmt: skip
    return Collected("sweep", Path("."), pd.DataFrame(rows), pd.DataFrame(),
                     ["fleet.automated_share", "operators.count"], waits=waits)  # fmt: skip


def test_curves_pool_the_replicates_requests_and_find_the_smallest_staffing():
    rng = np.random.default_rng(4)
    slow = {f"a{i}": list(rng.uniform(0, 90, 40)) for i in range(3)}  # 1 operator: a third late
    fast = {f"b{i}": list(rng.uniform(0, 20, 40)) for i in range(3)}  # 2 operators: none late
    data = _collected({**slow, **fast}, {**dict.fromkeys(slow, 1), **dict.fromkeys(fast, 2)})
    assert staffing.applies(data)
    frame, draws = staffing.curves(data, resamples=200)
    one, two = frame.sort_values("operators").to_dict("records")
    pooled = np.concatenate(list(slow.values()))
    assert one["p95_wait_s"] == pytest.approx(np.percentile(pooled, 95))
    assert one["within_target"] == pytest.approx((pooled <= 30.0).mean())
    assert one["p95_wait_low_s"] <= one["p95_wait_s"] <= one["p95_wait_high_s"]
    assert two["within_target"] == 1.0
    assert one["operators_per_100"] == pytest.approx(5.0)  # 1 per 20 in service
    assert one["blocked_s_per_av_h"] == pytest.approx(360.0 / 20.0)
    keys = ["strategy", "fleet.automated_share"]
    best, lo, hi = staffing.smallest(frame, draws, keys)
    assert (best, lo, hi) == (2, 10.0, 10.0)
    text = staffing.sentences(frame, draws, keys)
    assert len(text) == 1 and "2 operators (10.0 per 100 in service)" in text[0]


def test_no_staffing_meeting_the_target_is_said():
    data = _collected({"a": [40.0, 50.0], "b": [35.0, 10.0]}, {"a": 1, "b": 2})
    frame, draws = staffing.curves(data, resamples=50)
    keys = ["strategy", "fleet.automated_share"]
    assert staffing.smallest(frame, draws, keys)[0] is None
    assert "no staffing swept answers 95 %" in staffing.sentences(frame, draws, keys)[0]


def test_censored_waits_below_the_target_are_left_out_of_the_share():
    data = _collected({"a": [5.0, 50.0], "b": [1.0]}, {"a": 1, "b": 2})
    data.waits.loc[0, "complete"] = False  # withdrawn after 5 s: would it have waited > 30?
    frame, _ = staffing.curves(data, resamples=10)
    assert frame.sort_values("operators")["within_target"].tolist() == [0.0, 1.0]
