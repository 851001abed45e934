"""Background demand of a run: SUMO's randomTrips, seeded, routed by duarouter."""

from __future__ import annotations

import hashlib
import os
import shutil
import sys
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import asdict
from pathlib import Path

from dcpp_sumo.fileio import atomic_path
from dcpp_sumo.network.netconvert import run_tool, sumo_binary, sumo_tool
from dcpp_sumo.network.prepare import net_digest
from dcpp_sumo.study.scenario import RandomTrips

TRIP_PREFIX = "bg"
"""Id prefix of the generated vehicles (``bg0``, ``bg1``, ...)."""


def random_trips(net: Path, spec: RandomTrips, seed: int, out: Path, vclass: str,
                 cache: Path | None = None) -> Path:  # fmt: skip
    """Write ``out`` (a SUMO route file) with random trips on ``net`` routed for ``vclass``.

    The same net, spec and seed always give the same file (randomTrips is seeded; ``--validate``
    drops trips without a route, so every vehicle can depart). With ``cache`` (a folder), a file
    made before for the same net content, spec, seed and class is copied instead: the paired
    runs of a case share their demand.
    """
    trips = out.with_name(out.name.replace(".rou.xml", "") + ".trips.xml")
    key = None
    if cache is not None:
        key = hashlib.sha256(
            f"{net_digest(net)} {asdict(spec)} {seed} {vclass}".encode()
        ).hexdigest()[:20]
        hit_routes, hit_trips = cache / f"{key}.rou.xml", cache / f"{key}.trips.xml"
        if hit_routes.is_file() and hit_trips.is_file():
            shutil.copyfile(hit_routes, out)
            shutil.copyfile(hit_trips, trips)
            return out
    args = [
        sys.executable, str(sumo_tool("randomTrips.py")),
        "-n", str(net), "-o", str(trips), "-r", str(out),
        "--seed", str(seed), "--period", f"{spec.period:g}",
        "-b", f"{spec.begin:g}", "-e", f"{spec.end:g}",
        "--fringe-factor", str(spec.fringe_factor),
        "--min-distance", f"{spec.min_distance:g}",
        "--prefix", TRIP_PREFIX, "--vclass", vclass, "--validate",
    ]  # fmt: skip
    env = dict(os.environ, SUMO_HOME=str(sumo_binary("duarouter").parents[1]))
    run_tool(args, "randomTrips", env=env)
    if cache is not None and key is not None:
        cache.mkdir(parents=True, exist_ok=True)
        for src, name in ((trips, f"{key}.trips.xml"), (out, f"{key}.rou.xml")):
            with atomic_path(cache / name) as tmp:  # the routes last: a hit needs both
                shutil.copyfile(src, tmp)
    return out


def vehicles_using(route_files: Iterable[Path], edges: set[str]) -> list[str]:
    """Ids of the vehicles in ``route_files`` whose route uses one of ``edges``.

    Reads ``<vehicle>`` elements with an inline ``<route>`` or a ``route`` reference (flows and
    trips are not expanded: their vehicles are not listed).
    """
    found: list[str] = []
    for path in route_files:
        named: dict[str, set[str]] = {}
        for _, element in ET.iterparse(path):
            if element.tag == "route" and element.get("id"):
                named[element.get("id")] = set(element.get("edges", "").split())
            elif element.tag == "vehicle":
                inline = element.find("route")
                used = (
                    set(inline.get("edges", "").split())
                    if inline is not None
                    else named.get(element.get("route", ""), set())
                )
                if used & edges:
                    found.append(element.get("id"))
                element.clear()
    return found
