"""Which vehicles come near the obstacle, and how large a difference arises by chance.

A vehicle is **near** an obstacle when its route (as the run's route files give it) contains
an edge with a lane that passes within ``radius`` metres of the middle of an obstacle, or when
it was seen on an obstacle's edge in the run or in its baseline (``blocked_edge.parquet``: this
catches vehicles that SUMO rerouted or whose route the files do not give). Every other vehicle
is **far**: the obstacle cannot reach it but through the traffic around it, so the far vehicles'
time-loss differences are what a chaotic traffic simulation changes between two runs anyway.

The **noise floor** of a run is what as many vehicles as there are near ones, drawn at random
from the far ones, gain or lose together: the 95th percentile of the absolute sum of their
differences over :data:`NOISE_DRAWS` draws (with replacement, seeded by the run id), each sum
scaled by √(1 + (k − 1)·ρ) for k near vehicles. Near vehicles share streets, so their
differences are correlated; independent far ones are not: ρ (:data:`NEAR_CORRELATION`) was
fitted by ``benchmarks/bench_noise_floor.py`` on null comparisons of grid_town (runs that
differ by chance alone) and its false-alarm rate measured on other seeds, held out from the
fit (:data:`FALSE_ALARMS`; docs/statistics.md), and on a real city not used for the fit,
Bologna Pasubio (:data:`FALSE_ALARMS_REAL_CITY`). A floor derived from a run's far vehicles
alone did not reach 5 % on either net; on other nets and demands the level is not measured. A
near vehicles' difference within the floor is not told apart from chance.
"""

from __future__ import annotations

import functools
import hashlib
import io
import math
import xml.etree.ElementTree as ET
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from dcpp_sumo import fileio
from dcpp_sumo.run import folder as runs

NEAR_RADIUS = 100.0
"""[m] A vehicle is near when its route has an edge within this distance of an obstacle."""
NOISE_DRAWS = 1000
"""Random draws of far vehicles for a noise floor."""
NOISE_QUANTILE = 95.0
"""The noise floor is this percentile of the drawn sums' absolute values."""
NEAR_CORRELATION = 0.010
"""ρ: the correlation of near vehicles' differences the draws are scaled for: the smallest ρ
(step 0.001) that ``benchmarks/bench_noise_floor.py`` found to bring the false alarms to at
most 5 % on the null comparisons of :data:`NEAR_CORRELATION_SEEDS` on grid_town (540; 229
near vehicles in the median: a scale of about 1.8). A constant fitted to that benchmark, not
derived from the run: docs/statistics.md."""
NEAR_CORRELATION_SEEDS = ((1, 24), (101, 130))
"""The seeds (first, last of each range) of the null comparisons :data:`NEAR_CORRELATION` was
fitted on; ``benchmarks/bench_noise_floor.py`` marks comparisons of other seeds ``held_out``."""
FALSE_ALARMS = (23, 480)
"""What ``benchmarks/bench_noise_floor.py`` measured with :data:`NEAR_CORRELATION` on null
comparisons held out from its fit (grid_town: seeds 201–224 with the extra vehicle on D3D2,
14 of 240, and seeds 301–324 on A0A1, 9 of 240): those above the noise, of all (per run)."""
FALSE_ALARMS_REAL_CITY = ("Bologna Pasubio", 61, 960)
"""The same on a real city ρ was not fitted on (``--sweep sweeps/bologna_pasubio_city.toml``:
seeds 1–24 with the extra vehicle on edge 6, 32 of 480, and seeds 101–124 on edge 52, 29 of
480): its name, those above the noise, of all (per run)."""
MAX_ROUTE_BYTES = 1024 * 1024 * 1024
"""Route files larger than this are not read (their vehicles count as far unless seen)."""


@dataclass(frozen=True)
class Routes:
    """The edges of every vehicle's route in some route files; flows by their id (a flow's
    vehicles are ``<flow id>.<n>``)."""

    vehicles: Mapping[str, frozenset[str]]
    flows: Mapping[str, frozenset[str]]

    def edges(self, vehicle: str) -> frozenset[str]:
        found = self.vehicles.get(vehicle)
        if found is None and "." in vehicle:
            found = self.flows.get(vehicle.rsplit(".", 1)[0])
        return found or frozenset()


# --- the net: lanes near a point ---------------------------------------------------------------


@functools.lru_cache(maxsize=4)
def _lane_segments(net_path: str):
    """The net's normal lanes as straight pieces: (lane ids, edge of each lane, starts, ends,
    piece → lane index)."""
    from dcpp_sumo.network.sumo_reader import read_net

    net = read_net(net_path)
    lanes = [ln for ln in net.lanes.values() if ln.function == "normal" and len(ln.shape) >= 2]
    starts = np.vstack([ln.shape[:-1] for ln in lanes])
    ends = np.vstack([ln.shape[1:] for ln in lanes])
    owner = np.repeat(np.arange(len(lanes)), [len(ln.shape) - 1 for ln in lanes])
    shapes = {ln.id: (ln.shape, ln.length) for ln in lanes}
    return [ln.edge for ln in lanes], starts, ends, owner, shapes


def point_on_lane(shape: np.ndarray, length: float, pos: float) -> np.ndarray:
    """The point at ``pos`` [m, SUMO's lane position] along a lane's shape (SUMO's length may
    differ from the shape's: positions are scaled)."""
    pieces = np.linalg.norm(np.diff(shape, axis=0), axis=1)
    along = np.concatenate([[0.0], np.cumsum(pieces)])
    at = np.clip(pos * along[-1] / length if length > 0 else pos, 0.0, along[-1])
    return np.array([np.interp(at, along, shape[:, 0]), np.interp(at, along, shape[:, 1])])


def obstacle_points(net_path: str, obstacles: Sequence[Mapping]) -> list[np.ndarray]:
    """The middle of each obstacle [m, net XY] (its front at ``pos``, ``length`` behind it)."""
    shapes = _lane_segments(net_path)[4]
    out = []
    for o in obstacles:
        if o.get("lane") in shapes:
            shape, length = shapes[o["lane"]]
            out.append(point_on_lane(shape, length, float(o["pos"]) - float(o["length"]) / 2))
    return out


@functools.lru_cache(maxsize=256)
def near_edges(net_path: str, points: tuple[tuple[float, float], ...], radius: float):
    """The edges with a normal lane passing within ``radius`` [m] of any of ``points``."""
    edges, a, b, owner, _ = _lane_segments(net_path)
    near = np.zeros(len(edges), dtype=bool)
    ab = b - a
    lengths = np.maximum((ab**2).sum(axis=1), 1e-12)
    for p in points:
        t = np.clip(((np.asarray(p) - a) * ab).sum(axis=1) / lengths, 0.0, 1.0)
        d = np.linalg.norm(a + ab * t[:, None] - np.asarray(p), axis=1)
        near[owner[d <= radius]] = True
    return frozenset(e for e, n in zip(edges, near, strict=True) if n)


# --- route files -------------------------------------------------------------------------------


def _edges_of(elem: ET.Element, named: Mapping[str, frozenset[str]]) -> frozenset[str]:
    """A vehicle's or flow's edges: its own <route> (or every route of its distribution), the
    named route it refers to, or (trips) from, via and to."""
    found: set[str] = set()
    for route in elem.iter("route"):
        found.update((route.get("edges") or "").split())
    ref = elem.get("route")
    if ref is not None and ref in named:
        found |= named[ref]
    for key in ("from", "to", "via"):
        found.update((elem.get(key) or "").split())
    return frozenset(found)


def parse_routes(data: bytes) -> Routes:
    """The vehicles and flows of one SUMO route file (its bytes)."""
    root = ET.parse(io.BytesIO(data)).getroot()
    named = {
        r.get("id"): frozenset((r.get("edges") or "").split())
        for r in root.iter("route")
        if r.get("id")
    }
    for dist in root.iter("routeDistribution"):
        if not dist.get("id"):
            continue
        named[dist.get("id")] = frozenset(
            e for r in dist.iter("route") for e in (r.get("edges") or "").split()
        )
    vehicles = {
        v.get("id"): _edges_of(v, named) for tag in ("vehicle", "trip") for v in root.iter(tag)
    }
    flows = {f.get("id"): _edges_of(f, named) for f in root.iter("flow")}
    return Routes(vehicles, flows)


_ROUTES: dict[bytes, Routes] = {}
"""Parsed route files by content digest (the runs of a sweep share their demand)."""


def read_routes(paths: Iterable[Path]) -> Routes:
    """The vehicles' routes in ``paths`` together (files that are missing are left out; a
    file read before with the same content is not parsed again)."""
    vehicles: dict[str, frozenset[str]] = {}
    flows: dict[str, frozenset[str]] = {}
    for path in paths:
        if not Path(path).is_file():
            continue
        data = fileio.read_input_bytes(path, MAX_ROUTE_BYTES)
        key = hashlib.blake2b(data, digest_size=16).digest()
        if key not in _ROUTES:
            if len(_ROUTES) >= 64:
                _ROUTES.clear()
            _ROUTES[key] = parse_routes(data)
        vehicles.update(_ROUTES[key].vehicles)
        flows.update(_ROUTES[key].flows)
    return Routes(vehicles, flows)


def route_files(folder: Path, scenario: Mapping) -> list[Path]:
    """The route files of a run: the scenario's and the generated demand in its folder."""
    files = [Path(p) for p in scenario.get("demand", {}).get("route_files", [])]
    return [*files, Path(folder) / runs.DEMAND_ROUTES]


# --- near and far ------------------------------------------------------------------------------


def seen_on_obstacle_edges(folder: Path) -> set[str]:
    """The vehicles sampled on an obstacle's edge (``blocked_edge.parquet``)."""
    path = Path(folder) / runs.EDGE_SAMPLES
    if not path.is_file():
        return set()
    return set(pd.read_parquet(path, columns=["vehicle"])["vehicle"])


@dataclass(frozen=True)
class Near:
    """The near vehicles of a run: by id, and the flows whose vehicles are all near."""

    vehicles: frozenset[str]
    flows: frozenset[str] = frozenset()

    def mask(self, ids: pd.Index) -> np.ndarray:
        """True for the ids of near vehicles."""
        ids = ids.astype(str)
        mask = np.asarray(ids.isin(list(self.vehicles)))
        if self.flows:
            flow = [i.rsplit(".", 1)[0] if "." in i else None for i in ids]
            mask = mask | np.array([f in self.flows for f in flow], dtype=bool)
        return mask


def near_vehicles(folder: Path, base_folder: Path, radius: float = NEAR_RADIUS) -> Near:
    """The vehicles of a run that come near its obstacles (see the module's description)."""
    scenario = runs.read_json(Path(folder) / runs.MANIFEST)["scenario"]
    obstacles = scenario.get("obstacle", [])
    seen = seen_on_obstacle_edges(folder) | seen_on_obstacle_edges(base_folder)
    if not obstacles:
        return Near(frozenset(seen))
    net = str(scenario["network"]["net"])
    points = tuple(tuple(map(float, p)) for p in obstacle_points(net, obstacles))
    edges = near_edges(net, points, float(radius))
    routes = read_routes(route_files(folder, scenario))
    vehicles = seen | {v for v, e in routes.vehicles.items() if e & edges}
    return Near(frozenset(vehicles), frozenset(f for f, e in routes.flows.items() if e & edges))


def noise_draws(far: np.ndarray, count: int, seed: str,
                correlation: float = NEAR_CORRELATION) -> np.ndarray:  # fmt: skip
    """Sums of ``count`` far vehicles' differences drawn at random (with replacement),
    :data:`NOISE_DRAWS` times, each scaled by √(1 + (count − 1)·``correlation``) (what
    ``count`` vehicles with that correlation gain or lose together); NaN without far
    vehicles, zeros without near ones."""
    if count == 0:
        return np.zeros(NOISE_DRAWS)
    if len(far) == 0:
        return np.full(NOISE_DRAWS, np.nan)
    rng = np.random.default_rng(zlib.crc32(seed.encode()))
    sums = np.zeros(NOISE_DRAWS)
    for chunk in np.array_split(np.arange(NOISE_DRAWS), max(1, count * NOISE_DRAWS // 2_000_000)):
        sums[chunk] = far[rng.integers(0, len(far), size=(len(chunk), count))].sum(axis=1)
    return sums * math.sqrt(1.0 + (count - 1) * correlation)


def noise_floor(draws: np.ndarray) -> float:
    """The :data:`NOISE_QUANTILE` percentile of the draws' absolute values."""
    if len(draws) == 0 or np.isnan(draws).any():
        return float("nan")
    return float(np.percentile(np.abs(draws), NOISE_QUANTILE))
