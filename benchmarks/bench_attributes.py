"""Lane attributes on every shared network and on the synthetic permission patterns.

Prints JSON lines (nothing else on stdout):

- ``{"bench": "attributes", "network": ...}``: per shared network, lanes per attribute (all
  lanes, and normal lanes only), lanes with no attribute, the lanes whose attributes differ
  from the independent reference (``tests/attribute_nets.reference_attributes``, the rules
  written again on sumolib's permissions), and the permission patterns of the lanes closed to
  passenger cars with the attributes they got;
- ``{"bench": "attribute_patterns", "net": "plain" | "osm", ...}``: the hand-made plain-XML
  net and the OSM import built with netconvert: each normal lane's permissions and
  attributes, and whether they are the expected ones;
- ``{"bench": "attributes_summary", ...}``: whether every network and pattern matched.

    python benchmarks/bench_attributes.py [--networks DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dcpp_sumo.network.segments import load_segment_map  # noqa: E402
from tests import attribute_nets as nets  # noqa: E402

NETWORKS = {
    "carla-town03": "carla-town03/Town03.net.xml",
    "bologna-acosta": "bologna/acosta/acosta_buslanes.net.xml",
    "bologna-pasubio": "bologna/pasubio/pasubio_buslanes.net.xml",
    "bologna-acosta-peds": "bologna/acosta_persontrips/acosta_peds.net.xml",
    "doerpfeldstr": "Doerpfeldstr/net.net.xml.gz",
    "tavf-hamburg": "TAVF-Hamburg/network.net.xml.gz",
}


def _classes(allowed) -> str:
    return " ".join(sorted(allowed)) if len(allowed) < 12 else f"<{len(allowed)} classes>"


def network_line(name: str, path: Path) -> dict:
    segment_map = load_segment_map(path)
    reference = nets.reference_net(path)
    lanes = [s for s in segment_map if s.kind == "lane"]
    normal = [s for s in lanes if not s.edge.startswith(":")]
    wrong = [s.id for s in lanes if set(s.attributes) != reference[s.id]]
    patterns: Counter = Counter()
    for s in normal:
        if "passenger" not in s.allowed:
            attrs = "+".join(sorted(s.attributes)) or "none"
            patterns[f"{_classes(s.allowed) or '(none)'} -> {attrs}"] += 1
    return {
        "bench": "attributes",
        "network": name,
        "lanes": len(lanes),
        "by_attribute": dict(sorted(nets.count(s.attributes for s in lanes).items())),
        "normal_lanes": len(normal),
        "normal_by_attribute": dict(sorted(nets.count(s.attributes for s in normal).items())),
        "reference_mismatches": len(wrong),
        "first_mismatches": wrong[:3],
        "closed_to_cars": dict(patterns.most_common()),
    }


def pattern_line(name: str, path: Path, expected: dict[str, set[str]]) -> dict:
    segment_map = load_segment_map(path)
    lanes = {s.id: s for s in segment_map if s.kind == "lane" and not s.edge.startswith(":")}
    rows = [
        {"lane": sid, "allow": _classes(s.allowed), "attributes": sorted(s.attributes)}
        for sid, s in sorted(lanes.items())
    ]
    wrong = [sid for sid, want in expected.items() if set(lanes[sid].attributes) != want]
    reference = nets.reference_net(path)
    wrong += [
        s.id for s in segment_map if s.kind == "lane" and set(s.attributes) != reference[s.id]
    ]
    return {"bench": "attribute_patterns", "net": name, "lanes": rows, "mismatches": wrong}


def _osm_expected() -> dict[str, set[str]]:
    return {
        f"{edge}_{i}": attrs
        for edge, row in nets.OSM_EXPECTED.items()
        for i, attrs in enumerate(row)
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--networks", type=Path, default=ROOT.parent / "shared" / "networks")
    args = parser.parse_args(argv)
    ok, measured = True, []
    for name, relative in NETWORKS.items():
        path = args.networks / relative
        if not path.exists():
            print(f"{name}: {path} not found, skipped", file=sys.stderr)
            continue
        line = network_line(name, path)
        ok &= line["reference_mismatches"] == 0
        measured.append(name)
        print(json.dumps(line), flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name, build, expected in (
            ("plain", nets.build_plain_net, nets.PLAIN_EXPECTED),
            ("osm", nets.build_osm_net, _osm_expected()),
        ):
            line = pattern_line(name, build(Path(tmp) / name), expected)
            ok &= not line["mismatches"]
            print(json.dumps(line), flush=True)
    print(json.dumps({"bench": "attributes_summary", "networks": measured, "ok": ok}))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
