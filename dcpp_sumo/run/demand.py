"""Background demand of a run: SUMO's randomTrips, seeded, routed by duarouter."""

from __future__ import annotations

import logging
import os
import shutil
import sys
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import asdict
from pathlib import Path

from dcpp_sumo import cache as cache_mod
from dcpp_sumo.errors import InputError, NetworkFileError
from dcpp_sumo.fileio import atomic_path
from dcpp_sumo.network.netconvert import run_tool, sumo_binary, sumo_tool, tool_version
from dcpp_sumo.network.sumo_reader import MAX_XML_BYTES
from dcpp_sumo.study.scenario_values import RandomTrips

log = logging.getLogger(__name__)

TRIP_PREFIX = "bg"
"""Id prefix of the generated vehicles (``bg0``, ``bg1``, ...)."""


MAX_CACHED_BYTES = MAX_XML_BYTES
"""A generated route or trip file larger than this [bytes] is not cached (nor read from it)."""
CACHE_FORMAT = 1
"""Version of how demand files are made and named (part of the key)."""


def cache_key(net: Path, spec: RandomTrips, seed: int, vclass: str) -> str:
    """The key generated demand is cached under: the net's content, the options, the seed,
    the class, SUMO's randomTrips and duarouter (path, size, time) and this module's code."""
    code = cache_mod.code_digest(
        (sys.modules[__name__],), tool_version("randomTrips.py", "duarouter")
    )
    params = f"{CACHE_FORMAT} {asdict(spec)} {seed} {vclass}"
    try:
        return cache_mod.content_key((net,), code, params, MAX_XML_BYTES)
    except InputError as exc:
        raise NetworkFileError(str(exc)) from exc


def random_trips(net: Path, spec: RandomTrips, seed: int, out: Path, vclass: str,
                 cache: Path | None = None) -> Path:  # fmt: skip
    """Write ``out`` (a SUMO route file) and the trips beside it (``.trips.xml``): random trips
    on ``net`` routed for ``vclass``.

    The same net, spec and seed always give the same file (randomTrips is seeded; ``--validate``
    drops trips without a route, so every vehicle can depart). randomTrips runs in a build
    folder with relative file names, so the files name no run folder. With ``cache`` (a folder), the
    files made before for the same key (:func:`cache_key`) are copied from there instead, and
    new ones are kept there: the paired runs of a case share their demand.
    """
    trips = out.with_name(out.name.replace(".rou.xml", "") + ".trips.xml")
    store = None if cache is None else cache_mod.Cache(cache, "demand", MAX_CACHED_BYTES, log)
    if store is not None:
        key = cache_key(net, spec, seed, vclass)
        names = (
            cache_mod.entry_name("demand", key, ".rou.xml"),
            cache_mod.entry_name("demand", key, ".trips.xml"),
        )
        if store.copy(names[0], key, out) and store.copy(names[1], key, trips):
            return out
    out.parent.mkdir(parents=True, exist_ok=True)
    with (
        store.build_dir(out.parent)
        if store is not None
        else tempfile.TemporaryDirectory(prefix=".build-", dir=out.parent)
    ) as work:
        work = Path(work)
        _generate(net, spec, seed, vclass, work)
        for name, target in (("demand.rou.xml", out), ("demand.trips.xml", trips)):
            with atomic_path(target) as tmp:
                shutil.copyfile(work / name, tmp)
        if store is not None:  # the routes last: a hit needs both
            store.put_file(names[1], key, work / "demand.trips.xml")
            store.put_file(names[0], key, work / "demand.rou.xml")
    return out


def _generate(net: Path, spec: RandomTrips, seed: int, vclass: str, work: Path) -> None:
    """Run randomTrips (and duarouter) in ``work``: ``demand.trips.xml``, ``demand.rou.xml``."""
    source = work / ("net.net.xml.gz" if net.name.endswith(".gz") else "net.net.xml")
    source.symlink_to(Path(net).resolve())
    args = [
        sys.executable, str(sumo_tool("randomTrips.py")),
        "-n", source.name, "-o", "demand.trips.xml", "-r", "demand.rou.xml",
        "--seed", str(seed), "--period", f"{spec.period:g}",
        "-b", f"{spec.begin:g}", "-e", f"{spec.end:g}",
        "--fringe-factor", str(spec.fringe_factor),
        "--min-distance", f"{spec.min_distance:g}",
        "--prefix", TRIP_PREFIX, "--vclass", vclass, "--validate",
    ]  # fmt: skip
    env = dict(os.environ, SUMO_HOME=str(sumo_binary("duarouter").parents[1]))
    run_tool(args, "randomTrips", cwd=work, env=env)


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
