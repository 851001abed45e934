"""The value rules of a scenario (on top of :mod:`dcpp_sumo.validate`) and its checks against the
net: seeds, vehicle ids, input files, strategy names, edges, the edge graph of a vehicle class,
and the nets read while validating (kept in memory while their files are unchanged)."""

from __future__ import annotations

import difflib
import re
from collections import defaultdict, deque
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from dcpp_sumo import resources, validate
from dcpp_sumo.network.sumo_reader import NetRecord, read_additional, read_net
from dcpp_sumo.study import strategies as registry

MAX_SEED = 2**31 - 1
"""SUMO's ``--seed`` is a signed 32-bit integer."""
UNSAFE_ID = re.compile(r"[<>&\"'\s\x00-\x1f\x7f]")
"""Characters a vehicle id may not hold: XML markup, quotes, whitespace and control
characters (SUMO's ids and the route files the run writes)."""


def check_seed(value: Any, source: str, key: str) -> int:
    return validate.integer(value, source, key, maximum=MAX_SEED)  # SUMO's seed


def vehicle_id(value: Any, source: str, key: str) -> str:
    name = validate.string(value, source, key)
    bad = UNSAFE_ID.search(name)
    if bad:
        reason = f"{name!r} holds {bad.group()!r} (no <, >, &, quotes, spaces or control "
        raise validate.fail(source, key, reason + "characters in a SUMO id)")
    return name


def input_file(value: Any, base: Path, source: str, key: str) -> Path:
    path = (base / Path(validate.string(value, source, key)).expanduser()).resolve()
    if not path.is_file():
        reason = (
            "is a folder, not a file"
            if path.is_dir()
            else "not a regular file"
            if path.exists()
            else "file not found"
        )
        raise validate.fail(source, key, f"{reason}: {path}")
    return path


def sumo_file(value: Any, base: Path, source: str, key: str) -> Path:
    """:func:`input_file` of a file that SUMO gets in a comma-separated list (no comma in it)."""
    path = input_file(value, base, source, key)
    if "," in str(path):
        raise validate.fail(
            source, key, f"SUMO cannot load a file whose path holds a comma: {path}"
        )
    return path


def sumo_files(value: Any, base: Path, source: str, key: str) -> tuple[Path, ...]:
    items = validate.array(value, source, key)
    return tuple(sumo_file(v, base, source, f"{key}[{i}]") for i, v in enumerate(items))


def strategy_names(value: Any, source: str, key: str) -> tuple[str, ...]:
    names = validate.names(value, source, key, registry.names(), "strategy")
    if not names:
        raise validate.fail(
            source, key, f"empty (give one or more of: {', '.join(registry.names())})"
        )
    return names


def not_in_net(kind: str, name: str, candidates: Sequence[str], net: NetRecord) -> str:
    close = difflib.get_close_matches(name, candidates, n=3)
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    return f"{kind} {name!r} is not in {net.path}{hint}"


def normal_edge(value: Any, net: NetRecord, vclass: str, source: str, key: str) -> str:
    edge_id = validate.string(value, source, key)
    edge = net.edges.get(edge_id)
    if edge is None:
        normal = [e.id for e in net.edges.values() if e.function == "normal"]
        raise validate.fail(source, key, not_in_net("edge", edge_id, normal, net))
    if edge.function != "normal":
        raise validate.fail(source, key, f"edge {edge_id} is {edge.function}, not a normal edge")
    if not any(vclass in net.lanes[lane].allowed for lane in edge.lanes):
        raise validate.fail(
            source, key, f"edge {edge_id} has no lane that vehicle class {vclass} may use"
        )
    return edge_id


def edge_graph(net: NetRecord, vclass: str) -> dict[str, frozenset[str]]:
    """Edge → the edges a vehicle of ``vclass`` can drive on to, from the net's connections.

    A connection counts when both its lanes are on normal edges and allow ``vclass``.
    """
    normal = {e.id for e in net.edges.values() if e.function == "normal"}
    graph: dict[str, set[str]] = defaultdict(set)
    for c in net.connections:
        a, b = net.lanes.get(c.from_lane), net.lanes.get(c.to_lane)
        if a is None or b is None or a.edge not in normal or b.edge not in normal:
            continue
        if vclass in a.allowed and vclass in b.allowed:
            graph[a.edge].add(b.edge)
    return {edge: frozenset(nexts) for edge, nexts in graph.items()}


def reachable(graph: Mapping[str, frozenset[str]], start: str) -> set[str]:
    """Edges reachable from ``start`` (``start`` included), breadth first."""
    seen, queue = {start}, deque([start])
    while queue:
        for nxt in graph.get(queue.popleft(), ()):
            if nxt not in seen:
                seen.add(nxt)
                queue.append(nxt)
    return seen


_NET_CACHE: dict[tuple, NetRecord] = {}
_ADDITIONAL_CHECKED: set[tuple] = set()
NET_CACHE_SIZE = 4
"""Nets kept in memory while validating: a sweep parses its base scenario many times."""


def _stamp(path: Path) -> tuple:
    st = path.stat()
    return (str(path), st.st_mtime_ns, st.st_size)


def cached_net(path: Path) -> NetRecord:
    """read_net, reusing the record while the file is unchanged (same mtime and size), and
    through the disk cache of records (``resources.net_cache``: by content) the first time."""
    key = _stamp(path)
    if key not in _NET_CACHE:
        if len(_NET_CACHE) >= NET_CACHE_SIZE:
            _NET_CACHE.pop(next(iter(_NET_CACHE)))
        _NET_CACHE[key] = read_net(path, cache=resources.net_cache())
    return _NET_CACHE[key]


def check_additional(path: Path, net_path: Path) -> None:
    """The lanes of the stops and parking areas of additional file ``path`` exist in the net
    (checked once while both files are unchanged)."""
    key = (_stamp(path), _stamp(net_path))
    if key not in _ADDITIONAL_CHECKED:
        read_additional([path], cached_net(net_path))
        _ADDITIONAL_CHECKED.add(key)
