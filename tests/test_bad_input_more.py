"""The last inputs that crashed, hung or were silently ignored (issue 21, items 7 to 11, 13 and
14): exit 2 with one line naming the file, the key and the reason, before SUMO starts; a
damaged run folder skipped by ``report`` with one warning; markdown that carries no markup
from the runs."""

from __future__ import annotations

import itertools
import json
import os
import shutil
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pandas as pd
import pytest

from dcpp_sumo.study import scenario as sc
from tests.test_bad_input import REPO, assert_bad_input, one_line, scenario_file

FLEET = REPO / "scenarios" / "grid_town_fleet.toml"

PROCESS = """
[[obstacle_process]]
rate_per_h = {rate}
where = {where}
duration = {{ dist = "lognormal", median = 240.0, sigma = {sigma} }}
length = {length}
"""


def with_process(tmp_path: Path, *edits, rate=60.0, where='"single_lane_roads"', sigma=0.5,
                 length=5.0) -> Path:  # fmt: skip
    extra = PROCESS.format(rate=rate, where=where, sigma=sigma, length=length)
    return scenario_file(tmp_path, *edits, extra=extra)


def bad_run(capsys, tmp_path: Path, path: Path, *parts: str) -> str:
    return assert_bad_input(capsys, tmp_path, ["run", path, "--out", tmp_path / "out"], path,
                            *parts)  # fmt: skip


# --- item 7: obstacle processes validate in linear time, at the scale the docs state -------


def test_a_day_at_the_largest_rate_validates(tmp_path):
    text = FLEET.read_text().replace('"../', f'"{REPO}/')
    for old, new in (
        ("end = 900.0\nstep", "end = 86400.0\nstep"),
        ("rate_per_h = 120.0", "rate_per_h = 10000.0"),
    ):
        assert old in text, old
        text = text.replace(old, new)
    (tmp_path / "fleet.toml").write_text(text)
    scenario = sc.load_scenario(tmp_path / "fleet.toml")
    placed = [o for o in scenario.obstacles if o.process is not None]
    assert len(placed) > 5000  # every single-lane street of grid_town kept busy all day
    assert max(o.begin for o in placed) > 86000
    spans = defaultdict(list)  # no two obstacles on one lane at the same time
    for o in scenario.obstacles:
        spans[o.lane].append((o.begin, 86400.0 if o.end is None else o.end))
    for lane, items in spans.items():
        items.sort()
        for (_, stop), (begin, _) in itertools.pairwise(items):
            assert begin >= stop - 0.15, lane  # begin and duration are rounded to 0.1 s


def test_more_obstacles_than_the_supported_scale(capsys, tmp_path):
    path = with_process(tmp_path, ("end = 1200.0\nstep", "end = 1e9\nstep"), rate=1.0)
    bad_run(capsys, tmp_path, path, "obstacle_process[0].rate_per_h", "more than 250000")


# --- item 8: lognormal sigma is bounded, in scenarios and in sweeps -------------------------


@pytest.mark.parametrize(
    ("edit", "extra", "key"),
    [
        (("median = 8.0, sigma = 0.5", "median = 8.0, sigma = 1000"), "",
         "operator.response_time.sigma"),
        (None, '[link]\nlatency = { dist = "lognormal", median = 0.1, sigma = 1000 }\n',
         "link.latency.sigma"),
        (None, PROCESS.format(rate=60, where='"single_lane_roads"', sigma=1000, length=5),
         "obstacle_process[0].duration.sigma"),
    ],
)  # fmt: skip
def test_sigma_is_bounded(capsys, tmp_path, edit, extra, key):
    path = scenario_file(tmp_path, *([edit] if edit else []), extra=extra)
    bad_run(capsys, tmp_path, path, key, "must be <= 5")


def test_sweep_axis_of_sigma_is_bounded(capsys, tmp_path):
    base = scenario_file(tmp_path, extra='[link]\nlatency = { dist = "fixed", value = 0.1 }\n')
    sweep = tmp_path / "sweep.toml"
    sweep.write_text(
        f'scenario = "{base}"\nstrategies = ["baseline"]\n[grid]\n'
        '"link.latency" = [{ dist = "lognormal", median = 0.1, sigma = 0.5 },\n'
        '                  { dist = "lognormal", median = 0.1, sigma = 1e6 }]\n'
    )
    argv = ["sweep", sweep, "--dry-run"]  # fmt: skip
    assert_bad_input(capsys, tmp_path, argv, sweep, "grid.link.latency", "must be <= 5")


# --- item 9: a listed id equal to a generated one -------------------------------------------


@pytest.mark.parametrize(("edit", "key"), [
    (('id = "parked_car"', 'id = "proc0_0"'), "obstacle[0].id"),
    (("[ego]\n", '[ego]\nid = "proc0_1"\n'), "ego.id"),
])  # fmt: skip
def test_ids_of_process_obstacles_are_reserved(capsys, tmp_path, edit, key):
    bad_run(capsys, tmp_path, with_process(tmp_path, edit), key, "reserved")


# --- item 10: a process that can place nothing ----------------------------------------------


@pytest.mark.parametrize(("where", "length", "key", "reason"), [
    ("[]", 5.0, "obstacle_process[0].where", "empty"),
    ('[":E_0_0"]', 5.0, "obstacle_process[0].where", "no lane"),
    ('["E0_0"]', 5.0, "obstacle_process[0].where", "no lane"),  # the sidewalk
    ('"single_lane_roads"', 1e9, "obstacle_process[0].length", "m long"),
])  # fmt: skip
def test_process_matching_no_lane(capsys, tmp_path, where, length, key, reason):
    path = with_process(tmp_path, where=where, length=length)
    bad_run(capsys, tmp_path, path, key, reason)


# --- item 11: the simulation's times SUMO and randomTrips accept -----------------------------


@pytest.mark.parametrize(("edit", "key", "reason"), [
    (("step_length = 0.1", "step_length = 0.0001"), "simulation.step_length", ">= 0.001"),
    (("end = 1200.0\nstep", "end = 0.0001\nstep"), "simulation.step_length",
     "<= simulation.end"),
    (("step_length = 0.1", "step_length = 5000.0"), "simulation.step_length",
     "<= simulation.end"),
    (("period = 4.0", "period = 1e-9"), "demand.random_trips.period", "at most 1000000"),
])  # fmt: skip
def test_simulation_times(capsys, tmp_path, edit, key, reason):
    edits = [edit, ("depart = 60.0", "depart = 0.0")]  # the ego departs before the end
    bad_run(capsys, tmp_path, scenario_file(tmp_path, *edits), key, reason)


# --- items 13 and 14: report on damaged run folders; markdown without markup from the runs --

STAFFING = """
name = "staffing_tiny"
scenario = "{fleet}"
strategies = ["baseline", "dcpp"]
[set]
"simulation.end" = 300.0
"demand.random_trips.end" = 300.0
"ego.depart" = 100.0
"obstacle.begin" = 90.0
[grid]
"operators.count" = [1, 2]
"""


@pytest.fixture(scope="module")
def staffing_sweep(tmp_path_factory):
    """A real sweep of three runs with a control centre (baseline, dcpp × two staffings)."""
    from dcpp_sumo.sweep import execute, spec

    base = tmp_path_factory.mktemp("staffing")
    (base / "staffing.toml").write_text(STAFFING.format(fleet=FLEET))
    folder = base / "sweep"
    execute.run_sweep(spec.load_sweep(base / "staffing.toml"), folder, workers=1)
    return folder


def damaged(staffing_sweep: Path, tmp_path: Path) -> tuple[Path, str]:
    """A copy of the sweep and the id of one of its dcpp runs."""
    folder = tmp_path / "sweep"
    shutil.copytree(staffing_sweep, folder)
    table = pd.read_parquet(folder / "runs.parquet")
    return folder, str(table.loc[table["strategy"] == "dcpp", "run_id"].iloc[0])


def edit_summary(folder: Path, run_id: str, key: str, value: str) -> None:
    """Set ``key`` (``traffic.time_loss_s``) of a run's summary to the JSON text ``value``."""
    path = folder / "runs" / run_id / "summary.json"
    section, name = key.split(".")
    summary = json.loads(path.read_text())
    summary[section][name] = "@@"
    path.write_text(json.dumps(summary).replace('"@@"', value))


@pytest.mark.slow
@pytest.mark.parametrize(("key", "value"), [
    ("traffic.time_loss_s", '"abc"'),
    ("ego.blocked_s", '"abc"'),
    ("fleet.operator_utilisation", '"abc"'),
    ("fleet.p95_wait_s", "NaN"),
    ("traffic.time_loss_s", "Infinity"),
    ("traffic.time_loss_s", "1e400"),
    ("ego.odd_modifications", "[" * 100_000 + "]" * 100_000),
])  # fmt: skip
def test_report_skips_a_damaged_summary(capsys, tmp_path, staffing_sweep, key, value):
    folder, run_id = damaged(staffing_sweep, tmp_path)
    edit_summary(folder, run_id, key, value)
    check_skipped(capsys, folder, tmp_path / "report", run_id)


@pytest.mark.slow
def test_report_does_not_read_a_huge_summary(capsys, tmp_path, staffing_sweep):
    folder, run_id = damaged(staffing_sweep, tmp_path)
    os.truncate(folder / "runs" / run_id / "summary.json", 2 * 1024**3)  # sparse: no disk used
    check_skipped(capsys, folder, tmp_path / "report", run_id, "larger than 64 MiB")


def report(folder: Path, out: Path) -> tuple[int, str]:
    """``dcpp-sumo report FOLDER --out OUT`` in a process of its own: exit code, stderr."""
    argv = [sys.executable, "-m", "dcpp_sumo.cli", "report", str(folder), "--out", str(out)]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    return done.returncode, done.stderr


def check_skipped(capsys, folder: Path, out: Path, run_id: str, *parts: str) -> None:
    """``report``: exit 0, one warning naming the run, the run counted as failed, no figure
    made of NaN or infinity."""
    code, err = report(folder, out)
    assert code == 0, err
    line = one_line(err)
    assert run_id in line and "skipped" in line, line
    for part in parts:
        assert part in line
    runs = pd.read_csv(out / "tables" / "runs.csv").set_index("run_id")
    assert runs.loc[run_id, "status"] == "failed"
    assert runs.loc[run_id, "error"].startswith("unreadable")
    text = (out / "report.md").read_text()
    assert "skipped" not in text or run_id in text
    assert not {"nan", "inf"} & set(text.replace("|", " ").split())


@pytest.mark.slow
def test_report_skips_runs_with_text_as_staffing(capsys, tmp_path, staffing_sweep):
    folder, _ = damaged(staffing_sweep, tmp_path)
    table = pd.read_parquet(folder / "runs.parquet")
    table["operators.count"] = table["operators.count"].astype(str).replace("2", "two")
    table.to_parquet(folder / "runs.parquet")
    code, err = report(folder, tmp_path / "report")
    lines = err.strip().splitlines()
    assert code == 2 and "Traceback" not in err
    assert len(lines) == 1 + table["run_id"].nunique()  # a warning per run, then the error
    assert all("operators.count: expected an integer" in line for line in lines[:-1])
    assert "no readable run" in lines[-1] and not (tmp_path / "report").exists()


@pytest.mark.slow
@pytest.mark.parametrize("axis", ["a/b", "a\x00b", "x" * 300])
def test_report_refuses_axis_names_that_are_no_keys(capsys, tmp_path, staffing_sweep, axis):
    folder, _ = damaged(staffing_sweep, tmp_path)
    table = pd.read_parquet(folder / "runs.parquet")
    table.rename(columns={"operators.count": axis}).to_parquet(folder / "runs.parquet")
    info = json.loads((folder / "sweep.json").read_text())
    info["axes"] = {axis: info["axes"]["operators.count"]}
    (folder / "sweep.json").write_text(json.dumps(info))
    argv = ["report", folder, "--out", tmp_path / "report"]
    assert_bad_input(capsys, tmp_path, argv, folder / "sweep.json", "axes", "not a scenario key")


@pytest.mark.slow
def test_markdown_carries_no_markup_from_sweep_values(capsys, tmp_path, staffing_sweep):
    folder, _ = damaged(staffing_sweep, tmp_path)
    script = "<script>alert(1)</script>"
    table = pd.read_parquet(folder / "runs.parquet")
    table.insert(3, "odd.profile", f"/profiles/{script}|*x*.toml")  # a strange file name
    table.to_parquet(folder / "runs.parquet")
    info = json.loads((folder / "sweep.json").read_text())
    info["axes"]["odd.profile"] = [f"/profiles/{script}|*x*.toml"]
    (folder / "sweep.json").write_text(json.dumps(info))
    out = tmp_path / "report"
    assert report(folder, out)[0] == 0
    pages = [out / "report.md", *sorted((out / "cases").glob("*.md"))]
    assert len(pages) == 3
    for page in pages:
        text = page.read_text()
        assert "<" not in text.replace("\\<", ""), page  # every < escaped
        assert "\\<script\\>alert(1)\\</script\\>" in text, page  # shown as text
    headline = (out / "report.md").read_text().split("\n\n")[1]
    assert "odd.profile = /profiles/\\<script\\>" in headline
    html = (out / "report.html").read_text()
    assert "<script" not in html and "&lt;script&gt;" in html
