"""The last inputs that crashed, hung or were silently ignored (issue 21, items 7 to 11, 13 and
14): exit 2 with one line naming the file, the key and the reason, before SUMO starts; a
damaged run folder skipped by ``report`` with one warning; markdown that carries no markup
from the runs."""

from __future__ import annotations

import itertools
from collections import defaultdict
from pathlib import Path

import pytest

from dcpp_sumo.study import scenario as sc
from tests.test_bad_input import REPO, assert_bad_input, scenario_file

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
