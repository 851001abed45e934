"""Bad and hostile input through the command line (issue 13): exit 2, one line on stderr
naming the file, the key and the reason, nothing written, nothing the user had changed."""

from __future__ import annotations

import json
from pathlib import Path

from dcpp_sumo import runner, runs
from dcpp_sumo.cli import main

REPO = Path(__file__).resolve().parents[1]
SMALL = REPO / "scenarios" / "two_way_single.toml"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    return lines[0]


# --- item 2: --force never replaces a complete run with a failed one ------------------------


def fake_simulation(status: str):
    def simulate(scenario, strategy, folder, command=()):
        folder.mkdir(parents=True, exist_ok=True)
        summary = {"schema": 1, "status": status, "strategy": strategy, "error": "boom"}
        runs.write_summary(folder, summary)
        return summary

    return simulate


def test_force_keeps_a_complete_run_and_writes_the_failed_one_beside(capsys, tmp_path, monkeypatch):
    out = tmp_path / "run"
    monkeypatch.setattr(runner, "simulate_in_process", fake_simulation("ok"))
    assert run(capsys, "run", SMALL, "--strategy", "baseline", "--out", out)[0] == 0
    monkeypatch.setattr(runner, "simulate_in_process", fake_simulation("failed"))
    code, _, err = run(capsys, "run", SMALL, "--strategy", "baseline", "--out", out, "--force")
    assert code == 3
    line = one_line(err)
    assert str(out) in line and "kept" in line and f"{out.name}.failed" in line
    assert runs.read_summary(out)["status"] == "ok"
    assert runs.read_summary(tmp_path / "run.failed")["status"] == "failed"


def test_force_replaces_a_failed_run_with_a_failed_one(capsys, tmp_path, monkeypatch):
    out = tmp_path / "run"
    monkeypatch.setattr(runner, "simulate_in_process", fake_simulation("failed"))
    assert run(capsys, "run", SMALL, "--strategy", "baseline", "--out", out)[0] == 3
    code, _, err = run(capsys, "run", SMALL, "--strategy", "baseline", "--out", out, "--force")
    assert code == 3 and "kept" not in one_line(err)
    assert not (tmp_path / "run.failed").exists()


def test_force_keeps_complete_paired_runs(capsys, tmp_path, monkeypatch):
    out = tmp_path / "paired"
    argv = ["run", SMALL, "--strategy", "baseline", "--strategy", "wait", "--out", out]
    monkeypatch.setattr(runner, "paired_differences", lambda folder, strategies: {
        "baseline": None,
        "strategies": {s: {"status": runs.read_summary(folder / s)["status"]}
                       for s in strategies},
    })  # fmt: skip
    monkeypatch.setattr(runner, "simulate_in_process", fake_simulation("ok"))
    assert run(capsys, *argv)[0] == 0
    monkeypatch.setattr(runner, "simulate_in_process", fake_simulation("failed"))
    code, _, err = run(capsys, *argv, "--force")
    assert code == 3 and "kept" in one_line(err)
    paired = json.loads((out / runs.PAIRED).read_text())
    assert {e["status"] for e in paired["strategies"].values()} == {"ok"}
    assert (tmp_path / "paired.failed" / runs.PAIRED).is_file()
