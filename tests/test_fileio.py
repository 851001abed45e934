"""Atomic folders: one writer at a time, the old folder kept until the new one is complete."""

from __future__ import annotations

import json
import multiprocessing
import os

import pytest

from dcpp_sumo.errors import InputError
from dcpp_sumo.fileio import atomic_dir, read_input_bytes
from dcpp_sumo.report import data


def _hold(path: str, started, release) -> None:
    with atomic_dir(path) as tmp:
        (tmp / "who").write_text("first")
        started.set()
        release.wait(30)


def test_a_second_writer_of_the_same_folder_fails_at_once(tmp_path):
    out = tmp_path / "run"
    ctx = multiprocessing.get_context("spawn")
    started, release = ctx.Event(), ctx.Event()
    first = ctx.Process(target=_hold, args=(str(out), started, release))
    first.start()
    try:
        assert started.wait(30)
        with pytest.raises(InputError, match="is being written by another run"), atomic_dir(out):
            pass
    finally:
        release.set()
        first.join(30)
    assert first.exitcode == 0
    assert (out / "who").read_text() == "first"  # the first result survives
    assert not list(tmp_path.glob(".run*"))  # no lock file or temporary folder left


def test_the_lock_is_free_again_after_a_failure(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(RuntimeError), atomic_dir(out):
        raise RuntimeError("boom")
    assert not out.exists()
    with atomic_dir(out) as tmp:
        (tmp / "x").write_text("1")
    assert (out / "x").read_text() == "1"


def test_a_failed_replacement_keeps_the_complete_folder(tmp_path):
    out = tmp_path / "run"
    with atomic_dir(out) as tmp:
        (tmp / "status").write_text("complete")

    def failed(folder):
        return (folder / "status").read_text() == "failed"

    with atomic_dir(out, replace=True, keep_old_if=failed) as tmp:
        (tmp / "status").write_text("failed")
    assert (out / "status").read_text() == "complete"
    assert (tmp_path / "run.failed" / "status").read_text() == "failed"
    with atomic_dir(out, replace=True, keep_old_if=failed) as tmp:
        (tmp / "status").write_text("complete again")
    assert (out / "status").read_text() == "complete again"


@pytest.mark.parametrize("special", ["/dev/zero", "/dev/null", "."])
def test_inputs_are_regular_files(tmp_path, special):
    path = tmp_path if special == "." else special
    with pytest.raises(InputError, match="expected a file"):
        read_input_bytes(path)


def test_inputs_are_bounded(tmp_path):
    big = tmp_path / "big"
    big.write_bytes(b"x" * 1001)
    with pytest.raises(InputError, match="larger than"):
        read_input_bytes(big, limit=1000)
    assert read_input_bytes(big, limit=1001) == b"x" * 1001


@pytest.mark.parametrize("key", ["../outside", "/etc", "..", "a/b"])
def test_report_stays_inside_a_paired_folder(tmp_path, key):
    (tmp_path / "outside").mkdir()
    paired = tmp_path / "paired"
    paired.mkdir()
    (paired / "paired.json").write_text(json.dumps({"strategies": {key: {}}}))
    with pytest.raises(InputError, match="is not a folder inside"):
        data.discover(paired)


def test_report_does_not_follow_a_link_out_of_the_folder(tmp_path):
    (tmp_path / "outside").mkdir()
    paired = tmp_path / "paired"
    paired.mkdir()
    os.symlink(tmp_path / "outside", paired / "wait")
    (paired / "paired.json").write_text(json.dumps({"strategies": {"wait": {}}}))
    with pytest.raises(InputError, match="is not a folder inside"):
        data.discover(paired)


def test_a_failed_write_leaves_no_new_folders(tmp_path):
    from dcpp_sumo.fileio import atomic_path

    target = tmp_path / "a" / "b" / "out.json"
    with pytest.raises(RuntimeError), atomic_path(target):
        raise RuntimeError("boom")
    assert not (tmp_path / "a").exists()
    with atomic_path(target) as tmp:
        tmp.write_text("{}")
    assert target.read_text() == "{}"


def test_stale_temporary_folders_of_killed_writers_are_removed(tmp_path):
    stale = tmp_path / ".run.abc12345.tmp"  # as tempfile.mkdtemp names them
    stale.mkdir()
    (stale / "partial").write_text("x")
    other = tmp_path / ".runs.def.tmp"  # another target's: not touched
    other.mkdir()
    with atomic_dir(tmp_path / "run") as tmp:
        (tmp / "x").write_text("1")
    assert not stale.exists() and other.exists()


def test_markdown_cells_are_escaped():
    from dcpp_sumo.report.document import md_escape

    assert md_escape("a|b*c_d[e]<f>`g\\") == "a\\|b\\*c\\_d\\[e\\]\\<f\\>\\`g\\\\"
    assert md_escape("lane 34[1][1]_0") == "lane 34\\[1\\]\\[1\\]\\_0"
