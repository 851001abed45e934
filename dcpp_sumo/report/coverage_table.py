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
        (0.952, 0.948, 0.947, 0.95, 0.95),
        (0.939, 0.93, 0.94, 0.945, 0.949),
        (0.915, 0.918, 0.936, 0.943, 0.935),
        (0.758, 0.779, 0.812, 0.831, 0.871),
    ),
    "percentile": (
        (0.828, 0.895, 0.923, 0.93, 0.94),
        (0.827, 0.879, 0.921, 0.931, 0.939),
        (0.805, 0.873, 0.91, 0.933, 0.93),
        (0.663, 0.741, 0.803, 0.829, 0.872),
    ),
    "bca": (
        (0.835, 0.897, 0.923, 0.935, 0.943),
        (0.826, 0.877, 0.921, 0.933, 0.938),
        (0.811, 0.88, 0.913, 0.935, 0.933),
        (0.695, 0.775, 0.831, 0.85, 0.887),
    ),
    "bootstrap_t": (
        (0.945, 0.95, 0.95, 0.949, 0.951),
        (0.927, 0.929, 0.944, 0.95, 0.95),
        (0.932, 0.94, 0.948, 0.947, 0.943),
        (0.793, 0.871, 0.895, 0.893, 0.913),
    ),
    "johnson": (
        (0.952, 0.948, 0.947, 0.949, 0.95),
        (0.938, 0.93, 0.94, 0.946, 0.949),
        (0.916, 0.92, 0.935, 0.944, 0.935),
        (0.76, 0.786, 0.819, 0.836, 0.875),
    ),
    "hall": (
        (0.881, 0.919, 0.934, 0.941, 0.948),
        (0.877, 0.901, 0.931, 0.942, 0.946),
        (0.864, 0.904, 0.931, 0.943, 0.94),
        (0.774, 0.843, 0.881, 0.886, 0.912),
    ),
    "hall_bootstrap": (
        (0.891, 0.921, 0.939, 0.946, 0.948),
        (0.866, 0.908, 0.942, 0.949, 0.948),
        (0.877, 0.918, 0.936, 0.943, 0.941),
        (0.768, 0.863, 0.877, 0.89, 0.908),
    ),
}
