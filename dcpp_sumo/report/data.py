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
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa

from dcpp_sumo import runs
from dcpp_sumo.errors import InputError, located

log = logging.getLogger(__name__)

EGO_ID = "ego"
READ_ERRORS = (ValueError, TypeError, KeyError, AttributeError, IndexError, OSError,
               ET.ParseError, pa.ArrowException)  # fmt: skip
"""What reading a corrupt run folder raises (InputError is a ValueError): the run is skipped."""
TTC_THRESHOLD = 3.0
"""SSM conflicts with a minimum time to collision below this [s] count."""
NEAR_WINDOW = 30.0
"""Conflicts count when their minimum TTC falls within the blockage ± this [s]."""
SWEEP_FILE, SWEEP_TABLE, SWEEP_RUNS = "sweep.json", "runs.parquet", "runs"


@dataclass(frozen=True)
class RunRef:
    """A run folder and what it stands for in the report."""

    run_id: str
    strategy: str
    combination: int
    params: dict[str, Any]
    folder: Path


@dataclass
class Collected:
    """The report's input: one row per run, the exposed vehicles' extra delays, the params."""

    kind: str  # "run" | "paired" | "sweep"
    source: Path
    table: pd.DataFrame
    delays: pd.DataFrame  # run_id, strategy, combination, vehicle, extra_delay_s
    params: list[str]
    refs: list[RunRef] = field(default_factory=list)  # the readable runs
    skipped: list[tuple[RunRef, str]] = field(default_factory=list)  # unreadable: the reason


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


def _discover(folder: Path) -> tuple[str, list[RunRef], list[str]]:
    if (folder / SWEEP_FILE).is_file():
        if not (folder / SWEEP_TABLE).is_file():
            reason = "missing: the sweep is not finished (run it again)"
            raise InputError(located(folder / SWEEP_TABLE, None, reason))
        table = pd.read_parquet(folder / SWEEP_TABLE)
        info = runs.read_json(folder / SWEEP_FILE)
        params = [k for k in ("placement.lane", *info.get("axes", {})) if k in table.columns]
        refs = [
            RunRef(
                r["run_id"],
                r["strategy"],
                int(r["combination"]),
                {k: r[k] for k in params},
                _inside(folder / SWEEP_RUNS, r["run_id"], folder / SWEEP_TABLE),
            )
            for r in table.to_dict("records")
        ]
        return "sweep", refs, params
    if (folder / runs.PAIRED).is_file():
        paired = runs.read_json(folder / runs.PAIRED)
        where = folder / runs.PAIRED
        if not isinstance(paired, dict) or not isinstance(paired.get("strategies"), dict):
            raise InputError(located(where, "strategies", "missing or not a table"))
        refs = [RunRef(s, s, 0, {}, _inside(folder, s, where)) for s in paired["strategies"]]
        return "paired", refs, []
    if runs.is_complete(folder):
        summary = runs.read_summary(folder)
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


def _blockage(summary: dict, manifest: dict) -> tuple[float, float]:
    """The obstacles' time window [s]: from the first begin to the last end (or the run's end)."""
    obstacles = manifest["scenario"].get("obstacle", [])
    end = float(
        summary.get("timing", {}).get("simulated_s") or manifest["scenario"]["simulation"]["end"]
    )
    if not obstacles:
        return (0.0, end)
    begin = min(o["begin"] for o in obstacles)
    stop = max(end if o["duration"] == -1 else o["begin"] + o["duration"] for o in obstacles)
    return begin, min(stop, end)


def _edge_samples(folder: Path) -> pd.DataFrame:
    path = folder / runs.EDGE_SAMPLES
    return pd.read_parquet(path) if path.is_file() else pd.DataFrame(columns=["time", "vehicle"])


def _ssm(folder: Path, window: tuple[float, float]) -> tuple[int, int]:
    path = folder / runs.SSM
    if not path.is_file():
        return 0, 0
    c = runs.read_ssm_conflicts(path)
    near = c[
        (c["min_ttc"] < TTC_THRESHOLD)
        & c["min_ttc_time"].between(window[0] - NEAR_WINDOW, window[1] + NEAR_WINDOW)
    ]
    pairs = {tuple(sorted(p)) for p in zip(near["ego"], near["foe"], strict=True)}
    with_ego = {p for p in pairs if EGO_ID in p}
    return len(pairs), len(with_ego)


def _run_row(ref: RunRef) -> dict[str, Any]:
    summary = runs.read_summary(ref.folder)
    row: dict[str, Any] = {
        "run_id": ref.run_id,
        "strategy": ref.strategy,
        "combination": ref.combination,
        **ref.params,
        "status": summary.get("status"),
        "error": summary.get("error"),
    }
    if summary.get("status") == "failed":
        return row
    manifest = runs.read_json(ref.folder / runs.MANIFEST)
    window = _blockage(summary, manifest)
    for key, value in summary["ego"].items():
        if key == "odd_modifications":
            row["odd_parameters"] = "+".join(sorted({m["parameter"] for m in value}))
            for m in value:
                row[f"odd_m.{m['parameter']}"] = row.get(f"odd_m.{m['parameter']}", 0.0) + (
                    m["length_m"] or 0.0
                )
        else:
            row[f"ego.{key}"] = value
    row.update({f"traffic.{k}": v for k, v in summary["traffic"].items()})
    samples = _edge_samples(ref.folder)
    inside = samples[samples["time"].between(*window)]
    hours = max(window[1] - window[0], 1.0) / 3600.0
    row["throughput_veh_h"] = round(inside["vehicle"].nunique() / hours, 2)
    row["ssm_conflicts"], row["ssm_conflicts_ego"] = _ssm(ref.folder, window)
    row["window_begin"], row["window_end"] = window
    return row


def _readable(ref: RunRef, row: dict[str, Any]) -> pd.DataFrame | None:
    """Read what the report and its figures read of a complete run besides its summary
    (tripinfo, trajectory, candidates) so that a corrupt file skips the run here; the
    run's tripinfo (None for a failed run)."""
    if row["status"] == "failed":
        return None
    trips = runs.read_tripinfo(ref.folder / runs.TRIPINFO)
    runs.excluded_ids(ref.folder, EGO_ID)
    if (ref.folder / runs.TRAJECTORY).is_file():
        runs.read_trajectory(ref.folder)
    for path in (ref.folder / runs.CANDIDATES).glob("round-*.json"):
        int(path.stem.split("-")[1])
        if not isinstance(json.loads(path.read_text(encoding="utf-8")), dict):
            raise ValueError(f"{path.name}: not a candidates document")
    return trips


def _read_run(ref: RunRef) -> tuple[dict[str, Any], pd.DataFrame | None]:
    """:func:`_run_row` and the run's tripinfo; READ_ERRORS when the folder is corrupt."""
    row = _run_row(ref)
    if not isinstance(row["status"], str):
        raise ValueError(f"summary.json: status: expected a string, got {row['status']!r}")
    return row, _readable(ref, row)


def _exposed(folder: Path) -> set[str]:
    samples = _edge_samples(folder)
    return set(samples["vehicle"]) if len(samples) else set()


def collect(folder: Path, baseline: str = "baseline") -> Collected:
    """Read every run under ``folder`` into the report's table."""
    kind, refs, params = discover(folder)
    unique = {r.run_id: r for r in refs}
    rows: dict[str, dict[str, Any]] = {}
    trips: dict[str, pd.DataFrame | None] = {}
    skipped: dict[str, str] = {}
    for rid, ref in unique.items():
        try:
            rows[rid], trips[rid] = _read_run(ref)
        except READ_ERRORS as exc:
            plain = isinstance(exc, InputError)
            skipped[rid] = str(exc) if plain else f"{type(exc).__name__}: {exc}"
            log.warning("%s: skipped, cannot be read: %s", ref.folder, skipped[rid])
    if not rows:
        reason = f"no readable run ({len(skipped)} skipped: see the warnings)"
        raise InputError(located(folder, None, reason))
    for rid in skipped:
        rows[rid] = {"run_id": rid, "strategy": unique[rid].strategy, "status": "failed",
                     "error": f"unreadable: {skipped[rid]}"}  # fmt: skip

    def tripinfo(rid: str) -> pd.DataFrame:
        return trips[rid]

    base_of = {r.combination: r.run_id for r in refs if r.strategy == baseline}
    table_rows, delays = [], []
    for ref in refs:
        row = dict(rows[ref.run_id], combination=ref.combination, **ref.params)
        base = base_of.get(ref.combination)
        ok = row["status"] != "failed" and base and rows[base]["status"] != "failed"
        if ok:
            exclude = runs.excluded_ids(ref.folder, EGO_ID) | runs.excluded_ids(unique[base].folder)
            extra, only_run, only_base = runs.time_loss_deltas(
                tripinfo(ref.run_id), tripinfo(base), exclude
            )
            row.update(
                {
                    "vs_baseline.matched": len(extra),
                    "vs_baseline.time_loss_diff_s": round(float(extra.sum()), 3),
                    "vs_baseline.affected": int((extra > runs.AFFECTED_DELAY).sum()),
                    "vs_baseline.missing": len(only_run) + len(only_base),
                }
            )
            affected = extra[extra > runs.AFFECTED_DELAY]
            row["affected_mean_s"] = round(float(affected.mean()), 3) if len(affected) else 0.0
            row["affected_p95_s"] = (
                round(float(np.percentile(affected, 95)), 3) if len(affected) else 0.0
            )
            exposed = (_exposed(ref.folder) | _exposed(unique[base].folder)) & set(extra.index)
            delays.extend(
                (ref.run_id, ref.strategy, ref.combination, v, float(extra[v]))
                for v in sorted(exposed)
            )
        table_rows.append(row)
    table = pd.DataFrame(table_rows)
    frame = pd.DataFrame(
        delays, columns=["run_id", "strategy", "combination", "vehicle", "extra_delay_s"]
    )
    readable = [r for r in refs if r.run_id not in skipped]
    lost = [(unique[rid], reason) for rid, reason in skipped.items()]
    return Collected(kind, Path(folder), table, frame, params, readable, lost)


def strategies_in(table: pd.DataFrame, order: Sequence[str]) -> list[str]:
    """The strategies present, in ``order`` first, then any others."""
    present = list(dict.fromkeys(table["strategy"])) if len(table) else []
    return [s for s in order if s in present] + [s for s in present if s not in order]
