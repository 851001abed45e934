"""Output folders never lose a complete result (issue 21, items 1-5, 12, 15, 16): a writer
removes only its own temporary names; ``--force`` replaces only a folder dcpp-sumo wrote, of
the same kind, that is no input; a swap killed at any step is completed or undone by the next
command; bad output locations are refused in one line before SUMO starts."""

from __future__ import annotations

import errno
import json
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from dcpp_sumo.errors import InputError
from dcpp_sumo.fileio import (
    FAULT_ENV,
    MARKER,
    SWAP_STEPS,
    atomic_dir,
    recover,
    recover_within,
)
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import paired as paired_runs
from dcpp_sumo.run import process
from dcpp_sumo.sweep import backends
from tests.test_bad_input import (
    REPO,
    SMALL,
    assert_bad_input,
    fake_paired,
    fake_run,
    fake_simulation,
    one_line,
    run,
    scenario_file,
    snapshot,
)

CLI = [sys.executable, "-m", "dcpp_sumo.cli"]
SHORT = (("end = 1200.0", "end = 150.0"), ("end = 1200 }", "end = 150 }"))
"""Edits of the bundled scenario for a short real run (150 s simulated)."""


def never_simulate(*args, **kwargs):
    raise AssertionError("the simulation started although the output location is bad")


def no_simulation(monkeypatch) -> None:
    """Every way a command simulates fails the test."""
    monkeypatch.setattr(process, "simulate_in_process", never_simulate)
    monkeypatch.setattr(backends, "simulate_document", never_simulate)


@pytest.fixture
def fake_paired_differences(monkeypatch):
    """paired.json from the subfolders' summaries (the fake runs have no tripinfo)."""
    monkeypatch.setattr(paired_runs, "paired_differences", lambda folder, strategies: {
        "baseline": None,
        "strategies": {s: {"status": runs.read_summary(folder / s)["status"]}
                       for s in strategies},
    })  # fmt: skip


# --- item 1: a writer removes only its own temporary folders ---------------------------------


def _hold(path: str, started, release) -> None:
    with atomic_dir(path) as tmp:
        (tmp / "who").write_text("the longer name")
        started.set()
        release.wait(30)


def test_a_run_keeps_the_temporary_folder_of_a_run_with_a_longer_name(tmp_path):
    """``run --out exp`` while ``run --out exp.v2`` is being written: both complete."""
    ctx = multiprocessing.get_context("spawn")
    started, release = ctx.Event(), ctx.Event()
    other = ctx.Process(target=_hold, args=(str(tmp_path / "exp.v2"), started, release))
    other.start()
    try:
        assert started.wait(60)
        with atomic_dir(tmp_path / "exp") as tmp:
            (tmp / "who").write_text("exp")
    finally:
        release.set()
        other.join(60)
    assert other.exitcode == 0
    assert (tmp_path / "exp.v2" / "who").read_text() == "the longer name"
    assert (tmp_path / "exp" / "who").read_text() == "exp"


# --- item 2: --force judges the old folder by its own kind ----------------------------------


PAIRED_ARGV = ["--strategy", "baseline", "--strategy", "wait"]
SINGLE_ARGV = ["--strategy", "baseline"]


@pytest.mark.parametrize(("first", "second"), [(PAIRED_ARGV, SINGLE_ARGV),
                                               (SINGLE_ARGV, PAIRED_ARGV)])  # fmt: skip
def test_a_failed_run_of_the_other_kind_keeps_the_complete_one(
    capsys, tmp_path, monkeypatch, fake_paired_differences, first, second
):
    out = tmp_path / "exp"
    monkeypatch.setattr(process, "simulate_in_process", fake_simulation("ok"))
    assert run(capsys, "run", SMALL, *first, "--out", out)[0] == 0
    before = snapshot(out)
    monkeypatch.setattr(process, "simulate_in_process", fake_simulation("failed"))
    code, _, err = run(capsys, "run", SMALL, *second, "--out", out, "--force")
    assert code == 3 and "kept" in one_line(err), err
    assert snapshot(out) == before
    failed = tmp_path / "exp.failed"
    assert (failed / (runs.PAIRED if second is PAIRED_ARGV else runs.SUMMARY)).is_file()


# --- item 3: --force replaces only a folder dcpp-sumo wrote, of the same kind, no input ------


def test_report_force_onto_its_own_input_is_refused(capsys, tmp_path):
    folder = fake_paired(tmp_path)
    argv = ["report", folder, "--out", folder, "--force"]
    assert_bad_input(capsys, tmp_path, argv, folder, "--out")


def test_report_force_onto_the_parent_of_its_input_is_refused(capsys, tmp_path):
    fake_run(tmp_path / "runs" / "K", "baseline")
    fake_run(tmp_path / "runs" / "L", "baseline")
    argv = ["report", tmp_path / "runs" / "K", "--out", tmp_path / "runs", "--force"]
    assert_bad_input(capsys, tmp_path, argv, tmp_path / "runs", "--out")


def test_run_force_onto_a_sweep_folder_is_refused(capsys, tmp_path, monkeypatch):
    sweep = tmp_path / "sweep"
    fake_run(sweep / "runs" / "abc", "baseline")
    (sweep / "sweep.json").write_text(json.dumps({"schema": 1, "sweep_id": "x"}))
    monkeypatch.setattr(process, "simulate_in_process", never_simulate)
    argv = ["run", SMALL, "--strategy", "baseline", "--out", sweep, "--force"]
    line = assert_bad_input(capsys, tmp_path, argv, sweep, "--force")
    assert "sweep" in line


def test_force_onto_a_folder_of_user_files_is_refused(capsys, tmp_path, monkeypatch):
    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "chapter1.tex").write_text("months of work\n")
    monkeypatch.setattr(process, "simulate_in_process", never_simulate)
    argv = ["run", SMALL, "--strategy", "baseline", "--out", mine, "--force"]
    assert_bad_input(capsys, tmp_path, argv, mine, "not written by dcpp-sumo")
    runs_dir = fake_paired(tmp_path)
    argv = ["report", runs_dir, "--out", mine, "--force"]
    assert_bad_input(capsys, tmp_path, argv, mine, "not written by dcpp-sumo")


def test_force_onto_a_run_folder_holding_a_user_file_is_refused(capsys, tmp_path, monkeypatch):
    out = tmp_path / "exp"
    monkeypatch.setattr(process, "simulate_in_process", fake_simulation("ok"))
    assert run(capsys, "run", SMALL, "--strategy", "baseline", "--out", out)[0] == 0
    (out / "notes.txt").write_text("what I saw in this run\n")
    monkeypatch.setattr(process, "simulate_in_process", never_simulate)
    argv = ["run", SMALL, "--strategy", "baseline", "--out", out, "--force"]
    assert_bad_input(capsys, tmp_path, argv, out, "notes.txt")


def test_force_onto_a_run_folder_holding_an_input_is_refused(capsys, tmp_path, monkeypatch):
    """A failed run's ``inputs/`` holds copies of the net: a scenario reading one of them
    cannot replace that folder."""
    out = tmp_path / "exp"
    net = REPO / "networks" / "two_way_single" / "net.net.xml"

    def with_inputs(scenario, strategy, folder, command=(), watch=None):
        summary = fake_simulation("ok")(scenario, strategy, folder, command, watch)
        (folder / runs.INPUTS).mkdir()
        shutil.copyfile(net, folder / runs.INPUTS / net.name)
        return summary

    monkeypatch.setattr(process, "simulate_in_process", with_inputs)
    assert run(capsys, "run", SMALL, "--strategy", "baseline", "--out", out)[0] == 0
    copy = out / runs.INPUTS / net.name
    scenario = scenario_file(tmp_path, (f'"{net}"', f'"{copy}"'))
    monkeypatch.setattr(process, "simulate_in_process", never_simulate)
    argv = ["run", scenario, "--strategy", "baseline", "--out", out, "--force"]
    assert_bad_input(capsys, tmp_path, argv, out, "input", copy)


def test_force_onto_the_current_folder_is_refused(capsys, tmp_path, monkeypatch):
    out = tmp_path / "exp"
    monkeypatch.setattr(process, "simulate_in_process", fake_simulation("ok"))
    assert run(capsys, "run", SMALL, "--strategy", "baseline", "--out", out)[0] == 0
    monkeypatch.chdir(out)
    monkeypatch.setattr(process, "simulate_in_process", never_simulate)
    argv = ["run", SMALL, "--strategy", "baseline", "--out", out, "--force"]
    assert_bad_input(capsys, tmp_path, argv, out, "current folder")


def test_force_replaces_a_report_with_a_report(capsys, tmp_path):
    """The positive side: what dcpp-sumo wrote, of the same kind, is replaced."""
    folder = fake_paired(tmp_path)
    out = tmp_path / "report"
    assert run(capsys, "report", folder, "--out", out, "--format", "md")[0] == 0
    assert not (out / "report.html").exists()
    code, _, err = run(capsys, "report", folder, "--out", out, "--format", "html", "--force")
    assert code == 0, err
    assert (out / "report.html").is_file() and not (out / "report.md").exists()
    code, _, err = run(capsys, "run", SMALL, "--out", out, "--force")
    assert code == 2 and "report" in one_line(err)


def test_force_replaces_a_run_folder_written_before_markers(capsys, tmp_path, monkeypatch):
    out = fake_run(tmp_path / "exp", "baseline")  # as dcpp-sumo wrote them: no marker
    monkeypatch.setattr(process, "simulate_in_process", fake_simulation("ok"))
    code, _, err = run(capsys, "run", SMALL, "--strategy", "baseline", "--out", out, "--force")
    assert code == 0, err
    assert json.loads((out / MARKER).read_text())["kind"] == "run"
    assert not (out / runs.TRIPINFO).exists()  # the old run's files are gone


def test_sweep_force_takes_over_only_a_sweep_folder(capsys, tmp_path, monkeypatch):
    no_simulation(monkeypatch)
    monkeypatch.setattr(process, "simulate_in_process", fake_simulation("ok"))
    out = tmp_path / "exp"
    assert run(capsys, "run", SMALL, "--strategy", "baseline", "--out", out)[0] == 0
    no_simulation(monkeypatch)
    argv = ["sweep", REPO / "sweeps" / "smoke.toml", "--out", out, "--force"]
    assert_bad_input(capsys, tmp_path, argv, out, "holds a run", "another sweep")
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "data.csv").write_text("1,2\n")
    argv = ["sweep", REPO / "sweeps" / "smoke.toml", "--out", mine, "--force"]
    assert_bad_input(capsys, tmp_path, argv, mine, "not a sweep")


def test_a_file_system_error_met_later_is_one_line(capsys, tmp_path, monkeypatch):
    from dcpp_sumo.report import document

    def full(path, *args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(document, "write_md", full)
    folder = fake_paired(tmp_path)
    argv = ["report", folder, "--out", tmp_path / "report", "--format", "md"]
    assert_bad_input(capsys, tmp_path, argv, "report.md", "no space left on device")


@pytest.mark.parametrize(
    "argv",
    [
        ["network", "prepare", "{net}", "-o", "{net}", "--force"],
        ["network", "plot", "{net}", "--out", "{net}", "--force"],
        ["network", "plot", "{net}", "--odd", "{odd}", "--out", "{odd}", "--force"],
        ["plan", "--net", "{net}", "--odd", "{odd}", "--ego", "E0_0:10", "--obstacle",
         "E0_0:30", "--out", "{odd}", "--force"],
    ],
)  # fmt: skip
def test_force_never_replaces_an_input_file(capsys, tmp_path, argv):
    net, odd = tmp_path / "net.net.xml", tmp_path / "profile.toml"
    shutil.copyfile(REPO / "tests" / "data" / "tiny.net.xml", net)
    shutil.copyfile(REPO / "odd_profiles" / "paper.toml", odd)
    argv = [a.format(net=net, odd=odd) for a in argv]
    target = Path(argv[argv.index("--force") - 1])
    assert_bad_input(capsys, tmp_path, argv, target, "is an input")


# --- item 4: a swap killed at any step is completed or undone by the next command -----------

SWAP_SCRIPT = """
import sys
from pathlib import Path
from dcpp_sumo.fileio import atomic_dir
with atomic_dir(Path(sys.argv[1]), replace=True) as tmp:
    (tmp / "run").write_text(sys.argv[2])
"""
STEPS = list(SWAP_STEPS)  # before-first-rename, after-commit, between-renames, before-cleanup
DONE = {"before-first-rename": False, "after-commit": True, "between-renames": True,
        "before-cleanup": True}  # fmt: skip
"""Whether the new folder had been committed when the process was killed at each step."""


def _swap_killed_at(out: Path, content: str, step: str) -> None:
    env = {**os.environ, FAULT_ENV: step, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([*CLI[:1], "-c", SWAP_SCRIPT, str(out), content], env=env,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == -signal.SIGKILL, proc.stderr


@pytest.mark.parametrize("step", STEPS)
def test_a_swap_killed_at_any_step_is_finished_by_the_next_writer(tmp_path, step):
    out = tmp_path / "exp"
    with atomic_dir(out) as tmp:
        (tmp / "run").write_text("old")
    _swap_killed_at(out, "new", step)
    with atomic_dir(out, replace=True) as tmp:  # the next command
        assert (out / "run").read_text() == ("new" if DONE[step] else "old")
        (tmp / "run").write_text("newer")
    assert (out / "run").read_text() == "newer"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exp"]


@pytest.mark.parametrize("step", STEPS)
def test_a_swap_killed_at_any_step_is_finished_by_a_reader(tmp_path, step):
    out = tmp_path / "exp"
    with atomic_dir(out) as tmp:
        (tmp / "run").write_text("old")
    _swap_killed_at(out, "new", step)
    recover(out)
    assert (out / "run").read_text() == ("new" if DONE[step] else "old")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exp"]


def test_what_a_swap_of_an_earlier_version_left_is_put_back(tmp_path):
    """Killed between its two renames, an earlier version left the old run only as
    ``.NAME.old`` and the new one in a temporary folder: the old complete run comes back."""
    old = tmp_path / ".exp.old"
    old.mkdir()
    (old / "run").write_text("old")
    (tmp_path / ".exp.abcd1234.tmp").mkdir()
    recover(tmp_path / "exp")
    assert (tmp_path / "exp" / "run").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exp"]


def test_a_sweep_finishes_the_interrupted_swaps_of_its_runs(tmp_path):
    runs_dir = tmp_path / "runs"
    for name, step in (("a", "between-renames"), ("b", "after-commit"), ("c", None)):
        with atomic_dir(runs_dir / name) as tmp:
            (tmp / "run").write_text("old")
        if step:
            _swap_killed_at(runs_dir / name, "new", step)
    (runs_dir / ".d.abcd1234.tmp").mkdir()  # a run killed before its first rename
    recover_within(runs_dir)
    assert {p.name: (p / "run").read_text() for p in runs_dir.iterdir()} == {
        "a": "new",
        "b": "new",
        "c": "old",
    }


@pytest.fixture(scope="module")
def complete_paired(tmp_path_factory) -> tuple[Path, list[str]]:
    """Paired runs (baseline, wait; seed 1) of a short scenario in real SUMO, made once, and
    the command that made them (without ``--out``)."""
    root = tmp_path_factory.mktemp("paired")
    argv = [*CLI, "run", str(scenario_file(root, *SHORT)), *PAIRED_ARGV, "--workers", "2"]
    first = subprocess.run([*argv, "--out", str(root / "exp"), "--seed", "1"],
                           capture_output=True, text=True, timeout=300)  # fmt: skip
    assert first.returncode == 0, first.stderr
    return root / "exp", argv


@pytest.mark.slow
@pytest.mark.parametrize("step", ["before-first-rename", "between-renames"])  # all: above
def test_run_force_killed_during_the_swap_leaves_a_complete_run(tmp_path, complete_paired, step):
    """Real ``dcpp-sumo run --force`` of paired runs in real SUMO, killed at each step of its
    swap; the next command (a report of the runs) finds the old complete runs or the new ones."""
    made, argv = complete_paired
    out = tmp_path / "exp"
    shutil.copytree(made, out, symlinks=True)
    env = {**os.environ, FAULT_ENV: step}
    killed = subprocess.run([*argv, "--out", str(out), "--seed", "2", "--force"], env=env,
                            capture_output=True, text=True, timeout=300)  # fmt: skip
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    reading = [*CLI, "report", str(out), "--out", str(tmp_path / "rep"), "--format", "md"]
    report = subprocess.run(reading, capture_output=True, text=True, timeout=300)
    assert report.returncode == 0, report.stderr
    assert runs.read_summary(out / "baseline")["seed"] == (2 if DONE[step] else 1)
    assert runs.run_ok(out)
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".exp")) == []


# --- item 5: a dangling symbolic link as --out ----------------------------------------------


@pytest.mark.parametrize("command", ["run", "sweep", "report"])
def test_a_dangling_link_as_out_is_refused_before_anything_runs(capsys, tmp_path, monkeypatch,
                                                                command):  # fmt: skip
    link = tmp_path / "out"
    link.symlink_to(tmp_path / "nowhere")
    no_simulation(monkeypatch)
    source = {"run": SMALL, "sweep": REPO / "sweeps" / "smoke.toml",
              "report": fake_paired(tmp_path)}[command]  # fmt: skip
    argv = [command, source, "--out", link]
    assert_bad_input(capsys, tmp_path, argv, link, "--out", "symbolic link")
    assert not (tmp_path / "nowhere").exists()


# --- item 12: names and paths too long, read-only file systems -------------------------------


def _argv(command: str, out: Path, tmp_path: Path) -> list:
    if command == "convert":
        return ["network", "convert", REPO / "tests" / "data" / "tiny.net.xml", "-o", out]
    source = {"run": SMALL, "sweep": REPO / "sweeps" / "smoke.toml",
              "report": tmp_path / "paired"}[command]  # fmt: skip
    return [command, source, "--out", out]


@pytest.mark.parametrize("command", ["run", "sweep", "report", "convert"])
@pytest.mark.parametrize(("length", "reason"), [(242, "name too long"), (255, "name too long"),
                                                (256, "name too long")])  # fmt: skip
def test_a_name_too_long_is_refused_in_one_line(capsys, tmp_path, monkeypatch, command, length,
                                               reason):  # fmt: skip
    fake_paired(tmp_path)
    no_simulation(monkeypatch)
    out = tmp_path / ("x" * length)
    argv = _argv(command, out, tmp_path)
    assert_bad_input(capsys, tmp_path, argv, argv[-2], reason)


def test_a_name_of_241_bytes_is_fine(capsys, tmp_path, monkeypatch):
    fake_paired(tmp_path)
    out = tmp_path / ("x" * 241)
    code, _, err = run(capsys, *_argv("report", out, tmp_path), "--format", "md")
    assert code == 0, err


@pytest.mark.parametrize("command", ["run", "sweep", "report"])
def test_a_path_too_long_is_refused_in_one_line(capsys, tmp_path, monkeypatch, command):
    fake_paired(tmp_path)
    no_simulation(monkeypatch)
    out = tmp_path.joinpath(*["d" * 200] * 21, "out")
    assert len(os.fsencode(out)) > 4096
    assert_bad_input(capsys, tmp_path, _argv(command, out, tmp_path), "--out", "path too long")


def _read_only_mount(tmp_path: Path) -> list[str]:
    """A command prefix that runs its command with ``tmp_path/ro`` a read-only file system
    (a private mount namespace), or skip."""
    ro = tmp_path / "ro"
    ro.mkdir()
    prefix = ["unshare", "-m", "sh", "-c", f'mount -t tmpfs -o ro none "{ro}" && exec "$@"', "-"]
    try:
        probe = subprocess.run([*prefix, "touch", str(ro / "x")], capture_output=True, text=True,
                               timeout=30)  # fmt: skip
    except FileNotFoundError:
        pytest.skip("unshare is not installed: no read-only file system to try")
    if "Read-only file system" not in probe.stderr:
        pytest.skip(f"cannot mount a read-only file system here: {probe.stderr.strip()}")
    return prefix


@pytest.mark.parametrize("command", ["run", "sweep", "report"])
def test_a_read_only_file_system_is_refused_in_one_line(tmp_path, command):
    prefix = _read_only_mount(tmp_path)
    fake_paired(tmp_path)
    argv = [str(a) for a in _argv(command, tmp_path / "ro" / "out", tmp_path)]
    proc = subprocess.run([*prefix, *CLI, *argv], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    line = one_line(proc.stderr)
    assert str(tmp_path / "ro") in line and "read-only file system" in line


# --- item 15: the lock does not follow a planted link ---------------------------------------


def test_the_lock_does_not_follow_a_planted_link(capsys, tmp_path):
    folder = fake_paired(tmp_path)
    victim = tmp_path / "victim"
    out = tmp_path / "report"
    (tmp_path / ".report.lock").symlink_to(victim)
    argv = ["report", folder, "--out", out]
    assert_bad_input(capsys, tmp_path, argv, tmp_path / ".report.lock", "symbolic link")
    assert not victim.exists()
    with pytest.raises(InputError, match="symbolic link"), atomic_dir(out):
        pass
    assert not victim.exists() and not out.exists()


# --- item 16: a failed run's error line is its reason ---------------------------------------


@pytest.mark.slow
def test_the_error_of_a_failed_run_is_the_reason(tmp_path):
    """SUMO rejects a route file (its message spans lines, the last one is only where): the
    run's error names the file and the reason, not SUMO's last log line."""
    from dcpp_sumo.study.scenario import load_scenario

    routes = tmp_path / "bad.rou.xml"
    routes.write_text("<routes>\n</routes>\n<x/>\n")
    doc = load_scenario(SMALL).resolved()
    doc["simulation"]["end"] = doc["demand"]["random_trips"]["end"] = 150.0
    doc["demand"]["route_files"] = [str(routes)]
    summary = process.simulate_document(doc, str(SMALL), "baseline", tmp_path / "run")
    assert summary["status"] == "failed"
    error = summary["error"]
    assert str(routes) in error and "expected" in error, error
    assert not error.startswith("At line"), error
    assert "\n" not in error
    bad_type = tmp_path / "bad.add.xml"  # SUMO's exception says only "Process Error"
    bad_type.write_text('<additional><vType id="broken" accel="fast"/></additional>\n')
    doc["demand"]["route_files"] = []
    doc["network"]["additional"] = [*doc["network"]["additional"], str(bad_type)]
    summary = process.simulate_document(doc, str(SMALL), "baseline", tmp_path / "run2")
    assert "Invalid Car-Following-Model Attribute accel" in summary["error"], summary["error"]
