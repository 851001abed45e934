"""Build the bundled SUMO networks from their plain-XML sources with netconvert.

    python networks/build.py               # rebuild every networks/<name>/net.net.xml
    python networks/build.py urban_street  # rebuild only the named networks
    python networks/build.py --check       # exit 1 if a committed net is stale

Each network lives in ``networks/<name>/`` with its sources (``<name>.nod.xml``, ``<name>.edg.xml``,
optionally ``.typ.xml`` / ``.con.xml``) and its additional file (``<name>.add.xml``, not an input
of netconvert). netconvert runs with the network folder as working directory and relative file
names, so the configuration it echoes in the header of the net is the same on every machine; the
only time-dependent part, the date in ``<!-- generated on DATE by ... -->``, is removed after the
run. ``--check`` compares with that whole header comment stripped.
"""

from __future__ import annotations

import argparse
import re
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

try:
    from dcpp_sumo.network.netconvert import run_netconvert
except ImportError:  # running from a source tree without an installed package
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from dcpp_sumo.network.netconvert import run_netconvert

NETWORKS_DIR = Path(__file__).resolve().parent
NET_FILE = "net.net.xml"

# Options shared by all bundled networks. Sidewalks are explicit lanes (allow="pedestrian"), so
# netconvert must not guess any; walking areas connect them at junctions. Node coordinates are
# kept as written (no shift to a (0, 0) origin).
_COMMON: dict[str, str] = {
    "--sidewalks.guess": "false",
    "--walkingareas": "true",
    "--opposites.guess": "true",
    "--no-turnarounds": "true",
    "--junctions.corner-detail": "5",
    "--default.lanewidth": "3.2",
    "--offset.disable-normalization": "true",
}

# netconvert options per network; file names are relative to networks/<name>/.
NETWORK_OPTIONS: dict[str, dict[str, str]] = {
    "urban_street": {
        "--node-files": "urban_street.nod.xml",
        "--edge-files": "urban_street.edg.xml",
        "--type-files": "urban_street.typ.xml",
        "--connection-files": "urban_street.con.xml",
        **_COMMON,
    },
    "two_way_single": {
        "--node-files": "two_way_single.nod.xml",
        "--edge-files": "two_way_single.edg.xml",
        "--type-files": "two_way_single.typ.xml",
        **_COMMON,
    },
    "grid_town": {
        "--node-files": "grid_town.nod.xml",
        "--edge-files": "grid_town.edg.xml",
        "--type-files": "grid_town.typ.xml",
        "--connection-files": "grid_town.con.xml",
        "--tls.default-type": "static",
        # Left turners that yield to oncoming traffic wait at an internal junction inside the
        # intersection. netconvert places it for a 1.8 m wide car; the junctions are small, so a
        # car waiting there (or still there when its phase ends) sticks into the path of the
        # crossing left turn and SUMO reports junction collisions. Waiting positions computed for
        # a 2.6 m width stop it short of those paths. Internal lane ids stay the same.
        "--internal-junctions.vehicle-width": "2.6",
        **_COMMON,
    },
}

_INTERNAL_EDGE = re.compile(r'<edge id=":[^"]*" function="internal">.*?</edge>', re.DOTALL)
_NEIGH = re.compile(r"\s*<neigh [^>]*/>")
_EMPTY_LANE = re.compile(r"(<lane [^>]*?)>\s*</lane>")


def drop_internal_opposites(text: str) -> str:
    """``text`` of a net without the ``<neigh>`` (opposite lane) of junction-internal lanes.

    netconvert pairs the straight internal lanes of a junction as opposites when the edges on
    both sides have opposites. SUMO's drivers then plan overtaking through the oncoming lane
    across junctions and change back inside them, next to turning cars that SUMO does not check
    there: collisions. Without these pairs an overtaking manoeuvre must end before the junction.
    The edges' own ``<neigh>`` stay.
    """

    def strip(match: re.Match[str]) -> str:
        return _EMPTY_LANE.sub(r"\1/>", _NEIGH.sub("", match.group(0)))

    return _INTERNAL_EDGE.sub(strip, text)


# Steps applied to a built net (the text of net.net.xml) after netconvert, per network.
POSTPROCESS: dict[str, Callable[[str], str]] = {"grid_town": drop_internal_opposites}

_INPUT_OPTIONS = ("--node-files", "--edge-files", "--type-files", "--connection-files")
_GENERATED_ON = re.compile(r"<!-- generated on \S+ by ")
_HEADER_COMMENT = re.compile(r"<!-- generated (?:on \S+ )?by .*?-->\s*", re.DOTALL)


def network_names() -> list[str]:
    """Names of the bundled networks."""
    return list(NETWORK_OPTIONS)


def source_files(name: str) -> list[Path]:
    """The netconvert input files of network ``name``."""
    opts = NETWORK_OPTIONS[name]
    return [NETWORKS_DIR / name / opts[o] for o in _INPUT_OPTIONS if o in opts]


def netconvert_args(name: str) -> list[str]:
    """netconvert arguments for network ``name`` (run in the folder holding the sources)."""
    args: list[str] = []
    for option, value in NETWORK_OPTIONS[name].items():
        args += [option, value]
    return [*args, "--output-file", NET_FILE]


def strip_header(text: str) -> str:
    """``text`` of a net file without the ``<!-- generated ... -->`` header comment."""
    return _HEADER_COMMENT.sub("", text, count=1)


def build_network(name: str, out_dir: Path) -> Path:
    """Build network ``name`` into ``out_dir/net.net.xml``; return that path.

    If ``out_dir`` is not the network's own folder, the sources are copied there first so that
    netconvert sees the same relative file names either way.
    """
    if name not in NETWORK_OPTIONS:
        raise KeyError(f"unknown network {name!r} (known: {', '.join(network_names())})")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    src_dir = NETWORKS_DIR / name
    if out_dir.resolve() != src_dir.resolve():
        for src in source_files(name):
            shutil.copyfile(src, out_dir / src.name)
    warnings = run_netconvert(netconvert_args(name), cwd=out_dir)
    for line in warnings.splitlines():
        if line.strip():
            print(f"{name}: {line}", file=sys.stderr)
    out = out_dir / NET_FILE
    text = _GENERATED_ON.sub("<!-- generated by ", out.read_text(encoding="utf-8"), count=1)
    if name in POSTPROCESS:
        text = POSTPROCESS[name](text)
    out.write_text(text, encoding="utf-8")
    return out


def check_networks(names: list[str] | None = None) -> list[str]:
    """Rebuild into a temp dir; return the names whose committed net differs (or is missing)."""
    stale: list[str] = []
    with tempfile.TemporaryDirectory(prefix="dcpp_networks_") as tmp:
        for name in names or network_names():
            built = build_network(name, Path(tmp) / name)
            committed = NETWORKS_DIR / name / NET_FILE
            if not committed.is_file() or strip_header(
                committed.read_text(encoding="utf-8")
            ) != strip_header(built.read_text(encoding="utf-8")):
                stale.append(name)
    return stale


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", help="networks to build (default: all)")
    parser.add_argument(
        "--check", action="store_true", help="only check that the committed nets are up to date"
    )
    ns = parser.parse_args(argv)
    unknown = [n for n in ns.names if n not in NETWORK_OPTIONS]
    if unknown:
        parser.error(f"unknown network(s): {', '.join(unknown)}")
    names = ns.names or network_names()
    if ns.check:
        stale = check_networks(names)
        for name in stale:
            print(f"stale: networks/{name}/{NET_FILE} (rebuild with: python networks/build.py)")
        return 1 if stale else 0
    for name in names:
        path = build_network(name, NETWORKS_DIR / name)
        print(f"built {path.relative_to(NETWORKS_DIR.parent)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
