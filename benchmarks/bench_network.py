"""Benchmark: build time and memory of ``load_segment_map`` on the real SUMO networks.

Prints one JSON object per line on stdout and nothing else: one ``segment_map`` line per
network, then one ``segment_map_summary`` line. Each network is measured in a fresh
subprocess, so memory peaks of one network don't carry over to the next. Progress and
problems go to stderr. Field meanings: benchmarks/README.md.

    python benchmarks/bench_network.py [--networks DIR] [--repeat R] [--only NAME ...]
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_NETWORKS = PROJECT_ROOT.parent / "shared" / "networks"
TARGET_S = 2.0
"""Build time [s] the largest network must stay within."""
TARGET_MB = 600
"""Peak memory increase [MB] of one build that no network may exceed."""
PEAK_METHOD = "ru_maxrss"

NETWORKS: dict[str, tuple[str, tuple[str, ...]]] = {
    "carla-town03": ("carla-town03/Town03.net.xml", ()),
    "bologna-acosta": (
        "bologna/acosta/acosta_buslanes.net.xml",
        ("bologna/acosta/acosta_bus_stops.add.xml",),
    ),
    "bologna-pasubio": (
        "bologna/pasubio/pasubio_buslanes.net.xml",
        ("bologna/pasubio/pasubio_bus_stops.add.xml",),
    ),
    "bologna-acosta-peds": ("bologna/acosta_persontrips/acosta_peds.net.xml", ()),
    "doerpfeldstr": ("Doerpfeldstr/net.net.xml.gz", ("Doerpfeldstr/stops.add.xml",)),
    "tavf-hamburg": ("TAVF-Hamburg/network.net.xml.gz", ("TAVF-Hamburg/busStops.add.xml",)),
}
"""Name → (net file, additional files), relative to the networks folder."""


def _maxrss_mb() -> float:
    """Peak resident set size of this process so far [MB] (Linux reports KiB)."""
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return kib * (1 if sys.platform != "darwin" else 1 / 1024) / 1024


def measure(name: str, networks: Path, repeat: int, with_additional: bool = True) -> dict:
    """Measure one network in this process, which must be a fresh one: the JSON record.

    The first build gives ``peak_mb`` (``ru_maxrss`` is a high-water mark, so only the first
    build in a process shows its peak) and ``first_build_s``; ``repeat`` more give ``build_s``.
    """
    if str(PROJECT_ROOT) not in sys.path:
        sys.path.insert(0, str(PROJECT_ROOT))
    from dcpp_sumo.errors import NetworkFileError
    from dcpp_sumo.network.segments import load_segment_map
    from dcpp_sumo.network.sumo_reader import read_net

    net_rel, add_rel = NETWORKS[name]
    net = networks / net_rel
    additional = [networks / a for a in add_rel] if with_additional else []
    record: dict = {"bench": "segment_map", "network": name}

    before = _maxrss_mb()
    start = time.perf_counter()
    try:
        segment_map = load_segment_map(net, additional)
    except NetworkFileError as exc:
        if not additional:
            raise
        record.update(error=str(exc), additional_failed=True)
        return record
    first_s = time.perf_counter() - start
    peak_mb = _maxrss_mb() - before
    del segment_map

    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        segment_map = load_segment_map(net, additional)
        times.append(time.perf_counter() - start)
    lanes = len(read_net(net).lanes)
    build_s = statistics.median(times)
    record.update(
        lanes=lanes,
        segments=len(segment_map),
        build_s=round(build_s, 4),
        ms_per_1000_lanes=round(build_s * 1e6 / lanes, 2),
        peak_mb=round(peak_mb, 1),
        peak_method=PEAK_METHOD,
        first_build_s=round(first_s, 4),
        repeat=repeat,
        additional=[a.relative_to(networks).as_posix() for a in additional],
    )
    return record


def _worker(name: str, networks: Path, repeat: int, with_additional: bool) -> dict:
    """``measure`` in a fresh interpreter; its last stdout line parsed."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", name,
           "--networks", str(networks), "--repeat", str(repeat)]  # fmt: skip
    if not with_additional:
        cmd.append("--no-additional")
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    sys.stderr.write(proc.stderr)
    if proc.returncode != 0 or not proc.stdout.strip():
        tail = proc.stderr.strip().splitlines()[-1:] or ["no output"]
        return {
            "bench": "segment_map",
            "network": name,
            "error": f"exit {proc.returncode}: {tail[0]}",
        }
    return json.loads(proc.stdout.strip().splitlines()[-1])


def run_network(name: str, networks: Path, repeat: int) -> dict:
    """One network's record. When its additional files don't load, the error is kept in the
    record (``error``) and the net is measured without them (``additional`` is then [])."""
    record = _worker(name, networks, repeat, with_additional=True)
    if record.pop("additional_failed", False):
        print(
            f"bench_network: {name}: {record['error']}; measuring without additional files",
            file=sys.stderr,
        )
        record = {
            **_worker(name, networks, repeat, with_additional=False),
            "error": record["error"],
        }
    return record


def summary(records: list[dict]) -> dict:
    """The ``segment_map_summary`` line."""
    measured = [r for r in records if "build_s" in r]
    largest = max(measured, key=lambda r: r["lanes"]) if measured else None
    rates = [r["ms_per_1000_lanes"] for r in measured if r["ms_per_1000_lanes"] > 0]
    errors = [r["network"] for r in records if "error" in r]
    within = all(r["build_s"] <= TARGET_S and r["peak_mb"] <= TARGET_MB for r in measured)
    return {
        "bench": "segment_map_summary",
        "largest": largest["network"] if largest else None,
        "largest_lanes": largest["lanes"] if largest else None,
        "largest_build_s": largest["build_s"] if largest else None,
        "largest_peak_mb": largest["peak_mb"] if largest else None,
        "target_s": TARGET_S,
        "target_mb": TARGET_MB,
        "ok": bool(measured) and within and not errors,
        "linearity": round(max(rates) / min(rates), 2) if rates else None,
        "networks": len(measured),
        "errors": errors,
    }


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        description="Time and memory of load_segment_map on the real SUMO networks; one JSON "
        "object per line on stdout (fields: benchmarks/README.md).",
    )
    parser.add_argument(
        "--networks",
        type=Path,
        default=DEFAULT_NETWORKS,
        metavar="DIR",
        help=f"folder of the real networks (default {DEFAULT_NETWORKS})",
    )
    parser.add_argument(
        "--repeat",
        type=int,
        default=5,
        metavar="R",
        help="timed builds per network; build_s is their median (default 5)",
    )
    parser.add_argument(
        "--only",
        nargs="+",
        choices=sorted(NETWORKS),
        metavar="NAME",
        help=f"measure only these networks ({', '.join(NETWORKS)})",
    )
    parser.add_argument("--worker", choices=sorted(NETWORKS), help=argparse.SUPPRESS)
    parser.add_argument("--no-additional", action="store_true", help=argparse.SUPPRESS)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.repeat < 1:
        print(f"bench_network: --repeat must be >= 1, got {args.repeat}", file=sys.stderr)
        return 2
    networks = args.networks.resolve()
    if args.worker:
        print(json.dumps(measure(args.worker, networks, args.repeat, not args.no_additional)))
        return 0
    names = [n for n in NETWORKS if not args.only or n in args.only]
    present = [n for n in names if (networks / NETWORKS[n][0]).exists()]
    for name in sorted(set(names) - set(present)):
        print(
            f"bench_network: {name}: {networks / NETWORKS[name][0]} not found, skipped",
            file=sys.stderr,
        )
    if not present:
        print(
            f"bench_network: no networks found in {networks} (use --networks DIR)", file=sys.stderr
        )
        return 2
    records = []
    for name in present:
        print(f"bench_network: {name} ...", file=sys.stderr)
        record = run_network(name, networks, args.repeat)
        records.append(record)
        print(json.dumps(record), flush=True)
    print(json.dumps(summary(records)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
