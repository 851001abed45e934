"""benchmarks/bench_noise_floor.py's input checks: a wrong ``--extra-edge`` or ``--sweep`` is
refused with one line and exit code 2 before anything is simulated."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tests.conftest import ROOT, SHARED_NETWORKS

SCRIPT = ROOT / "benchmarks" / "bench_noise_floor.py"


def _run(*args: str, out) -> subprocess.CompletedProcess:
    argv = [sys.executable, str(SCRIPT), *args, "--seeds", "1", "--out", str(out)]
    return subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=120,
                          check=False)  # fmt: skip


def _refused(proc: subprocess.CompletedProcess, *words: str) -> None:
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for word in words:
        assert word in lines[0]


def test_an_edge_that_is_not_in_the_sweeps_net_is_refused_in_one_line(tmp_path):
    proc = _run("--extra-edge", "no_such_edge", out=tmp_path / "runs")
    _refused(proc, "--extra-edge", "no_such_edge", "networks/grid_town/net.net.xml")
    assert not (tmp_path / "runs").exists()  # nothing written, nothing simulated


def test_the_edge_is_checked_against_the_given_sweeps_net(tmp_path):
    """A grid_town edge is no edge of Bologna Pasubio (the real city's net beside the repo)."""
    if not (SHARED_NETWORKS / "bologna" / "pasubio").is_dir():
        pytest.skip("the shared Bologna net is not there")
    sweep = str(ROOT / "sweeps" / "bologna_pasubio_city.toml")
    proc = _run("--sweep", sweep, "--extra-edge", "A0A1", out=tmp_path / "runs")
    _refused(proc, "'A0A1'", "networks/bologna/pasubio/pasubio_buslanes.net.xml")
    fit_on = ["--fit-on", str(tmp_path / "fit"), "1", "2", "not_an_edge"]
    proc = _run("--sweep", sweep, "--extra-edge", "6", *fit_on, out=tmp_path / "runs")
    _refused(proc, "'not_an_edge'")


def test_a_missing_sweep_file_is_refused_in_one_line(tmp_path):
    proc = _run("--sweep", str(tmp_path / "none.toml"), out=tmp_path / "runs")
    _refused(proc, "none.toml")
