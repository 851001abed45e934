"""Backends run a list of run specifications, each in its own process, and report each result.

``local`` is a pool of ``workers`` threads, each waiting for one spawned run process
(:func:`dcpp_sumo.run.process.simulate_document`), which writes the run folder under a temporary
name beside its final one and renames it when complete. ``ray`` sends the same run function as
Ray tasks (retried when a node dies; a run is idempotent); each task simulates into a
node-local temporary folder and returns it packed, and the driver writes it (atomically, like
``local``). Only this module imports ``ray``, lazily: it is the optional extra
``dcpp-sumo[ray]``.
"""

from __future__ import annotations

import io
import logging
import socket
import tarfile
import tempfile
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dcpp_sumo.errors import InputError
from dcpp_sumo.fileio import atomic_dir, paths_in
from dcpp_sumo.run.folder import RUN
from dcpp_sumo.run.process import RunCancelled, simulate_document

log = logging.getLogger(__name__)

RAY_RETRIES = 3
"""A Ray task whose node died is run again this many times."""


@dataclass(frozen=True)
class Job:
    """What a backend needs to run one spec: its id, the scenario document, the strategy."""

    id: str
    document: dict[str, Any]
    source: str
    strategy: str
    command: tuple[str, ...] = ()


Done = Callable[[Job, dict[str, Any]], None]
"""Called once per finished run with its summary (in the driver, one call at a time)."""


def run_local(jobs: Sequence[Job], runs_dir: Path, done: Done, workers: int,
              stop: threading.Event, replace: bool = False) -> None:  # fmt: skip
    """Run ``jobs`` with ``workers`` at a time; jobs not started when ``stop`` is set are
    skipped."""
    lock = threading.Lock()

    def one(job: Job) -> None:
        if stop.is_set():
            return
        try:
            with atomic_dir(runs_dir / job.id, replace=replace, kind=RUN,
                            inputs=paths_in(job.document)) as tmp:  # fmt: skip
                summary = simulate_document(job.document, job.source, job.strategy, tmp,
                                            job.command)  # fmt: skip
        except RunCancelled:
            return
        with lock:
            done(job, summary)

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        for future in [pool.submit(one, job) for job in jobs]:
            future.result()


def _ray_task(document: dict, source: str, strategy: str, command: tuple[str, ...]):
    """Inside a Ray worker: simulate into a temporary folder, return the summary and the
    folder as a gzipped tar."""
    with tempfile.TemporaryDirectory(prefix="dcpp-run-") as tmp:
        folder = Path(tmp) / "run"
        summary = simulate_document(document, source, strategy, folder, command)
        buffer = io.BytesIO()
        with tarfile.open(fileobj=buffer, mode="w:gz") as tar:
            tar.add(folder, arcname=".")
        return summary, buffer.getvalue()


def check_ray_address(address: str, timeout: float = 5.0) -> None:
    """InputError unless something answers at ``host:port`` (``ray://`` prefix allowed)."""
    target = address.removeprefix("ray://")
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise InputError(f"--ray-address {address}: expected HOST:PORT (or ray://HOST:PORT)")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise InputError(f"--ray-address {address}: no Ray cluster answers ({exc})") from exc


def check_ray(address: str | None) -> None:
    """Before anything is written: Ray is installed and the cluster (if given) answers."""
    _import_ray()
    if address:
        check_ray_address(address)


def _import_ray():
    try:
        import ray
    except ImportError as exc:
        raise InputError(
            "--backend ray: Ray is not installed (pip install 'dcpp-sumo[ray]')"
        ) from exc
    return ray


def run_ray(jobs: Sequence[Job], runs_dir: Path, done: Done, workers: int,
            stop: threading.Event, address: str | None = None,
            replace: bool = False) -> None:  # fmt: skip
    """Run ``jobs`` as Ray tasks (a local Ray with ``workers`` CPUs, or the cluster at
    ``address``); the driver writes every returned run folder."""
    ray = _import_ray()
    started_here = not ray.is_initialized()
    if started_here:
        options = {"address": address} if address else {"num_cpus": max(1, workers)}
        ray.init(include_dashboard=False, log_to_driver=False, **options)
    task = ray.remote(num_cpus=1, max_retries=RAY_RETRIES)(_ray_task)
    try:
        pending = {task.remote(j.document, j.source, j.strategy, j.command): j for j in jobs}
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
            if stop.is_set():
                for ref in pending:
                    ray.cancel(ref, force=False)
                return
            for ref in ready:
                job = pending.pop(ref)
                summary, packed = ray.get(ref)
                with (
                    atomic_dir(
                        runs_dir / job.id, replace=replace, kind=RUN, inputs=paths_in(job.document)
                    ) as tmp,
                    tarfile.open(fileobj=io.BytesIO(packed), mode="r:gz") as tar,
                ):
                    tar.extractall(tmp, filter="data")
                done(job, summary)
    finally:
        if started_here:
            ray.shutdown()


BACKENDS = {"local": run_local, "ray": run_ray}
"""``--backend`` name → the function that runs jobs."""
