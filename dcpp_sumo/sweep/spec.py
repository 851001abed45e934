"""Sweep files and their expansion into run specifications with stable ids.

A sweep (TOML, ``docs/sweep.md``) names a base scenario, the strategies, a grid of scenario
keys, optionally a seeded random sample of the grid, and an obstacle placement across the
network. :func:`load_sweep` validates it once (every axis value, every placement and the first
combination are parsed as scenarios before anything runs); :func:`expand` turns it into
:class:`RunSpec`\\ s. A run's id is a hash of what the run depends on, so the same sweep file
always means the same runs, and runs that an axis cannot change (``baseline``, ``human``,
``wait`` do not depend on the ODD profile, the operator or the assistance settings) share one
id and are simulated once.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dcpp_sumo.errors import InputError, located
from dcpp_sumo.network.sumo_reader import read_net
from dcpp_sumo.study.placement import WHERE, Placement, sample_placements
from dcpp_sumo.study.scenario import Scenario, load_scenario, parse_scenario
from dcpp_sumo.study.strategies import STRATEGIES
from dcpp_sumo.validate import check_keys as _check_keys
from dcpp_sumo.validate import read_toml as _read_toml

_TOP_KEYS = {"name", "description", "scenario", "strategies", "set", "grid", "sample",
             "placement", "replicates"}  # fmt: skip
_SAMPLE_KEYS = {"count", "seed"}
_PLACEMENT_KEYS = {"mode", "count", "seed", "where"}
PLACEMENT_KEY = "placement.lane"
"""The column of a placed obstacle's lane in run listings and ``runs.parquet``."""
PATH_KEYS = frozenset({"odd.profile", "network.net", "network.additional", "demand.route_files",
                       "operator.response_time.file"})  # fmt: skip
"""Axis keys whose values are paths (relative to the sweep file)."""
VALIDATE_ALL_BELOW = 200
"""Sweeps with fewer combinations have every combination parsed before anything runs."""
REPLICATE_KEY = "replicate"
"""The column of a run's replicate number (0 .. replicates - 1) in listings and runs.parquet."""
MAX_REPLICATES = 1000
"""The most replicates a case may have."""
MAX_SEED = 2**31 - 1


@dataclass(frozen=True)
class Axis:
    """A scenario key (``odd.profile``, ``obstacle.duration``, ...) and its values."""

    key: str
    values: tuple[Any, ...]


@dataclass(frozen=True)
class Sweep:
    """A validated sweep."""

    source: Path
    name: str
    description: str
    base: Scenario
    base_doc: dict[str, Any]
    strategies: tuple[str, ...]
    axes: tuple[Axis, ...]
    sample: tuple[int, int] | None  # (count, seed)
    placements: tuple[Placement, ...] | None
    vehicle_classes: Mapping[str, str]  # odd.profile value → the profile's vehicle class
    replicates: int = 1  # seeds per case: replicate 0 has the case's seed, the others new ones

    @property
    def folder(self) -> Path:
        return self.source.parent


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: its id, strategy, combination number (one per case and replicate:
    the runs of a combination are paired with its baseline), the swept values (as written in
    the sweep file) and its replicate (0: the case's own seed)."""

    id: str
    strategy: str
    combination: int
    params: tuple[tuple[str, Any], ...]
    replicate: int = 0

    def parameters(self) -> dict[str, Any]:
        return dict(self.params)


# --- documents -------------------------------------------------------------------------------


def _set(doc: dict[str, Any], key: str, value: Any) -> None:
    """Set a dotted ``key`` in a scenario document; ``obstacle.X`` sets X of every obstacle."""
    parts = key.split(".")
    if parts[0] == "obstacle":
        for obstacle in doc.get("obstacle", []):
            obstacle[parts[1]] = value
        return
    table = doc
    for part in parts[:-1]:
        table = table.setdefault(part, {})
    table[parts[-1]] = value


def _absolute(key: str, value: Any, folder: Path) -> Any:
    if key not in PATH_KEYS:
        return value
    if isinstance(value, list):  # values that are no strings are left for the scenario's checks
        return [str((folder / v).resolve()) if isinstance(v, str) else v for v in value]
    return str((folder / value).resolve()) if isinstance(value, str) else value


def _place(doc: dict[str, Any], placement: Placement) -> None:
    """The base's first obstacle moved onto the placement's lane; the ego routed through it."""
    template = dict(doc["obstacle"][0])
    template.update(lane=placement.lane, pos=placement.pos)
    doc["obstacle"] = [template]
    ego = {k: v for k, v in doc["ego"].items() if k not in ("from", "to", "route")}
    ego["route"] = list(placement.route)
    ego["depart_lane"] = "best"
    doc["ego"] = ego


def document(sweep: Sweep, params: Sequence[tuple[str, Any]]) -> dict[str, Any]:
    """The scenario document of a combination (a copy of the base with the values applied)."""
    doc = copy.deepcopy(sweep.base_doc)
    for key, value in params:
        if key == PLACEMENT_KEY:
            _place(doc, _placement(sweep, value))
        else:
            _set(doc, key, _absolute(key, value, sweep.folder))
    return doc


def _placement(sweep: Sweep, lane: str) -> Placement:
    return next(p for p in sweep.placements or () if p.lane == lane)


def replicate_seed(seed: int, replicate: int) -> int:
    """The seed of a case's replicate: the case's own for replicate 0, else the first 8 hex
    digits of sha256("<seed>/<replicate>") as a number, modulo 2^31 - 1 (unrelated to the
    seeds of the other cases and replicates, the same on every machine)."""
    if replicate == 0:
        return seed
    digest = hashlib.sha256(f"{seed}/{replicate}".encode()).hexdigest()
    return int(digest[:8], 16) % MAX_SEED


def scenario_of(sweep: Sweep, spec: RunSpec) -> dict[str, Any]:
    """The document to simulate for ``spec`` (its strategy only, its replicate's seed)."""
    doc = document(sweep, spec.params)
    doc["simulation"]["strategies"] = [spec.strategy]
    doc["simulation"]["seed"] = replicate_seed(doc["simulation"]["seed"], spec.replicate)
    return doc


# --- ids -------------------------------------------------------------------------------------


def _portable(doc: Mapping[str, Any], folder: Path) -> dict[str, Any]:
    """The base document with its paths relative to the sweep folder (ids do not depend on
    where the clone lives), without what names or lists runs rather than defines them."""
    out = copy.deepcopy(dict(doc))
    out.pop("name", None)
    out.pop("description", None)
    out["simulation"].pop("strategies", None)

    def rel(p: str) -> str:
        return os.path.relpath(p, folder)

    out["network"]["net"] = rel(out["network"]["net"])
    out["network"]["additional"] = [rel(p) for p in out["network"]["additional"]]
    out["demand"]["route_files"] = [rel(p) for p in out["demand"]["route_files"]]
    out["odd"]["profile"] = rel(out["odd"]["profile"])
    if "file" in out["operator"]["response_time"]:
        out["operator"]["response_time"]["file"] = rel(out["operator"]["response_time"]["file"])
    return out


def _digest(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


_FILE_DIGESTS: dict[tuple, str] = {}


def file_digest(path: str | Path) -> str:
    """Content digest of an input file (cached while its mtime and size stay the same)."""
    st = Path(path).stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    if key not in _FILE_DIGESTS:
        _FILE_DIGESTS[key] = hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
    return _FILE_DIGESTS[key]


def _input_files(doc: Mapping[str, Any]) -> dict[str, list[str]]:
    """Section → the content digests of the files a scenario document reads."""
    rt = doc["operator"]["response_time"]
    return {
        "network": [file_digest(doc["network"]["net"]),
                    *map(file_digest, doc["network"]["additional"])],
        "demand": list(map(file_digest, doc["demand"]["route_files"])),
        "odd": [file_digest(doc["odd"]["profile"])],
        "operator": [file_digest(rt["file"])] if "file" in rt else [],
    }  # fmt: skip


def _identity_parts(sweep: Sweep) -> dict[str, str]:
    """Strategy → the digest of the base document, and of the contents of the files it reads,
    as far as that strategy depends on them (a changed net makes new runs)."""
    base = _portable(sweep.base_doc, sweep.folder)
    contents = _input_files(sweep.base_doc)
    out = {}
    for strategy in sweep.strategies:
        part = {k: v for k, v in base.items() if k not in _independent(strategy)}
        part["vehicle_class"] = sweep.base.odd.vehicle_class
        part["contents"] = {k: v for k, v in contents.items() if k not in _independent(strategy)}
        out[strategy] = _digest(part)
    return out


def _independent(strategy: str) -> tuple[str, ...]:
    """The scenario sections runs of ``strategy`` do not depend on (the registry's)."""
    return STRATEGIES[strategy].independent_of


def _run_id(strategy: str, base: str, params: Sequence[tuple[str, Any]], sweep: Sweep) -> str:
    skip = _independent(strategy)
    own = []
    for key, value in params:
        if key.split(".")[0] in skip:
            if key == "odd.profile":  # the vehicle class stays part of the identity
                own.append(("vehicle_class", sweep.vehicle_classes[value]))
            continue
        if key in PATH_KEYS:  # the file's content, not only its name
            paths = value if isinstance(value, list) else [value]
            value = [value, [file_digest(_absolute(key, p, sweep.folder)) for p in paths]]
        own.append((key, value))
    return _digest([strategy, base, own])


# --- expansion -------------------------------------------------------------------------------


def combinations(sweep: Sweep) -> list[tuple[tuple[str, Any], ...]]:
    """Every combination of placement and axis values (or the seeded sample of them)."""
    keys = [a.key for a in sweep.axes]
    grids = [a.values for a in sweep.axes]
    if sweep.placements is not None:
        keys.insert(0, PLACEMENT_KEY)
        grids.insert(0, tuple(p.lane for p in sweep.placements))
    combos = [tuple(zip(keys, values, strict=True)) for values in itertools.product(*grids)]
    if sweep.sample is not None:
        count, seed = sweep.sample
        picks = np.random.default_rng(seed).choice(len(combos), min(count, len(combos)), False)
        combos = [combos[i] for i in sorted(picks.tolist())]
    return combos


def expand(sweep: Sweep) -> list[RunSpec]:
    """One RunSpec per combination, replicate and strategy (shared runs appear once per
    combination with the same id; :func:`unique_runs` keeps one of each). Replicate r of
    combination i is combination number ``i * replicates + r``; replicate 0's ids are those
    of the sweep without replicates."""
    bases = _identity_parts(sweep)
    out = []
    for i, params in enumerate(combinations(sweep)):
        for r in range(sweep.replicates):
            own = (*params, (REPLICATE_KEY, r)) if r else params
            for strategy in sweep.strategies:
                run_id = _run_id(strategy, bases[strategy], own, sweep)
                out.append(RunSpec(run_id, strategy, i * sweep.replicates + r, params, r))
    return out


def unique_runs(specs: Sequence[RunSpec]) -> list[RunSpec]:
    """The runs to simulate: the first spec of every id, in order."""
    seen: set[str] = set()
    out = []
    for spec in specs:
        if spec.id not in seen:
            seen.add(spec.id)
            out.append(spec)
    return out


def sweep_id(specs: Sequence[RunSpec]) -> str:
    """A digest of the set of run ids: two sweep files with the same runs share it."""
    return _digest(sorted({s.id for s in specs}))


# --- loading and validation ------------------------------------------------------------------


def _fail(source: Path, key: str | None, reason: str) -> InputError:
    return InputError(located(source, key, reason))


def _values(key: str, value: Any, source: Path) -> tuple[Any, ...]:
    if not isinstance(value, list) or not value:
        raise _fail(source, f"grid.{key}", "must be a non-empty list of values")
    if len({json.dumps(v, sort_keys=True) for v in value}) != len(value):
        raise _fail(source, f"grid.{key}", "lists a value twice")
    return tuple(value)


def _check_axis_key(key: str, base_doc: Mapping[str, Any], source: Path,
                    section: str = "grid") -> None:  # fmt: skip
    """The key's tables must exist in the (resolved) base scenario."""
    parts = key.split(".")
    where = f"{section}.{key}"
    if key == PLACEMENT_KEY or parts[0] not in base_doc or len(parts) < 2:
        raise _fail(source, where, "unknown scenario key")
    if parts[0] == "obstacle":
        if len(parts) != 2 or not base_doc["obstacle"]:
            raise _fail(source, where, "use obstacle.<key> with a base obstacle")
        return
    table: Any = base_doc
    for part in parts[:-1]:
        table = table.get(part) if isinstance(table, Mapping) else None
        if not isinstance(table, Mapping):
            raise _fail(source, where, "unknown scenario key")


def _parse_combination(sweep: Sweep, params, source: Path, what: str) -> Scenario:
    try:
        return parse_scenario(document(sweep, params), sweep.base.source)
    except InputError as exc:
        shown = ", ".join(f"{k} = {v!r}" for k, v in params)
        raise _fail(source, what, f"{shown} gives an invalid scenario: {exc}") from exc


def _placements(table: Mapping[str, Any], base: Scenario, source: Path) -> tuple[Placement, ...]:
    _check_keys(table, _PLACEMENT_KEYS, str(source), "placement")
    if table.get("mode", "sample") != "sample":
        raise _fail(source, "placement.mode", f"unknown mode {table.get('mode')!r} (valid: sample)")
    count, seed = table.get("count"), table.get("seed", 0)
    for key, value in (("count", count), ("seed", seed)):
        if not isinstance(value, int) or isinstance(value, bool) or value < (key == "count"):
            raise _fail(source, f"placement.{key}", f"must be an integer >= {int(key == 'count')}")
    where = table.get("where", "single_lane_roads")
    if not isinstance(where, str) and not (
        isinstance(where, list) and where and all(isinstance(w, str) for w in where)
    ):
        raise _fail(source, "placement.where", f"one of {', '.join(WHERE)}, or a list of lanes")
    if not base.obstacles:
        raise _fail(source, "placement", "the base scenario needs an [[obstacle]] to place")
    net = read_net(base.network.net)
    length = base.obstacles[0].length
    return tuple(
        sample_placements(net, base.odd.vehicle_class, where, count, seed, length, str(source))
    )


def _strategies(value: Any, base: Scenario, source: Path) -> tuple[str, ...]:
    if value is None:
        return base.simulation.strategies
    if not isinstance(value, list) or not value:
        raise _fail(source, "strategies", "must be a non-empty list")
    for name in value:
        if not isinstance(name, str) or name not in STRATEGIES:
            raise _fail(source, "strategies", f"unknown strategy {name!r} (valid: "
                        f"{', '.join(STRATEGIES)})")  # fmt: skip
    if len(set(value)) != len(value):
        raise _fail(source, "strategies", "lists a strategy twice")
    return tuple(value)


def _sample(value: Any, source: Path) -> tuple[int, int] | None:
    if value is None:
        return None
    if not isinstance(value, Mapping):
        raise _fail(source, "sample", "must be a table with count and seed")
    _check_keys(value, _SAMPLE_KEYS, str(source), "sample")
    count, seed = value.get("count"), value.get("seed", 0)
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise _fail(source, "sample.count", "must be an integer >= 1")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise _fail(source, "sample.seed", "must be an integer >= 0")
    return count, seed


def _replicates(value: Any, source: Path, key: str = "replicates") -> int:
    if value is None:
        return 1
    if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= MAX_REPLICATES:
        raise _fail(source, key, f"must be an integer from 1 to {MAX_REPLICATES}, got {value!r}")
    return value


def load_sweep(path: str | Path, replicates: int | None = None) -> Sweep:
    """Read and validate a sweep file; ``replicates`` (``--replicates``) replaces the file's.

    Raises
    ------
    InputError
        ``"<sweep file>: <key>: <reason>"``; an axis value or placement that makes the base
        scenario invalid is reported with the first failing combination.
    """
    source = Path(path).resolve()
    data = _read_toml(source)
    _check_keys(data, _TOP_KEYS, str(source), "")
    if "scenario" not in data or not isinstance(data["scenario"], str):
        raise _fail(source, "scenario", "required: the base scenario file (a path)")
    base = load_scenario(source.parent / data["scenario"])
    base_doc = base.resolved()
    fixed = data.get("set", {})
    if not isinstance(fixed, Mapping):
        raise _fail(source, "set", "must be a table of scenario keys → values")
    if fixed:
        for key, value in fixed.items():
            _check_axis_key(key, base_doc, source, "set")
            _set(base_doc, key, _absolute(key, value, source.parent))
        try:
            base = parse_scenario(base_doc, base.source)
        except InputError as exc:
            raise _fail(source, "set", f"gives an invalid scenario: {exc}") from exc
        base_doc = base.resolved()
    grid = data.get("grid", {})
    if not isinstance(grid, Mapping):
        raise _fail(source, "grid", "must be a table of scenario keys → lists of values")
    axes = []
    for key, value in grid.items():
        _check_axis_key(key, base_doc, source)
        axes.append(Axis(key, _values(key, value, source)))
    placement = data.get("placement")
    if placement is not None and not isinstance(placement, Mapping):
        raise _fail(source, "placement", "must be a table")
    sweep = Sweep(
        source=source,
        name=str(data.get("name", source.stem)),
        description=str(data.get("description", "")),
        base=base,
        base_doc=base_doc,
        strategies=_strategies(data.get("strategies"), base, source),
        axes=tuple(axes),
        sample=_sample(data.get("sample"), source),
        placements=_placements(placement, base, source) if placement is not None else None,
        vehicle_classes={},
        replicates=_replicates(data.get("replicates"), source),
    )
    if replicates is not None:
        sweep = with_replicates(sweep, replicates)
    return _validated(sweep, source)


def with_replicates(sweep: Sweep, replicates: Any) -> Sweep:
    """``sweep`` with ``replicates`` seeds per case (validated as ``--replicates``)."""
    count = _replicates(replicates, sweep.source, "--replicates")
    return Sweep(**{**sweep.__dict__, "replicates": count})


def _validated(sweep: Sweep, source: Path) -> Sweep:
    """Parse every axis value and placement alone, then the combinations (all of them in a
    small sweep, else the first); fill in the vehicle classes of the swept profiles."""
    classes: dict[str, str] = {}
    for axis in sweep.axes:
        for value in axis.values:
            scenario = _parse_combination(sweep, [(axis.key, value)], source, f"grid.{axis.key}")
            if axis.key == "odd.profile":
                classes[value] = scenario.odd.vehicle_class
    for p in sweep.placements or ():
        _parse_combination(sweep, [(PLACEMENT_KEY, p.lane)], source, "placement")
    sweep = Sweep(**{**sweep.__dict__, "vehicle_classes": classes})
    combos = combinations(sweep)
    for params in combos if len(combos) < VALIDATE_ALL_BELOW else combos[:1]:
        _parse_combination(sweep, params, source, "grid")
    return sweep


def iter_rows(sweep: Sweep, specs: Sequence[RunSpec]) -> Iterator[dict[str, Any]]:
    """The dry-run listing: one row per run spec (id, strategy, combination, swept values;
    with replicates, the replicate and its seed)."""
    for spec in specs:
        row = {"run_id": spec.id, "strategy": spec.strategy, "combination": spec.combination,
               **spec.parameters()}  # fmt: skip
        if sweep.replicates > 1:
            row[REPLICATE_KEY] = spec.replicate
            row["seed"] = scenario_of(sweep, spec)["simulation"]["seed"]
        yield row
