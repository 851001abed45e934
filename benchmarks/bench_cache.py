"""Benchmark: what the disk caches save, verification included (dcpp_sumo.cache).

Prints one JSON object per line on stdout and nothing else: per real network, the time to
read its net record and build its segment map without a cache, and to read both from a
fresh cache folder (after one build that fills it; the median of ``--repeat`` reads, each
checking the folder, re-deriving the key from the inputs and verifying the entry's seal).

    python benchmarks/bench_cache.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

PROJECT_ROOT = Path(__file__).resolve().parents[1]
NETWORKS = {
    "Doerpfeldstr": "Doerpfeldstr/net.net.xml.gz",
    "TAVF-Hamburg": "TAVF-Hamburg/network.net.xml.gz",
}


def _median_s(work, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return round(statistics.median(times), 4)


def measure(name: str, net: Path, repeat: int) -> dict:
    from dcpp_sumo.network.segments import load_segment_map
    from dcpp_sumo.network.sumo_reader import read_net

    with tempfile.TemporaryDirectory() as folder:
        cache = Path(folder) / "cache"
        record = {
            "bench": "disk_cache",
            "network": name,
            "net_record_read_s": _median_s(lambda: read_net(net), repeat),
            "segment_map_build_s": _median_s(lambda: load_segment_map(net), repeat),
        }
        read_net(net, cache=cache)
        load_segment_map(net, cache=cache)
        record["net_record_cached_s"] = _median_s(lambda: read_net(net, cache=cache), repeat)
        record["segment_map_cached_s"] = _median_s(
            lambda: load_segment_map(net, cache=cache), repeat
        )
        sizes = {p.suffix: p.stat().st_size for p in cache.iterdir() if not p.name.startswith(".")}
        record["entry_bytes"] = {"net_record": sizes[".net"], "segment_map": sizes[".segments"]}
        record["repeat"] = repeat
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument(
        "--networks", type=Path, default=PROJECT_ROOT.parent / "shared" / "networks"
    )
    args = parser.parse_args()
    sys.path.insert(0, str(PROJECT_ROOT))
    for name, relative in NETWORKS.items():
        net = args.networks / relative
        if net.is_file():
            print(json.dumps(measure(name, net, args.repeat)), flush=True)


if __name__ == "__main__":
    main()
