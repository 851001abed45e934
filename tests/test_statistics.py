"""The report's statistics: intervals that cover what they claim (checked by simulation against
known means), the sign-flip permutation test against brute-force enumeration, Benjamini–
Hochberg against a hand computation, the false discovery rate of many cells' verdicts over
1,000 simulated null sweeps, the power with a planted effect, and the runs needed."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.stats import t as t_dist

from dcpp_sumo.report import coverage_table, statistics

CELLS = 48
REPLICATES = 12  # exact sign-flip p-values (2^12 patterns): the smallest is 2/4096


def coverage_of(method: str, samples: np.ndarray, mean: float) -> float:
    lo, hi = statistics.bounds(samples, method, resamples=999, rng=np.random.default_rng(1))
    return float(((lo <= mean) & (mean <= hi)).mean())


def test_t_interval_covers_95_percent_of_normal_samples():
    rng = np.random.default_rng(7)
    samples = rng.normal(10.0, 3.0, size=(4000, 5))
    assert 0.94 <= coverage_of("t", samples, 10.0) <= 0.96
    lo, hi = statistics.bounds(samples[:1], "t")  # x̄ ± t(0.975, 4) s / √5, by hand
    x = samples[0]
    half = t_dist.ppf(0.975, 4) * x.std(ddof=1) / math.sqrt(5)
    assert (lo[0], hi[0]) == pytest.approx((x.mean() - half, x.mean() + half))


def test_bootstrap_t_covers_skewed_samples_better_than_the_percentile_bootstrap():
    rng = np.random.default_rng(3)
    samples = rng.lognormal(0.0, 1.0, size=(1000, 20))
    mean = math.exp(0.5)
    boot = statistics.resample(samples, 400, rng)
    percentile, studentized = (
        float(((lo <= mean) & (mean <= hi)).mean())
        for lo, hi in (
            statistics.bounds(samples, m, boot=boot) for m in ("percentile", "bootstrap_t")
        )
    )
    assert percentile < 0.89  # the issue measured 80-88 % for n = 10-30
    assert studentized > 0.90 and studentized > percentile + 0.04


def test_skewness_corrections_move_the_interval_toward_the_long_tail():
    x = np.array([[1.0, 1.2, 0.9, 1.1, 8.0, 1.0, 0.8, 1.3]])  # one long right tail
    t_lo, t_hi = statistics.bounds(x, "t")
    for method in ("johnson", "hall"):
        lo, hi = statistics.bounds(x, method)
        assert lo[0] > t_lo[0] and hi[0] > t_hi[0] - 1e-9, method
    gamma = np.array([0.0, 0.8, -1.5])  # Hall's g inverted: g(g⁻¹(y)) = y
    y = np.array([0.3, -0.2, 0.5])
    back = statistics.hall_g(statistics.hall_inverse(y, gamma, 10), gamma, 10)
    assert np.allclose(back, y)


def test_mean_ci_of_few_values_uses_t_and_says_so():
    d = statistics.describe([100.0, 300.0, 200.0])
    assert d["method"] == "t" and d["n"] == 3 and d["coverage"] != d["coverage"]  # NaN
    half = t_dist.ppf(0.975, 2) * 100.0 / math.sqrt(3)
    assert (d["low"], d["high"]) == pytest.approx((200.0 - half, 200.0 + half))
    words = statistics.interval_words(d)
    assert words.startswith("Student's t 95 % CI") and "coverage not measured" in words
    assert statistics.mean_ci([5.0]) == (5.0, 5.0, 5.0)


def test_interval_words_flag_a_coverage_below_90_percent():
    d = {"method": statistics.METHOD, "low": 10.0, "high": 90.0, "n": 10, "skewness": 2.5,
         "coverage": 0.84, "reach": 30}  # fmt: skip
    words = statistics.interval_words(d)
    assert statistics.METHODS[statistics.METHOD] in words and "measured coverage 84 %" in words
    assert "below 90 %" in words and "30 runs reach 95 %" in words
    words = statistics.interval_words({**d, "coverage": 0.93})
    assert "below 90 %" not in words and "measured coverage 93 %" in words


def test_coverage_is_read_from_the_benchmarks_table():
    table = coverage_table.COVERAGE[statistics.METHOD]
    assert statistics.coverage(10, 0.2) == table[0][1]
    assert statistics.coverage(12, -0.7) == table[1][1]  # |skewness|, n rounded down to 10
    assert statistics.coverage(60, 5.0) == table[3][4]
    assert math.isnan(statistics.coverage(4, 1.0))


def test_runs_needed_uses_t_and_the_skewness():
    rng = np.random.default_rng(5)
    values = rng.normal(0.0, 100.0, size=30)
    s = values.std(ddof=1)
    n = statistics.runs_needed(values, 50.0)
    by_t = next(k for k in range(2, 500) if t_dist.ppf(0.975, k - 1) * s / math.sqrt(k) <= 50.0)
    reach = statistics.runs_to_reach(statistics.skewness(values))
    assert n == (max(by_t, reach) if reach is not None else math.inf)
    assert n >= by_t > math.ceil((1.96 * s / 50.0) ** 2) - 1  # t needs at least what z did


def brute_force_p(d: np.ndarray) -> float:
    observed = abs(d.sum())
    sums = [abs((np.array(signs) * d).sum()) for signs in itertools.product((-1, 1), repeat=len(d))]
    return float(np.mean(np.array(sums) >= observed - 1e-9))


def test_sign_flip_p_exact_and_monte_carlo():
    assert statistics.sign_flip_p(np.array([1.0, 2.0, 3.0]))[0] == 0.25  # only +++ and ---
    assert statistics.sign_flip_p(np.array([[1.0, -1.0]]))[0] == 1.0
    rng = np.random.default_rng(2)
    small = rng.normal(0.5, 1.0, size=9)
    assert statistics.sign_flip_p(small)[0] == pytest.approx(brute_force_p(small))
    big = rng.normal(0.4, 1.0, size=15)  # Monte Carlo, seeded
    assert statistics.sign_flip_p(big)[0] == pytest.approx(brute_force_p(big), abs=0.01)
    assert statistics.sign_flip_p(big, seed=3)[0] == statistics.sign_flip_p(big, seed=3)[0]


def test_benjamini_hochberg_by_hand():
    # sorted 0.005, 0.01, 0.03, 0.04: × 4 / rank = 0.02, 0.02, 0.04, 0.04 (then monotone)
    q = statistics.benjamini_hochberg([0.01, 0.04, 0.03, 0.005, float("nan")])
    assert q[:4] == pytest.approx([0.02, 0.04, 0.04, 0.02]) and math.isnan(q[4])
    assert statistics.benjamini_hochberg([0.5, 0.9]) == pytest.approx([0.9, 0.9])


def sweeps(rng: np.random.Generator, count: int, effect: np.ndarray) -> np.ndarray:
    """``count`` sweeps × 48 cells × 12 paired differences: the difference of two skewed
    (lognormal) runs' time losses, symmetric under the null, plus ``effect`` per cell."""
    shape = (count, CELLS, REPLICATES)
    runs = rng.lognormal(4.0, 1.0, size=(2, *shape))
    return runs[0] - runs[1] + effect[None, :, None]


def verdicts(diffs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unadjusted (p ≤ 0.05) and FDR (q ≤ 0.05) findings per sweep and cell."""
    count = diffs.shape[0]
    p = statistics.sign_flip_p(diffs.reshape(-1, REPLICATES)).reshape(count, CELLS)
    q = np.vstack([statistics.benjamini_hochberg(row) for row in p])
    return p <= 0.05, q <= 0.05


def test_false_discovery_rate_over_1000_null_sweeps():
    rng = np.random.default_rng(2026)
    raw, fdr = verdicts(sweeps(rng, 1000, np.zeros(CELLS)))
    assert 1.8 <= raw.sum(axis=1).mean() <= 3.0  # unadjusted: about 2.4 false findings a sweep
    # every finding is false: the FDR is the share of sweeps with any finding
    assert fdr.any(axis=1).mean() <= 0.05
    assert fdr.sum() < raw.sum() / 20


def test_planted_effects_are_found_and_the_fdr_holds():
    rng = np.random.default_rng(11)
    effect = np.zeros(CELLS)
    planted = rng.choice(CELLS, size=10, replace=False)
    sd = math.sqrt(2 * (math.exp(1.0) - 1) * math.exp(1.0)) * math.exp(4.0)  # of a difference
    effect[planted] = 1.5 * sd
    _, fdr = verdicts(sweeps(rng, 200, effect))
    true = np.zeros(CELLS, dtype=bool)
    true[planted] = True
    found = fdr[:, true].sum(axis=1)
    false = fdr[:, ~true].sum(axis=1)
    assert found[0] >= 8 and found.mean() >= 8
    assert (false / np.maximum(1, false + found)).mean() <= 0.05


def test_noise_p_counts_the_draws_at_least_as_large():
    draws = np.array([-3.0, 1.0, 2.0, 5.0])
    assert statistics.noise_p(2.0, draws) == (1 + 3) / 5  # |−3|, 2 and 5 reach 2
    assert statistics.noise_p(-10.0, draws) == 1 / 5
    assert math.isnan(statistics.noise_p(float("nan"), draws))
