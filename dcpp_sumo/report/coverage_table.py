"""What ``benchmarks/bench_interval_coverage.py --write-table`` measured (written by it;
do not edit): the interval method the report uses and every method's coverage of a
nominal 95 % interval of the mean (2000 samples per shape and n), by the runs n
(columns: :data:`N`) and the |skewness| of the shape sampled (rows: below 0.5, 0.5 to
1, 1 to 2, 2 and more; :data:`SKEW_EDGES`): the mean over the real and textbook shapes
of that skewness (the report looks a sample's skewness up)."""

METHOD = "bootstrap_t"
"""Closest to 95 % on the real sweeps' paired differences at n ≥ 10."""
N = (5, 10, 20, 30, 50)
SKEW_EDGES = (0.5, 1.0, 2.0)
COVERAGE = {
    "t": (
        (0.945, 0.956, 0.953, 0.951, 0.949),
        (0.94, 0.94, 0.947, 0.938, 0.954),
        (0.915, 0.918, 0.936, 0.943, 0.935),
        (0.659, 0.69, 0.772, 0.827, 0.88),
    ),
    "percentile": (
        (0.826, 0.892, 0.911, 0.923, 0.933),
        (0.827, 0.888, 0.927, 0.925, 0.943),
        (0.805, 0.873, 0.91, 0.933, 0.93),
        (0.581, 0.66, 0.764, 0.824, 0.884),
    ),
    "bca": (
        (0.826, 0.874, 0.888, 0.908, 0.926),
        (0.827, 0.887, 0.929, 0.928, 0.946),
        (0.811, 0.88, 0.913, 0.935, 0.933),
        (0.605, 0.703, 0.776, 0.837, 0.896),
    ),
    "bootstrap_t": (
        (0.945, 0.944, 0.927, 0.929, 0.936),
        (0.936, 0.936, 0.948, 0.942, 0.955),
        (0.932, 0.94, 0.948, 0.947, 0.943),
        (0.724, 0.79, 0.848, 0.872, 0.915),
    ),
    "johnson": (
        (0.945, 0.956, 0.95, 0.95, 0.947),
        (0.941, 0.941, 0.947, 0.94, 0.954),
        (0.916, 0.92, 0.935, 0.944, 0.935),
        (0.66, 0.695, 0.777, 0.83, 0.886),
    ),
    "hall": (
        (0.879, 0.907, 0.907, 0.919, 0.931),
        (0.878, 0.911, 0.94, 0.934, 0.95),
        (0.864, 0.904, 0.931, 0.943, 0.94),
        (0.683, 0.766, 0.83, 0.866, 0.913),
    ),
    "hall_bootstrap": (
        (0.869, 0.894, 0.904, 0.92, 0.934),
        (0.87, 0.913, 0.946, 0.941, 0.954),
        (0.877, 0.918, 0.936, 0.943, 0.941),
        (0.707, 0.782, 0.829, 0.872, 0.91),
    ),
}
