"""The bundled smoke sweep in real SUMO: local and Ray backends, resuming after SIGKILL and
SIGINT, runs.parquet against the run folders."""

from __future__ import annotations

import contextlib
import os
import re
import select
import signal
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from dcpp_sumo.run import folder as runs
from dcpp_sumo.sweep import execute, spec
from tests.conftest import ROOT
from tests.gate import HANG_GUARD, gate, held, open_for_good

pytestmark = pytest.mark.slow
SMOKE = ROOT / "sweeps" / "smoke.toml"


@pytest.fixture
def smoke(smoke_sweep):
    return smoke_sweep


def summaries(out):
    return {
        d.name: runs.without_timings(runs.read_summary(d))
        for d in (out / execute.RUNS_DIR).iterdir()
        if not d.name.startswith(".")
    }


def test_smoke_sweep_runs_every_run_once(smoke):
    sweep, out, outcome = smoke
    specs = spec.expand(sweep)
    assert len(specs) <= 8 and outcome.failed == 0 and not outcome.interrupted
    assert sum(outcome.statuses.values()) == len(spec.unique_runs(specs))
    assert set(summaries(out)) == {s.id for s in specs}
    table = pd.read_parquet(out / execute.TABLE)
    assert len(table) == len(specs)
    assert {"run_id", "strategy", "placement.lane", "simulation.seed", "status",
            "traffic.time_loss_s", "ego.resolution_s", "vs_baseline.time_loss_diff_s"} <= set(
        table.columns)  # fmt: skip
    for row in table.to_dict("records"):  # the table is what the run folders say
        summary = runs.read_summary(out / execute.RUNS_DIR / row["run_id"])
        assert (row["status"], row["strategy"]) == (summary["status"], summary["strategy"])
        assert row["traffic.time_loss_s"] == summary["traffic"]["time_loss_s"]
        assert row["traffic.collisions"] == summary["traffic"]["collisions"]
        assert (row["replicate"], row["seed"]) == (0, summary["seed"])  # no replicates


def test_running_again_skips_complete_runs(smoke):
    sweep, out, _ = smoke
    before = {d.name: (d / runs.SUMMARY).stat().st_mtime_ns for d in (out / "runs").iterdir()}
    outcome = execute.run_sweep(sweep, out, workers=2)
    assert sum(outcome.statuses.values()) == 0 and outcome.skipped == len(before)
    after = {d.name: (d / runs.SUMMARY).stat().st_mtime_ns for d in (out / "runs").iterdir()}
    assert after == before


def test_ray_backend_gives_the_same_summaries(smoke, tmp_path):
    sweep, out, _ = smoke
    outcome = execute.run_sweep(sweep, tmp_path / "ray", backend="ray", workers=2)
    assert outcome.failed == 0
    assert summaries(tmp_path / "ray") == summaries(out)


def start_sweep(out, env):
    """The sweep command in its own process, its runs waiting at the gate of ``env``."""
    return subprocess.Popen(
        [sys.executable, "-m", "dcpp_sumo.cli", "sweep", str(SMOKE), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env=dict(os.environ, **env),
    )


def complete(out):
    folder = out / execute.RUNS_DIR
    if not folder.exists():
        return []
    return [d for d in folder.iterdir() if not d.name.startswith(".") and runs.is_complete(d)]


def first_done(proc) -> list[str]:
    """Read the sweep's log until it reports its first finished run (its folder is in place
    by then); the lines read."""
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if re.match(r"sweep: \d+/\d+ done", line):
            return lines
    raise AssertionError("the sweep ended before a run finished: " + "".join(lines))


def one_run_done_and_the_next_held(proc, fifo):
    """Let the runs standing at the gate go on, wait until one has finished, and enter once the
    next run stands at the gate (it waits there until the block ends)."""
    with held(fifo):
        pass  # the runs at the gate now go on
    first_done(proc)
    return held(fifo)


def descendants(pid: int) -> set[int]:
    """The processes below ``pid`` (from /proc), now."""
    found, todo = set(), [pid]
    while todo:
        for task in Path(f"/proc/{todo.pop()}/task").glob("*"):
            with contextlib.suppress(OSError):
                for child in (task / "children").read_text().split():
                    if int(child) not in found:
                        found.add(int(child))
                        todo.append(int(child))
    return found


def wait_gone(pids) -> None:
    """Return once every process of ``pids`` has exited (a pidfd becomes readable then)."""
    for pid in pids:
        try:
            fd = os.pidfd_open(pid)
        except ProcessLookupError:
            continue
        try:
            ready, _, _ = select.select([fd], [], [], HANG_GUARD)
            assert ready, f"process {pid} still runs"
        finally:
            os.close(fd)


def test_sigkill_midway_then_resume_finishes_every_run_exactly_once(smoke, tmp_path):
    sweep, reference, _ = smoke
    total = len(spec.unique_runs(spec.expand(sweep)))
    out = tmp_path / "killed"
    fifo, env = gate(tmp_path, 50.0)
    proc = start_sweep(out, env)
    with one_run_done_and_the_next_held(proc, fifo):
        children = descendants(proc.pid)
        proc.send_signal(signal.SIGKILL)
        proc.wait(HANG_GUARD)
    # the kernel kills the orphaned runs (PR_SET_PDEATHSIG): wait for them, not for a while
    wait_gone(children)
    done_before = {d.name: (d / runs.SUMMARY).stat().st_mtime_ns for d in complete(out)}
    assert 1 <= len(done_before) < total
    outcome = execute.run_sweep(sweep, out, workers=2)
    assert outcome.skipped == len(done_before)
    assert sum(outcome.statuses.values()) == total - len(done_before)
    for name, mtime in done_before.items():  # not simulated a second time
        assert (out / "runs" / name / runs.SUMMARY).stat().st_mtime_ns == mtime
    assert not list((out / "runs").glob(".*"))  # no temporary folder left
    assert summaries(out) == summaries(reference)


def test_sigint_stops_after_the_running_runs(tmp_path):
    out = tmp_path / "interrupted"
    fifo, env = gate(tmp_path, 50.0)
    proc = start_sweep(out, env)
    with one_run_done_and_the_next_held(proc, fifo):
        os.kill(proc.pid, signal.SIGINT)
        open_for_good(fifo)  # the running runs finish (also one started before the signal)
    _, err = proc.communicate(timeout=HANG_GUARD)
    assert proc.returncode == 130, err
    assert "stopping after the running runs" in err
    assert len(complete(out)) < len(spec.unique_runs(spec.expand(spec.load_sweep(SMOKE))))
    assert not list((out / "runs").glob(".*"))
