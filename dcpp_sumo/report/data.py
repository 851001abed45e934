"""The report's data: run folders found and read (never re-simulated) into one table.

A report covers a single run folder, a paired folder (``paired.json``) or a sweep folder
(``sweep.json`` and ``runs.parquet``). Each run becomes one row of :func:`collect`'s table:
its strategy, combination and swept values, the summary's figures, and what is computed here
from SUMO's outputs against the combination's baseline run (per-vehicle time-loss
differences, throughput on the obstacles' edges, SSM conflicts).
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import stat
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from dcpp_sumo import fileio, validate
from dcpp_sumo.errors import InputError, located
from dcpp_sumo.report import exposure
from dcpp_sumo.run import folder as runs

log = logging.getLogger(__name__)

"""The default ego id; a run's own is ``runs.ego_id(folder)`` (its manifest)."""
READ_ERRORS = (ValueError, TypeError, KeyError, AttributeError, IndexError, OSError,
               RecursionError, ET.ParseError, pa.ArrowException)  # fmt: skip
"""What reading a corrupt run folder raises (InputError is a ValueError): the run is skipped."""
TTC_THRESHOLD = 3.0
"""SSM conflicts with a minimum time to collision below this [s] count."""
NEAR_WINDOW = 30.0
"""Conflicts count when their minimum TTC falls within the blockage ± this [s]."""
SWEEP_FILE, SWEEP_TABLE, SWEEP_RUNS = "sweep.json", "runs.parquet", "runs"
WAIT_COLUMNS = ["run_id", "wait_s", "complete"]
MAX_JSON_BYTES = 64 * 1024 * 1024
"""The largest JSON file of a run folder the report reads (a summary, a manifest, a candidates
round, ``paired.json``, ``sweep.json``)."""
MAX_TABLE_BYTES = 4 * 1024**3
"""The largest table file of a run the report reads (tripinfo, trajectory, requests, SSM)."""
AXIS_NAME = re.compile(r"[A-Za-z0-9_]+(\.[A-Za-z0-9_]+)+")
"""What a swept key in ``sweep.json`` looks like: a dotted scenario key (``operators.count``)."""
MAX_AXIS_NAME = 128
TEXT_KEYS = frozenset({"fleet.discipline"})
"""The summary's figures that are text; the others are finite numbers, true/false or null."""
UNIT_SUFFIXES = ("_s", "_m", "_ms", "_at", "_h")


def read_json(path: Path) -> Any:
    """A JSON file of a run folder: a regular file of at most :data:`MAX_JSON_BYTES`, valid
    JSON not nested too deeply; InputError naming the file otherwise."""
    data = fileio.read_input_bytes(path, MAX_JSON_BYTES)
    try:
        return json.loads(data)
    except RecursionError as exc:
        raise InputError(located(path, None, "nested too deeply")) from exc
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError
        raise InputError(located(path, None, f"not valid JSON ({exc})")) from exc


def _bounded(path: Path, limit: int = MAX_TABLE_BYTES) -> Path:
    """``path`` when it is a regular file of at most ``limit`` bytes (else InputError)."""
    info = os.stat(path)
    if not stat.S_ISREG(info.st_mode):
        raise InputError(located(path, None, "not a regular file"))
    if info.st_size > limit:
        raise InputError(located(path, None, f"larger than {limit / 1024**2:g} MiB"))
    return path


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _figure(key: str, value: Any) -> Any:
    """A figure of a summary (``ego.blocked_s``): a finite number of at most 1e15, true/false
    or null; text only where :data:`TEXT_KEYS` (or, for the ego, a key without a unit)."""
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, int | float):
        if math.isfinite(value) and abs(value) <= validate.MAX_NUMBER:
            return value
        raise ValueError(f"summary.json: {key}: not a finite number: {_shown(value)}")
    textual = key in TEXT_KEYS or (key.startswith("ego.") and not key.endswith(UNIT_SUFFIXES))
    if isinstance(value, str) and textual and len(value) <= 1000:
        return value
    raise ValueError(f"summary.json: {key}: expected a number, got {_shown(value)}")


class BadSweptValue(ValueError):
    """A run's swept value in ``runs.parquet`` cannot be one (the run is skipped)."""


def _check_params(ref: RunRef) -> None:
    """The swept values of a run: no NaN or infinity; ``operators.count`` an integer >= 1."""
    for key, value in ref.params.items():
        if isinstance(value, float) and not math.isfinite(value):
            raise BadSweptValue(f"runs.parquet: {key}: not a finite number: {value!r}")
        if key == "operators.count" and (
            isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1
        ):
            reason = f"expected an integer >= 1, got {_shown(value)}"
            raise BadSweptValue(f"runs.parquet: {key}: {reason}")


@dataclass(frozen=True)
class RunRef:
    """A run folder and what it stands for in the report."""

    run_id: str
    strategy: str
    combination: int
    params: dict[str, Any]
    folder: Path
    replicate: int = 0


@dataclass
class Collected:
    """The report's input: one row per run, the near vehicles' extra delays, the params."""

    kind: str  # "run" | "paired" | "sweep"
    source: Path
    table: pd.DataFrame
    delays: pd.DataFrame  # run_id, strategy, combination, vehicle, extra_delay_s
    params: list[str]
    refs: list[RunRef] = field(default_factory=list)  # the readable runs
    skipped: list[tuple[RunRef, str]] = field(default_factory=list)  # unreadable: the reason
    noise: dict[int, np.ndarray] = field(default_factory=dict)  # table row → noise draws
    near_radius: float = exposure.NEAR_RADIUS
    waits: pd.DataFrame = field(default_factory=lambda: pd.DataFrame(columns=WAIT_COLUMNS))
    """The control centre's requests of every run: ``run_id``, ``wait_s`` and ``complete``
    (:func:`request_waits`)."""

    def cases(self) -> dict[int, list[RunRef]]:
        """Case number → its runs (every replicate), in the order of the table."""
        case_of = dict(zip(self.table["combination"], self.table["case"], strict=False))
        out: dict[int, list[RunRef]] = {}
        for ref in self.refs:
            out.setdefault(int(case_of.get(ref.combination, 0)), []).append(ref)
        return out


def _inside(folder: Path, name: object, source: Path) -> Path:
    """``folder / name`` for a plain folder name; InputError for anything that would lead
    elsewhere (``..``, a path, an absolute path, a symbolic link out of ``folder``)."""
    bad = not isinstance(name, str) or name in ("", ".", "..") or Path(name).name != name
    path = folder / str(name)
    if bad or not path.resolve().is_relative_to(folder.resolve()):
        raise InputError(located(source, None, f"run {name!r} is not a folder inside {folder}"))
    return path


def discover(folder: Path) -> tuple[str, list[RunRef], list[str]]:
    """The runs under ``folder`` (a run, a paired or a sweep folder) and the swept keys;
    InputError naming the file when the folder's own index cannot be read."""
    folder = Path(folder)
    try:
        return _discover(folder)
    except InputError:
        raise
    except READ_ERRORS as exc:
        index = next((folder / n for n in (SWEEP_TABLE, runs.PAIRED, runs.SUMMARY)
                      if (folder / n).is_file()), folder)  # fmt: skip
        reason = f"cannot be read ({type(exc).__name__}: {exc})"
        raise InputError(located(index, None, reason)) from exc


def _replicate(value: Any) -> int:
    """A ``replicate`` cell of runs.parquet (missing in sweeps without replicates)."""
    return int(value) if isinstance(value, int | float) and value == value else 0


def _discover(folder: Path) -> tuple[str, list[RunRef], list[str]]:
    if (folder / SWEEP_FILE).is_file():
        if not (folder / SWEEP_TABLE).is_file():
            reason = "missing: the sweep is not finished (run it again)"
            raise InputError(located(folder / SWEEP_TABLE, None, reason))
        table = pd.read_parquet(_bounded(folder / SWEEP_TABLE))
        info = read_json(folder / SWEEP_FILE)
        axes = list(info.get("axes", {}))
        for name in axes:
            if (
                not isinstance(name, str)
                or len(name) > MAX_AXIS_NAME
                or not AXIS_NAME.fullmatch(name)
            ):
                reason = f"{_shown(name)} is not a scenario key (such as operators.count)"
                raise InputError(located(folder / SWEEP_FILE, "axes", reason))
        params = [k for k in ("placement.lane", *axes) if k in table.columns]
        refs = [
            RunRef(
                r["run_id"],
                r["strategy"],
                int(r["combination"]),
                {k: r[k] for k in params},
                _inside(folder / SWEEP_RUNS, r["run_id"], folder / SWEEP_TABLE),
                _replicate(r.get("replicate")),
            )
            for r in table.to_dict("records")
        ]
        return "sweep", refs, params
    if (folder / runs.PAIRED).is_file():
        paired = read_json(folder / runs.PAIRED)
        where = folder / runs.PAIRED
        if not isinstance(paired, dict) or not isinstance(paired.get("strategies"), dict):
            raise InputError(located(where, "strategies", "missing or not a table"))
        refs = [RunRef(s, s, 0, {}, _inside(folder, s, where)) for s in paired["strategies"]]
        return "paired", refs, []
    if runs.is_complete(folder):
        summary = read_json(folder / runs.SUMMARY)
        if not isinstance(summary, dict) or not isinstance(summary.get("strategy"), str):
            reason = "not a run summary (no strategy)"
            raise InputError(located(folder / runs.SUMMARY, None, reason))
        return "run", [RunRef(folder.name, summary["strategy"], 0, {}, folder)], []
    raise InputError(
        located(
            folder,
            None,
            "not a run, paired-run or sweep folder (no summary.json, paired.json or sweep.json)",
        )
    )


def _simulated(summary: dict, manifest: dict) -> float:
    """The run's simulated time [s]."""
    value = float(
        summary.get("timing", {}).get("simulated_s") or manifest["scenario"]["simulation"]["end"]
    )
    if not math.isfinite(value) or not 0 <= value <= validate.MAX_NUMBER:
        raise ValueError(f"summary.json: timing.simulated_s: not a time: {value!r}")
    return value


def _blockage(summary: dict, manifest: dict) -> tuple[float, float]:
    """The obstacles' time window [s]: from the first begin to the last end (or the run's end)."""
    obstacles = manifest["scenario"].get("obstacle", [])
    end = _simulated(summary, manifest)
    if not obstacles:
        return (0.0, end)
    begin = min(o["begin"] for o in obstacles)
    stop = max(end if o["duration"] == -1 else o["begin"] + o["duration"] for o in obstacles)
    return begin, min(stop, end)


def _edge_samples(folder: Path) -> pd.DataFrame:
    path = folder / runs.EDGE_SAMPLES
    return (
        pd.read_parquet(_bounded(path))
        if path.is_file()
        else pd.DataFrame(columns=["time", "vehicle"])
    )


def _ssm(folder: Path, window: tuple[float, float]) -> tuple[int, int]:
    path = folder / runs.SSM
    if not path.is_file():
        return 0, 0
    c = runs.read_ssm_conflicts(_bounded(path))
    near = c[
        (c["min_ttc"] < TTC_THRESHOLD)
        & c["min_ttc_time"].between(window[0] - NEAR_WINDOW, window[1] + NEAR_WINDOW)
    ]
    pairs = {tuple(sorted(p)) for p in zip(near["ego"], near["foe"], strict=True)}
    ego = runs.ego_id(folder)
    with_ego = {p for p in pairs if ego in p}
    return len(pairs), len(with_ego)


def _run_row(ref: RunRef) -> dict[str, Any]:
    summary = read_json(ref.folder / runs.SUMMARY)
    if not isinstance(summary, dict):
        raise ValueError("summary.json: not a table")
    row: dict[str, Any] = {
        "run_id": ref.run_id,
        "strategy": ref.strategy,
        "combination": ref.combination,
        **ref.params,
        "status": summary.get("status"),
        "error": summary.get("error"),
        "seed": _figure("seed", summary.get("seed")),
    }
    if summary.get("status") == "failed":
        return row
    manifest = read_json(ref.folder / runs.MANIFEST)
    window = _blockage(summary, manifest)
    for key, value in summary["ego"].items():
        if key == "odd_modifications":
            row["odd_parameters"] = "+".join(sorted({str(m["parameter"]) for m in value}))
            for m in value:
                length = _figure("ego.odd_modifications.length_m", m["length_m"]) or 0.0
                row[f"odd_m.{m['parameter']}"] = row.get(f"odd_m.{m['parameter']}", 0.0) + length
        else:
            row[f"ego.{key}"] = _figure(f"ego.{key}", value)
    row.update({f"traffic.{k}": _figure(f"traffic.{k}", v) for k, v in summary["traffic"].items()})
    row.update({f"fleet.{k}": _figure(f"fleet.{k}", v) for k, v in summary.get("fleet", {}).items()
                if not isinstance(v, list | dict)})  # fmt: skip
    samples = _edge_samples(ref.folder)
    inside = samples[samples["time"].between(*window)]
    hours = max(window[1] - window[0], 1.0) / 3600.0
    row["throughput_veh_h"] = round(inside["vehicle"].nunique() / hours, 2)
    row["ssm_conflicts"], row["ssm_conflicts_ego"] = _ssm(ref.folder, window)
    row["window_begin"], row["window_end"] = window
    row["simulated_s"] = _simulated(summary, manifest)
    return row


def request_waits(requests: pd.DataFrame, end: float) -> pd.DataFrame:
    """Each request's wait for an operator [s] from ``requests.csv``: ``assigned −
    requested``, or for one never assigned until it was withdrawn or the run ended at ``end``
    [s] (``complete`` False: a lower bound)."""
    complete = requests["assigned"].notna()
    stop = requests["withdrawn"].fillna(end) if "withdrawn" in requests else end
    wait = requests["assigned"].where(complete, stop) - requests["requested"]
    return pd.DataFrame({"wait_s": wait.clip(lower=0.0).to_numpy(dtype=float),
                         "complete": complete.to_numpy(dtype=bool)})  # fmt: skip


def _waits(ref: RunRef, row: dict[str, Any]) -> pd.DataFrame | None:
    """The run's request waits (None without a control centre)."""
    if row["status"] == "failed" or not (ref.folder / runs.REQUESTS).is_file():
        return None
    _bounded(ref.folder / runs.REQUESTS)
    out = request_waits(runs.read_requests(ref.folder), row["simulated_s"])
    out.insert(0, "run_id", ref.run_id)
    return out


def _readable(ref: RunRef, row: dict[str, Any]) -> pd.DataFrame | None:
    """Read what the report and its figures read of a complete run besides its summary
    (tripinfo, trajectory, candidates) so that a corrupt file skips the run here; the
    run's tripinfo (None for a failed run)."""
    if row["status"] == "failed":
        return None
    trips = runs.read_tripinfo(_bounded(ref.folder / runs.TRIPINFO))
    runs.excluded_ids(ref.folder)
    if (ref.folder / runs.TRAJECTORY).is_file():
        _bounded(ref.folder / runs.TRAJECTORY)
        runs.read_trajectory(ref.folder)
    for path in (ref.folder / runs.CANDIDATES).glob("round-*.json"):
        int(path.stem.split("-")[1])
        if not isinstance(read_json(path), dict):
            raise ValueError(f"{path.name}: not a candidates document")
    return trips


def _read_run(ref: RunRef) -> tuple[dict[str, Any], pd.DataFrame | None, pd.DataFrame | None]:
    """:func:`_run_row`, the run's tripinfo and its request waits; READ_ERRORS when the folder
    is corrupt."""
    _check_params(ref)
    row = _run_row(ref)
    if not isinstance(row["status"], str):
        raise ValueError(f"summary.json: status: expected a string, got {row['status']!r}")
    return row, _readable(ref, row), _waits(ref, row)


def _case_numbers(refs: Sequence[RunRef], params: Sequence[str]) -> dict[int, int]:
    """Combination → case: the combinations with the same swept values (replicates of one
    case, which differ by seed only) are one case; numbered in order from 0."""
    cases: dict[str, int] = {}
    out = {}
    for ref in sorted(refs, key=lambda r: r.combination):
        key = json.dumps([ref.params.get(k) for k in params], default=str)
        out[ref.combination] = cases.setdefault(key, len(cases))
    return out


_NEAR_FAILED: set[str] = set()


def _near(ref: RunRef, base: RunRef, radius: float) -> exposure.Near:
    """The run's near vehicles; only the ones seen on an obstacle's edge (with one warning
    per net) when its net or route files cannot be read."""
    try:
        return exposure.near_vehicles(ref.folder, base.folder, radius)
    except READ_ERRORS as exc:
        key = str(exc)
        if key not in _NEAR_FAILED:
            _NEAR_FAILED.add(key)
            log.warning("%s: near vehicles are the ones seen on the obstacle's edge only: %s",
                        ref.folder, exc)  # fmt: skip
        seen = exposure.seen_on_obstacle_edges(ref.folder)
        return exposure.Near(frozenset(seen | exposure.seen_on_obstacle_edges(base.folder)))


def _noise_columns(extra: pd.Series, near: exposure.Near, seed: str):
    """The near/far split of a run's per-vehicle differences, its noise floor and draws."""
    mask = near.mask(extra.index)
    near_d, far_d = extra[mask], extra[~mask]
    draws = exposure.noise_draws(far_d.to_numpy(dtype=float), len(near_d), seed)
    floor = exposure.noise_floor(draws)
    within = abs(float(near_d.sum())) <= floor if len(near_d) and floor == floor else None
    row = {
        "near.vehicles": len(near_d),
        "near.diff_s": round(float(near_d.sum()), 3),
        "far.vehicles": len(far_d),
        "far.diff_s": round(float(far_d.sum()), 3),
        "noise_floor_s": round(floor, 3) if floor == floor else float("nan"),
        "within_noise": within,
    }
    return row, draws, sorted(near_d.index)


def _collision_diffs(row: dict[str, Any], base_row: dict[str, Any]) -> dict[str, Any]:
    """Collisions (SUMO's, and the ego's) of a run less its baseline's."""
    out = {}
    for key in ("collisions", "ego_collisions"):
        mine, theirs = row.get(f"traffic.{key}"), base_row.get(f"traffic.{key}")
        if isinstance(mine, int | float) and isinstance(theirs, int | float):
            out[f"vs_baseline.{key}"] = mine - theirs
    return out


def collect(folder: Path, baseline: str = "baseline",
            near_radius: float = exposure.NEAR_RADIUS) -> Collected:  # fmt: skip
    """Read every run under ``folder`` into the report's table."""
    kind, refs, params = discover(folder)
    unique = {r.run_id: r for r in refs}
    rows: dict[str, dict[str, Any]] = {}
    trips: dict[str, pd.DataFrame | None] = {}
    waits: list[pd.DataFrame] = []
    skipped: dict[str, str] = {}
    unswept: set[str] = set()
    for rid, ref in unique.items():
        try:
            rows[rid], trips[rid], run_waits = _read_run(ref)
            if run_waits is not None:
                waits.append(run_waits)
        except READ_ERRORS as exc:
            if isinstance(exc, BadSweptValue):
                unswept.add(rid)
            plain = isinstance(exc, InputError | BadSweptValue)
            skipped[rid] = str(exc) if plain else f"{type(exc).__name__}: {exc}"
            log.warning("%s: skipped, cannot be read: %s", ref.folder, skipped[rid])
    if not rows:
        reason = f"no readable run ({len(skipped)} skipped: see the warnings)"
        raise InputError(located(folder, None, reason))
    for rid in skipped:
        rows[rid] = {"run_id": rid, "strategy": unique[rid].strategy, "status": "failed",
                     "error": f"unreadable: {skipped[rid]}"}  # fmt: skip
    # the swept values of a run skipped for them are unknown: they join no case's figures
    refs = [replace(r, params=dict.fromkeys(r.params)) if r.run_id in unswept else r
            for r in refs]  # fmt: skip

    base_of = {r.combination: r.run_id for r in refs if r.strategy == baseline}
    case_of = _case_numbers(refs, params)
    table_rows, delays, noise = [], [], {}
    for ref in refs:
        row = dict(rows[ref.run_id], combination=ref.combination, **ref.params)
        row["case"], row["replicate"] = case_of[ref.combination], ref.replicate
        base = base_of.get(ref.combination)
        ok = row["status"] != "failed" and base and rows[base]["status"] != "failed"
        if ok:
            exclude = runs.excluded_ids(ref.folder) | runs.excluded_ids(unique[base].folder)
            extra, only_run, only_base = runs.time_loss_deltas(
                trips[ref.run_id], trips[base], exclude
            )
            row.update(
                {
                    "vs_baseline.matched": len(extra),
                    "vs_baseline.time_loss_diff_s": round(float(extra.sum()), 3),
                    "vs_baseline.affected": int((extra > runs.AFFECTED_DELAY).sum()),
                    "vs_baseline.missing": len(only_run) + len(only_base),
                    **_collision_diffs(row, rows[base]),
                }
            )
            affected = extra[extra > runs.AFFECTED_DELAY]
            row["affected_mean_s"] = round(float(affected.mean()), 3) if len(affected) else 0.0
            row["affected_p95_s"] = (
                round(float(np.percentile(affected, 95)), 3) if len(affected) else 0.0
            )
            if ref.run_id != base:
                near = _near(ref, unique[base], near_radius)
                split, draws, near_ids = _noise_columns(extra, near, f"{ref.run_id}/{base}")
                row.update(split)
                noise[len(table_rows)] = draws
                delays.extend(
                    (ref.run_id, ref.strategy, ref.combination, v, float(extra[v]))
                    for v in near_ids
                )
        table_rows.append(row)
    table = pd.DataFrame(table_rows)
    frame = pd.DataFrame(
        delays, columns=["run_id", "strategy", "combination", "vehicle", "extra_delay_s"]
    )
    readable = [r for r in refs if r.run_id not in skipped]
    lost = [(unique[rid], reason) for rid, reason in skipped.items()]
    waits_frame = (pd.concat(waits, ignore_index=True) if waits
                   else pd.DataFrame(columns=WAIT_COLUMNS))  # fmt: skip
    return Collected(kind, Path(folder), table, frame, params, readable, lost, noise, near_radius,
                     waits_frame)  # fmt: skip


def strategies_in(table: pd.DataFrame, order: Sequence[str]) -> list[str]:
    """The strategies present, in ``order`` first, then any others."""
    present = list(dict.fromkeys(table["strategy"])) if len(table) else []
    return [s for s in order if s in present] + [s for s in present if s not in order]
