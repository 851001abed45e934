"""The run package's global state: a Ctrl-C ends with its command; the cache is found when used."""

from __future__ import annotations

from pathlib import Path

from dcpp_sumo import resources
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import paired as paired_runs
from dcpp_sumo.run import process, setup
from dcpp_sumo.study import scenario as sc
from tests.conftest import ROOT


def test_a_new_paired_command_forgets_an_earlier_cancel(monkeypatch, tmp_path):
    seen = []

    def simulate(scenario, strategy, folder, command=(), watch=None):
        seen.append(process.CANCELLED.is_set())
        folder.mkdir(parents=True, exist_ok=True)
        summary = {"schema": 1, "status": "failed", "strategy": strategy, "error": "x"}
        runs.write_summary(folder, summary)
        return summary

    monkeypatch.setattr(process, "simulate_in_process", simulate)
    scenario = sc.load_scenario(ROOT / "scenarios" / "two_way_single.toml").with_overrides(
        strategies=["baseline"]
    )
    process.cancel_all()  # a Ctrl-C of an earlier command in this interpreter
    assert process.CANCELLED.is_set()
    paired_runs.run_paired(scenario, tmp_path / "paired")
    assert seen == [False]


def test_a_new_sweep_forgets_an_earlier_cancel(monkeypatch, tmp_path):
    from dcpp_sumo.sweep import execute

    def stop(*args, **kwargs):
        assert not process.CANCELLED.is_set()
        raise RuntimeError("checked")

    monkeypatch.setattr(execute, "expand", stop)
    process.cancel_all()
    try:
        execute.run_sweep(object(), tmp_path / "sweep")
    except RuntimeError as exc:
        assert str(exc) == "checked"
    assert not process.CANCELLED.is_set()


def test_the_cache_root_is_read_when_used(monkeypatch, tmp_path):
    monkeypatch.setenv("DCPP_SUMO_CACHE", str(tmp_path / "elsewhere"))
    assert setup.cache_root() == tmp_path / "elsewhere"
    assert setup.prepared_cache() == tmp_path / "elsewhere" / "prepared"
    assert setup.demand_cache() == tmp_path / "elsewhere" / "demand"
    assert resources.segment_cache() == tmp_path / "elsewhere" / "segments"
    assert resources.profile_cache() == tmp_path / "elsewhere" / "graphs"
    monkeypatch.delenv("DCPP_SUMO_CACHE")
    assert setup.cache_root() == Path.home() / ".cache" / "dcpp_sumo"
