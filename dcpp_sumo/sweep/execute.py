"""Running a sweep: the output folder, resuming, Ctrl-C, progress, ``runs.parquet``.

The sweep folder holds ``sweep.json`` (what sweep it is), ``runs/<run id>/`` (one run folder
per unique run, renamed into place when complete) and, at the end, ``runs.parquet`` with one
row per combination and strategy. Running the same command again skips every complete run: a
run killed half-way left only a temporary folder, which is removed and run again.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from dcpp_sumo import __version__
from dcpp_sumo.errors import InputError
from dcpp_sumo.fileio import Kind, atomic_path, kind_of, recover_within, write_json, write_marker
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run.process import cancel_all, clear_cancelled
from dcpp_sumo.sweep.backends import BACKENDS, Job, check_ray
from dcpp_sumo.sweep.spec import (
    REPLICATE_KEY,
    RunSpec,
    Sweep,
    expand,
    scenario_of,
    sweep_id,
    unique_runs,
)

log = logging.getLogger(__name__)

SWEEP_FILE = "sweep.json"
RUNS_DIR = "runs"
TABLE = "runs.parquet"
DIFF_KEYS = ("matched", "time_loss_diff_s", "mean_time_loss_diff_s", "affected")
SWEEP = Kind("sweep", legacy=((SWEEP_FILE,),))
"""A sweep folder (it grows run by run: its marker lists no files)."""


@dataclass
class Outcome:
    """What a sweep command did: runs by status, skipped (complete already), interrupted."""

    statuses: Counter
    skipped: int
    interrupted: bool
    table: Path | None

    @property
    def failed(self) -> int:
        return self.statuses.get("failed", 0)


def prepare_folder(out: Path, sweep: Sweep, specs: Sequence[RunSpec], force: bool) -> None:
    """Create or check the sweep folder: refuse one holding a different sweep unless ``force``
    (then it is taken over: complete runs with the same ids are kept, nothing is deleted)."""
    marker = out / SWEEP_FILE
    sid = sweep_id(specs)
    if out.exists() and any(out.iterdir()) and (found := kind_of(out, SWEEP)) != SWEEP.name:
        what = f"holds a {found} written by dcpp-sumo" if found else "exists and is not a sweep"
        raise InputError(f"{out}: {what} (choose another --out; --force takes over only the "
                         "folder of another sweep)")  # fmt: skip
    if marker.is_file():
        held = runs.read_json(marker).get("sweep_id")
        if held != sid and not force:
            raise InputError(
                f"{out}: holds a different sweep ({held}, this is {sid}): choose another --out "
                "or use --force to take it over"
            )
    (out / RUNS_DIR).mkdir(parents=True, exist_ok=True)
    write_marker(out, SWEEP, whole=False)
    write_json(marker, {
        "schema": 1, "name": sweep.name, "description": sweep.description,
        "source": str(sweep.source), "sweep_id": sid, "runs": len(unique_runs(specs)),
        "rows": len(specs), "strategies": list(sweep.strategies),
        "axes": {a.key: list(a.values) for a in sweep.axes},
        "placements": [p.lane for p in sweep.placements] if sweep.placements else None,
        "replicates": sweep.replicates, "dcpp_sumo": __version__,
    })  # fmt: skip


@contextlib.contextmanager
def exclusive(out: Path) -> Iterator[None]:
    """Hold the sweep folder ``out`` for this sweep alone (an advisory lock on the folder,
    released when the sweep ends or its process dies): a second sweep into it would remove
    the first one's runs in progress as stale. InputError when another sweep holds it."""
    import fcntl

    out.mkdir(parents=True, exist_ok=True)
    fd = os.open(out, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise InputError(f"{out}: another sweep is running into this folder (wait for it "
                             "to end, or choose another --out)") from None  # fmt: skip
        yield
    finally:
        os.close(fd)


def _todo(unique: Sequence[RunSpec], runs_dir: Path, retry_failed: bool) -> list[RunSpec]:
    out = []
    for spec in unique:
        folder = runs_dir / spec.id
        if not runs.is_complete(folder) or (
            retry_failed and runs.read_summary(folder).get("status") == "failed"
        ):
            out.append(spec)
    return out


@contextlib.contextmanager
def interrupt_handling(stop: threading.Event) -> Iterator[None]:
    """First Ctrl-C: start no new run, wait for the current ones. Second: kill them."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame) -> None:
        if stop.is_set():
            print("sweep: stopping the running runs now", file=sys.stderr, flush=True)
            cancel_all()
        else:
            stop.set()
            print("sweep: stopping after the running runs (Ctrl-C again to kill them)",
                  file=sys.stderr, flush=True)  # fmt: skip

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class Progress:
    """A live bar (tqdm) on a terminal; a log line every ``every`` runs otherwise."""

    def __init__(self, total: int, skipped: int) -> None:
        self.total, self.done, self.failed = total, 0, 0
        self.started = time.monotonic()
        self.every = max(1, total // 20)
        self.bar = None
        if sys.stderr.isatty() and total:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="run", desc="sweep", file=sys.stderr)
        elif total:
            print(f"sweep: {total} run(s) to do, {skipped} complete already", file=sys.stderr,
                  flush=True)  # fmt: skip

    def update(self, status: str) -> None:
        self.done += 1
        self.failed += status == "failed"
        minutes = max(time.monotonic() - self.started, 1e-6) / 60.0
        per_min = self.done / minutes
        left = self.total - self.done
        if self.bar is not None:
            self.bar.set_postfix(failed=self.failed, left=left, per_min=f"{per_min:.1f}")
            self.bar.update(1)
        elif self.done % self.every == 0 or left == 0:
            eta = left / per_min if per_min > 0 else float("nan")
            print(f"sweep: {self.done}/{self.total} done, {self.failed} failed, {left} left, "
                  f"{per_min:.1f} runs/min, ETA {eta:.1f} min", file=sys.stderr,
                  flush=True)  # fmt: skip

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_sweep(sweep: Sweep, out: Path, backend: str = "local", workers: int = 1,
              ray_address: str | None = None, force: bool = False,
              retry_failed: bool = False, command: Sequence[str] = ()) -> Outcome:  # fmt: skip
    """Run every run of ``sweep`` not complete in ``out`` yet, then write ``runs.parquet``."""
    if backend not in BACKENDS:
        raise InputError(f"--backend: unknown {backend!r} (valid: {', '.join(BACKENDS)})")
    if backend == "ray":
        check_ray(ray_address)
    elif ray_address:
        raise InputError("--ray-address: only with --backend ray")
    clear_cancelled()  # a new sweep: an earlier Ctrl-C is over
    specs = expand(sweep)
    with exclusive(out):
        return _run_locked(sweep, specs, out, backend, workers, ray_address, force, retry_failed,
                           command)  # fmt: skip


def _run_locked(sweep: Sweep, specs: Sequence[RunSpec], out: Path, backend: str, workers: int,
                ray_address: str | None, force: bool, retry_failed: bool,
                command: Sequence[str]) -> Outcome:  # fmt: skip
    unique = unique_runs(specs)
    prepare_folder(out, sweep, specs, force)
    runs_dir = out / RUNS_DIR
    recover_within(runs_dir)  # runs killed half-way, replacements interrupted
    todo = _todo(unique, runs_dir, retry_failed)
    jobs = [Job(s.id, scenario_of(sweep, s), str(sweep.base.source), s.strategy, tuple(command))
            for s in todo]  # fmt: skip
    progress = Progress(len(jobs), len(unique) - len(jobs))
    stop = threading.Event()
    statuses: Counter = Counter()

    def done(job: Job, summary: dict[str, Any]) -> None:
        statuses[summary.get("status", "failed")] += 1
        progress.update(summary.get("status", "failed"))

    options: dict[str, Any] = {"replace": retry_failed}
    if backend == "ray":
        options["address"] = ray_address
    try:
        with interrupt_handling(stop):
            BACKENDS[backend](jobs, runs_dir, done, workers, stop, **options)
    finally:
        progress.close()
    interrupted = stop.is_set()
    table = None if interrupted else write_table(out, sweep, specs)
    return Outcome(statuses, len(unique) - len(jobs), interrupted, table)


# --- runs.parquet ----------------------------------------------------------------------------


def _flatten(summary: dict[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {"status": summary.get("status"), "error": summary.get("error")}
    for section in ("ego", "traffic", "timing"):
        for key, value in (summary.get(section) or {}).items():
            if key == "odd_modifications":
                row["ego.odd_parameters"] = "+".join(sorted({m["parameter"] for m in value}))
                row["ego.odd_metres"] = round(sum(m["length_m"] for m in value), 2)
            else:
                row[f"{section}.{key}"] = value
    for key, value in (summary.get("fleet") or {}).items():  # runs with a control centre
        if not isinstance(value, (list, dict)):  # (per_operator stays in summary.json)
            row[f"fleet.{key}"] = value
    return row


def write_table(out: Path, sweep: Sweep, specs: Sequence[RunSpec]) -> Path:
    """``runs.parquet``: one row per combination and strategy: the swept values, the
    replicate and the seed simulated, the run id and every summary figure, and the
    per-vehicle time-loss difference to the combination's baseline run (``vs_baseline.*``)
    when there is one."""
    runs_dir = out / RUNS_DIR
    summaries: dict[str, dict] = {}
    trips: dict[str, pd.DataFrame] = {}

    def tripinfo(run_id: str) -> pd.DataFrame:
        if run_id not in trips:
            trips[run_id] = runs.read_tripinfo(runs_dir / run_id / runs.TRIPINFO)
        return trips[run_id]

    baseline_of = {s.combination: s.id for s in specs if s.strategy == "baseline"}
    rows = []
    for spec in specs:
        folder = runs_dir / spec.id
        if spec.id not in summaries:
            summaries[spec.id] = runs.read_summary(folder) if runs.is_complete(folder) else {}
        summary = summaries[spec.id]
        row = {"run_id": spec.id, "strategy": spec.strategy, "combination": spec.combination,
               **spec.parameters(), REPLICATE_KEY: spec.replicate,
               "seed": scenario_of(sweep, spec)["simulation"]["seed"],
               **_flatten(summary)}  # fmt: skip
        base = baseline_of.get(spec.combination)
        if (base and base != spec.id and summary.get("status") not in (None, "failed")
                and summaries.get(base, {}).get("status") not in (None, "failed")):  # fmt: skip
            exclude = runs.excluded_ids(folder) | runs.excluded_ids(runs_dir / base)
            diff = runs.time_loss_difference(tripinfo(spec.id), tripinfo(base), exclude)
            row.update({f"vs_baseline.{k}": diff[k] for k in DIFF_KEYS})
        rows.append(row)
    path = out / TABLE
    with atomic_path(path) as tmp:
        pd.DataFrame(rows).to_parquet(tmp, index=False)
    return path
