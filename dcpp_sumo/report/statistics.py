"""Confidence intervals of a mean for small skewed samples, how many runs a study needs, and
tests across many cells (pure numpy/scipy; docs/statistics.md says which and why).

Every interval function takes samples as rows of a 2-D array (one sample per row, all of the
same size n ≥ 2) and returns the lower and upper bounds per row, so that the coverage
benchmark (``benchmarks/bench_interval_coverage.py``) measures exactly the code the report
runs. Methods (:data:`METHODS`):

- ``t``: Student's t interval, x̄ ± t₀.₉₇₅,ₙ₋₁ · s/√n.
- ``percentile``: the percentile bootstrap of the mean (the report's interval until 2026).
- ``bca``: the bias-corrected and accelerated bootstrap (Efron 1987), acceleration from the
  jackknife.
- ``bootstrap_t``: the studentized bootstrap: the 2.5th and 97.5th percentiles of
  (x̄* − x̄)/(s*/√n) over the resamples (Efron & Tibshirani 1993, ch. 12).
- ``johnson``: Johnson's (1978) skewness-corrected t: x̄ + μ̂₃/(6 s² n) ± t · s/√n.
- ``hall``: Hall's (1992) transformation of the t statistic, g(T) = T + γ̂T²/3 + γ̂²T³/27 +
  γ̂/(6n) with T = (x̄ − μ)/s and γ̂ the sample skewness, inverted at the normal quantiles.
- ``hall_bootstrap``: the same transformation bootstrapped (Zhou & Dinh 2005): the quantiles
  of √n·g(T*) over the resamples instead of the normal's.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
from scipy import special
from scipy import stats as sps

from dcpp_sumo.report import coverage_table

LEVEL = 0.95
"""The two-sided level of every interval."""
RESAMPLES = 2000
"""Bootstrap resamples per interval."""
METHODS = {
    "t": "Student's t",
    "percentile": "percentile bootstrap",
    "bca": "BCa bootstrap",
    "bootstrap_t": "bootstrap-t",
    "johnson": "Johnson's skewness-corrected t",
    "hall": "Hall's transformed t",
    "hall_bootstrap": "bootstrap of Hall's transformed t",
}
"""Interval methods: name → the words the report uses."""
BOOTSTRAPPED = frozenset({"percentile", "bca", "bootstrap_t", "hall_bootstrap"})
METHOD = coverage_table.METHOD
"""The method the report uses: the one the benchmark found closest to its nominal level on
the tool's real shapes (see :mod:`dcpp_sumo.report.coverage_table`)."""
REACHES = 0.945
"""A tabulated coverage counts as reaching 95 % from this value on (the benchmark's rows
have a Monte Carlo standard error of about 0.5 points)."""
WARN_BELOW = 0.90
"""Intervals whose tabulated coverage is below this are flagged in the report."""
EXACT_FLIPS = 12
"""Sign-flip tests enumerate all 2ⁿ sign patterns up to this n, else draw :data:`FLIPS`."""
FLIPS = 9999


# --- moments -------------------------------------------------------------------------------


def _moments(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row (last axis): the mean, the standard deviation (ddof 1) and the third central
    moment (divided by n)."""
    mean = x.mean(axis=-1)
    d = x - mean[..., None]
    sd = np.sqrt((d**2).sum(axis=-1) / (x.shape[-1] - 1))
    return mean, sd, (d**3).mean(axis=-1)


def skewness(values: Sequence[float]) -> float:
    """The sample skewness g₁ = m₃ / m₂^1.5 (moments divided by n); NaN below 3 values or
    without spread."""
    x = np.asarray([v for v in values if v == v], dtype=float)
    if len(x) < 3:
        return float("nan")
    d = x - x.mean()
    m2 = (d**2).mean()
    return float((d**3).mean() / m2**1.5) if m2 > 0 else float("nan")


def resample(x: np.ndarray, resamples: int, rng: np.random.Generator):
    """Per row of ``x`` and resample: the mean, the sd and the third central moment of a
    bootstrap resample (rows × resamples each), in chunks of about 8 M values."""
    m, n = x.shape
    out = [np.empty((m, resamples)) for _ in range(3)]
    step = max(1, 8_000_000 // (resamples * n))
    for start in range(0, m, step):
        rows = slice(start, min(m, start + step))
        idx = rng.integers(0, n, size=(rows.stop - rows.start, resamples, n))
        picked = np.take_along_axis(x[rows, None, :], idx, axis=-1)
        for array, value in zip(out, _moments(picked), strict=True):
            array[rows] = value
    return out


# --- intervals -----------------------------------------------------------------------------


def _tq(n: int, level: float) -> float:
    return float(sps.t.ppf(0.5 + level / 2, n - 1))


def hall_inverse(y: np.ndarray, gamma: np.ndarray, n: int) -> np.ndarray:
    """The inverse of Hall's g at ``y`` (g(T) = ((1 + γT/3)³ − 1)/γ + γ/(6n))."""
    small = np.abs(gamma) < 1e-8
    g = np.where(small, 1.0, gamma)
    inv = (3.0 / g) * (np.cbrt(1.0 + g * (y - g / (6 * n))) - 1.0)
    return np.where(small, y, inv)


def hall_g(t: np.ndarray, gamma: np.ndarray, n: int) -> np.ndarray:
    """Hall's transformation g(T) = T + γT²/3 + γ²T³/27 + γ/(6n) of a studentized mean."""
    return t + gamma * t**2 / 3 + gamma**2 * t**3 / 27 + gamma / (6 * n)


def _gamma(sd: np.ndarray, m3: np.ndarray, n: int) -> np.ndarray:
    """The skewness γ̂ = m₃ / σ̂³ (σ̂ with ddof 0), 0 without spread."""
    s0 = sd * math.sqrt((n - 1) / n)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(s0 > 0, m3 / s0**3, 0.0)


def _quantiles(draws: np.ndarray, level: float) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the quantiles of a two-sided ``level`` interval (NaNs left out; NaN for a row
    of NaNs)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        lo, hi = np.nanpercentile(draws, [50 * (1 - level), 50 * (1 + level)], axis=1)
    return lo, hi


def _bca(x, mean, means, level):
    n = x.shape[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        share = (means < mean[:, None]).mean(axis=1) + 0.5 * (means == mean[:, None]).mean(axis=1)
        z0 = special.ndtri(np.clip(share, 1e-6, 1 - 1e-6))
        jack = (x.sum(axis=1, keepdims=True) - x) / (n - 1)
        d = jack.mean(axis=1, keepdims=True) - jack
        a = (d**3).sum(axis=1) / (6 * ((d**2).sum(axis=1)) ** 1.5)
        a = np.where(np.isfinite(a), a, 0.0)
        z = special.ndtri(np.array([0.5 - level / 2, 0.5 + level / 2]))[:, None]
        alpha = special.ndtr(z0 + (z0 + z) / (1 - a * (z0 + z)))
    qs = np.clip(alpha * 100, 0, 100)
    lo = np.array([np.percentile(r, q) for r, q in zip(means, qs[0], strict=True)])
    hi = np.array([np.percentile(r, q) for r, q in zip(means, qs[1], strict=True)])
    return lo, hi


def bounds(
    x: np.ndarray,
    method: str,
    level: float = LEVEL,
    resamples: int = RESAMPLES,
    rng: np.random.Generator | None = None,
    boot: Sequence[np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The ``level`` interval of the mean of each row of ``x`` (rows × n, n ≥ 2) by
    ``method`` (:data:`METHODS`): (lower bounds, upper bounds). ``boot``: the rows'
    :func:`resample` to use (else drawn with ``rng``)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[1]
    mean, sd, m3 = _moments(x)
    se = sd / math.sqrt(n)
    tq = _tq(n, level)
    if method == "t":
        return mean - tq * se, mean + tq * se
    if method == "johnson":
        with np.errstate(divide="ignore", invalid="ignore"):
            shift = np.where(sd > 0, m3 / (6 * sd**2 * n), 0.0)
        return mean + shift - tq * se, mean + shift + tq * se
    gamma = _gamma(sd, m3, n)
    if method == "hall":
        z = special.ndtri(0.5 + level / 2) / math.sqrt(n)
        return mean - sd * hall_inverse(z, gamma, n), mean - sd * hall_inverse(-z, gamma, n)
    if method not in BOOTSTRAPPED:
        raise ValueError(f"unknown interval method {method!r}")
    if boot is None:
        boot = resample(x, resamples, rng or np.random.default_rng(0))
    means, sds, m3s = boot
    if method == "percentile":
        return _quantiles(means, level)
    if method == "bca":
        return _bca(x, mean, means, level)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (means - mean[:, None]) / (sds / math.sqrt(n))
        t = np.where(sds > 0, t, np.nan)  # resamples without spread are left out
        if method == "bootstrap_t":
            lo, hi = _quantiles(t, level)
            return mean - hi * se, mean - lo * se
        t0 = np.where(sds > 0, (means - mean[:, None]) / sds, np.nan)  # Hall's T*
    g = math.sqrt(n) * hall_g(t0, _gamma(sds, m3s, n), n)
    lo, hi = _quantiles(g, level)
    return (mean - sd * hall_inverse(hi / math.sqrt(n), gamma, n),
            mean - sd * hall_inverse(lo / math.sqrt(n), gamma, n))  # fmt: skip


def method_for(n: int, method: str = METHOD) -> str:
    """The method used for ``n`` values: ``method`` from the benchmark's smallest n on,
    Student's t below it (a bootstrap of 2–4 values has almost no distinct resamples)."""
    return method if n >= coverage_table.N[0] else "t"


def mean_ci(values: Sequence[float], seed: int = 0,
            method: str = METHOD) -> tuple[float, float, float]:  # fmt: skip
    """The mean of ``values`` (NaNs left out) and its 95 % interval by
    :func:`method_for` its n and ``method`` (NaN without values; the mean itself for one
    value or no spread)."""
    x = np.asarray([v for v in values if v == v], dtype=float)
    if len(x) == 0:
        return (float("nan"),) * 3
    if len(x) == 1 or np.all(x == x[0]):
        return (float(x.mean()),) * 3
    lo, hi = bounds(x[None, :], method_for(len(x), method), rng=np.random.default_rng(seed))
    return float(x.mean()), float(lo[0]), float(hi[0])


# --- what the benchmark measured -----------------------------------------------------------


def coverage(n: int, skew: float, method: str = METHOD) -> float:
    """The coverage the benchmark measured for ``method`` at ``n`` runs (the nearest
    tabulated n, rounding down) and a sample skewness of |``skew``| (its bin); NaN for
    n < 5, an unknown skewness or a method the table lacks."""
    table = coverage_table.COVERAGE.get(method)
    if table is None or n < coverage_table.N[0] or skew != skew:
        return float("nan")
    column = max(i for i, size in enumerate(coverage_table.N) if size <= n)
    row = int(np.searchsorted(coverage_table.SKEW_EDGES, abs(skew), side="right"))
    return float(table[row][column])


def runs_to_reach(skew: float, method: str = METHOD, level: float = REACHES,
                  at_least: int = 0) -> int | None:  # fmt: skip
    """The smallest tabulated n (from ``at_least`` on) whose coverage at |``skew``| reaches
    ``level`` (None when none of the table's does)."""
    for n in coverage_table.N:
        if n >= at_least and coverage(n, skew, method) >= level:
            return n
    return None


def runs_needed(values: Sequence[float], half_width: float, method: str = METHOD) -> float:
    """The paired runs for a 95 % interval of the mean of half-width ``half_width`` [s]: the
    smallest n with t₀.₉₇₅,ₙ₋₁ · s/√n ≤ ``half_width`` (s the sample standard deviation of
    ``values``), and at least the runs at which the benchmark found ``method`` to cover 95 %
    at the sample's skewness (NaN for fewer than two values; inf when the table's largest n
    does not reach 95 % there)."""
    x = np.asarray([v for v in values if v == v], dtype=float)
    if len(x) < 2 or not half_width > 0:
        return float("nan")
    s = float(x.std(ddof=1))
    n = max(2, math.ceil((1.959964 * s / half_width) ** 2))
    while s > 0 and _tq(n, LEVEL) * s / math.sqrt(n) > half_width:
        n += 1
    skew = skewness(x)
    if skew == skew:
        enough = runs_to_reach(skew, method)
        n = max(n, enough) if enough is not None else math.inf
    return float(n)


# --- tests across cells --------------------------------------------------------------------


def _flip_patterns(n: int, rng: np.random.Generator) -> np.ndarray:
    if n <= EXACT_FLIPS:
        codes = np.arange(2**n)[:, None] >> np.arange(n)[None, :]
        return 1.0 - 2.0 * (codes & 1)
    return rng.choice([-1.0, 1.0], size=(FLIPS, n))


def sign_flip_p(diffs: np.ndarray, seed: int = 0) -> np.ndarray:
    """Two-sided p-values of a sign-flip permutation test that each row of ``diffs`` (cells ×
    n paired differences, NaN-free) has mean 0: the share of sign patterns whose |mean| is at
    least the observed one (exact, all 2ⁿ patterns, up to :data:`EXACT_FLIPS` runs; else
    :data:`FLIPS` random patterns, seeded, with the observed one counted: (1 + k)/(1 + M))."""
    d = np.atleast_2d(np.asarray(diffs, dtype=float))
    n = d.shape[1]
    flips = _flip_patterns(n, np.random.default_rng(seed))
    observed = np.abs(d.sum(axis=1))
    tol = 1e-9 * np.maximum(1.0, np.abs(d).sum(axis=1))
    hits = np.zeros(len(d))
    step = max(1, 4_000_000 // len(flips))
    for start in range(0, len(d), step):
        block = slice(start, start + step)
        sums = np.abs(d[block] @ flips.T)
        hits[block] = (sums >= observed[block, None] - tol[block, None]).sum(axis=1)
    if n <= EXACT_FLIPS:
        return hits / len(flips)
    return (1.0 + hits) / (1.0 + len(flips))


def benjamini_hochberg(p: Sequence[float]) -> np.ndarray:
    """Benjamini–Hochberg adjusted p-values (q-values) of ``p``; NaNs stay NaN and do not
    count as comparisons. A cell is a finding at FDR 5 % where q ≤ 0.05."""
    p = np.asarray(p, dtype=float)
    q = np.full(p.shape, np.nan)
    ok = np.flatnonzero(p == p)
    if len(ok) == 0:
        return q
    order = ok[np.argsort(p[ok], kind="stable")]
    m = len(order)
    ranked = p[order] * m / np.arange(1, m + 1)
    q[order] = np.minimum(1.0, np.minimum.accumulate(ranked[::-1])[::-1])
    return q


def noise_p(near: float, draws: np.ndarray) -> float:
    """The p-value of a near difference against its noise draws: (1 + #{|draw| ≥ |near|}) /
    (1 + draws); NaN without a difference or draws."""
    if near != near or len(draws) == 0 or np.isnan(draws).any():
        return float("nan")
    return float((1 + (np.abs(draws) >= abs(near)).sum()) / (1 + len(draws)))


# --- an interval as the report shows it ----------------------------------------------------


def describe(values: Sequence[float], seed: int = 0, method: str = METHOD) -> dict:
    """The report's figures of a mean: ``mean``, ``low``, ``high`` (:func:`mean_ci`), ``n``
    (values), ``skewness``, ``coverage`` (what the benchmark measured for ``method`` at that
    n and skewness; NaN where it did not measure) and ``reach`` (the tabulated runs that
    cover 95 % at that skewness; None when none does)."""
    x = np.asarray([v for v in values if v == v], dtype=float)
    mean, low, high = mean_ci(x, seed, method)
    skew = skewness(x)
    known = skew == skew
    method = method_for(len(x), method)
    return {
        "method": method,
        "mean": mean,
        "low": low,
        "high": high,
        "n": len(x),
        "skewness": skew,
        "coverage": coverage(len(x), skew, method) if known else float("nan"),
        "reach": runs_to_reach(skew, method, at_least=len(x)) if known else None,
    }


def interval_words(d: dict, unit: str = " s") -> str:
    """An interval of :func:`describe` in words: its method, its bounds and the coverage the
    benchmark measured for it (flagged below :data:`WARN_BELOW`, with the runs that reach
    95 %); only the runs for one value."""
    runs = f"{d['n']} run{'s' if d['n'] != 1 else ''}"
    if d["n"] < 2:
        return runs
    text = f"{METHODS[d['method']]} 95 % CI {d['low']:.0f} to {d['high']:.0f}{unit}"
    cov = d["coverage"]
    if cov != cov:
        return f"{text} (coverage not measured at {d['n']} runs), {runs}"
    text += f", measured coverage {100 * cov:.0f} %"
    if cov < WARN_BELOW:
        reach = d["reach"]
        more = (f"{reach} runs reach 95 %" if reach is not None
                else f"no tabulated n up to {coverage_table.N[-1]} reaches 95 %")  # fmt: skip
        text += f" (below 90 % at this n and skewness {d['skewness']:.1f}: {more})"
    return f"{text}, {runs}"
