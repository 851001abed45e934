"""What ``benchmarks/bench_interval_coverage.py --write-table`` measured (written by it;
do not edit): the interval method the report uses and every method's coverage of a
nominal 95 % interval of the mean (200 samples per shape and n), by the runs n
(columns: :data:`N`) and the sample's |skewness| (rows: below 0.5, 0.5 to 1, 1 to 2,
2 and more; :data:`SKEW_EDGES`): over the samples of that skewness drawn from the real
sweeps' shapes (benchmarks/data), each shape weighted alike; where they gave fewer
than 20, the textbook shapes'."""

METHOD = "t"
"""Closest to 95 % on the real sweeps' paired differences at n ≥ 10."""
N = (5, 10, 20, 30, 50)
SKEW_EDGES = (0.5, 1.0, 2.0)
COVERAGE = {
    "t": (
        (0.947, 0.94, 0.95, 0.954, 0.961),
        (0.93, 0.937, 0.94, 0.936, 0.952),
        (0.852, 0.804, 0.763, 0.764, 0.784),
        (0.852, 0.863, 0.895, 0.91, 0.891),
    ),
    "percentile": (
        (0.857, 0.881, 0.914, 0.94, 0.943),
        (0.84, 0.902, 0.935, 0.936, 0.93),
        (0.673, 0.761, 0.747, 0.719, 0.784),
        (0.673, 0.858, 0.894, 0.905, 0.877),
    ),
    "bca": (
        (0.862, 0.881, 0.928, 0.942, 0.937),
        (0.829, 0.891, 0.935, 0.945, 0.907),
        (0.653, 0.786, 0.77, 0.769, 0.802),
        (0.653, 0.882, 0.91, 0.921, 0.886),
    ),
    "bootstrap_t": (
        (0.953, 0.951, 0.947, 0.954, 0.945),
        (0.9, 0.926, 0.956, 0.954, 0.955),
        (0.832, 0.895, 0.863, 0.854, 0.82),
        (0.832, 0.923, 0.984, 0.967, 0.933),
    ),
    "johnson": (
        (0.947, 0.94, 0.948, 0.956, 0.961),
        (0.924, 0.937, 0.94, 0.936, 0.952),
        (0.852, 0.808, 0.767, 0.768, 0.784),
        (0.852, 0.873, 0.898, 0.912, 0.894),
    ),
    "hall": (
        (0.901, 0.912, 0.943, 0.944, 0.957),
        (0.876, 0.914, 0.951, 0.954, 0.952),
        (0.81, 0.895, 0.83, 0.832, 0.811),
        (0.81, 0.964, 0.978, 0.961, 0.932),
    ),
    "hall_bootstrap": (
        (0.903, 0.912, 0.933, 0.942, 0.946),
        (0.859, 0.926, 0.951, 0.954, 0.93),
        (0.767, 0.909, 0.849, 0.786, 0.73),
        (0.767, 0.904, 0.968, 0.952, 0.927),
    ),
}
