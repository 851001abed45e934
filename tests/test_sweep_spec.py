"""Sweep files: expansion, stable and shared run ids, sampling, placement, bad input."""

from __future__ import annotations

import json
import socket

import pandas as pd
import pytest

from dcpp_sumo import cli
from dcpp_sumo.errors import InputError
from dcpp_sumo.network.sumo_reader import read_net
from dcpp_sumo.study import placement
from dcpp_sumo.sweep import spec
from tests.conftest import NETWORKS, ROOT

BASE = ROOT / "scenarios" / "grid_town.toml"


def write_sweep(tmp_path, body: str, name: str = "s.toml"):
    path = tmp_path / name
    path.write_text(f'scenario = "{BASE}"\n' + body)
    return path


PROFILES = f"""
[grid]
"odd.profile" = ["{ROOT}/odd_profiles/urban.toml", "{ROOT}/odd_profiles/paper.toml"]
"simulation.seed" = [1, 2, 3]
"""


def test_grid_expansion_and_shared_runs(tmp_path):
    sweep = spec.load_sweep(write_sweep(tmp_path, PROFILES))
    specs = spec.expand(sweep)
    assert len(specs) == 2 * 3 * 4  # combinations × strategies
    unique = spec.unique_runs(specs)
    # baseline, human, wait do not depend on the ODD profile: 3 seeds × 3, dcpp: 6
    assert len(unique) == 3 * 3 + 6
    by = {}
    for s in specs:
        by.setdefault((s.strategy, s.parameters()["simulation.seed"]), set()).add(s.id)
    assert all(len(ids) == 1 for (strategy, _), ids in by.items() if strategy != "dcpp")
    assert all(len(ids) == 2 for (strategy, _), ids in by.items() if strategy == "dcpp")


def test_staffing_sweeps_share_the_runs_that_ask_no_operator(tmp_path):
    path = tmp_path / "staffing.toml"
    path.write_text(
        f'scenario = "{ROOT}/scenarios/grid_town_fleet.toml"\n'
        'strategies = ["baseline", "wait", "dcpp"]\n'
        '[grid]\n"operators.count" = [1, 2, 4]\n"fleet.automated_share" = [0.1, 0.3]\n'
    )
    specs = spec.expand(spec.load_sweep(path))
    ids = {}
    for s in specs:
        ids.setdefault(s.strategy, set()).add(s.id)
    assert len(ids["dcpp"]) == 6  # every staffing is its own run
    assert len(ids["baseline"]) == len(ids["wait"]) == 2  # one per automated share
    assert len(spec.unique_runs(specs)) == 6 + 2 + 2


def test_ids_are_stable_and_follow_the_values(tmp_path):
    first = spec.expand(spec.load_sweep(write_sweep(tmp_path, PROFILES)))
    again = spec.expand(spec.load_sweep(write_sweep(tmp_path, PROFILES, "copy.toml")))
    assert [s.id for s in first] == [s.id for s in again]
    other = spec.expand(spec.load_sweep(write_sweep(tmp_path, PROFILES.replace("3]", "4]"))))
    assert {s.id for s in first} & {s.id for s in other}  # seeds 1 and 2 are the same runs
    assert {s.id for s in first} != {s.id for s in other}


def test_fixed_values_change_every_id(tmp_path):
    plain = spec.expand(spec.load_sweep(write_sweep(tmp_path, PROFILES)))
    fixed = spec.load_sweep(write_sweep(tmp_path, '[set]\n"simulation.end" = 900.0\n' + PROFILES))
    assert fixed.base.simulation.end == 900.0
    assert not {s.id for s in plain} & {s.id for s in spec.expand(fixed)}


def test_sample_is_seeded(tmp_path):
    body = PROFILES + "[sample]\ncount = 3\nseed = 5\n"
    a = spec.combinations(spec.load_sweep(write_sweep(tmp_path, body)))
    b = spec.combinations(spec.load_sweep(write_sweep(tmp_path, body)))
    assert a == b and len(a) == 3
    c = spec.combinations(
        spec.load_sweep(write_sweep(tmp_path, body.replace("seed = 5", "seed = 6")))
    )
    assert len(c) == 3


def test_placement_routes_the_ego_through_each_lane(tmp_path):
    body = '[placement]\nmode = "sample"\ncount = 4\nseed = 1\nwhere = "single_lane_roads"\n'
    sweep = spec.load_sweep(write_sweep(tmp_path, body))
    assert len(sweep.placements) == 4 and len({p.lane for p in sweep.placements}) == 4
    for s in spec.expand(sweep)[:4]:
        doc = spec.scenario_of(sweep, s)
        lane = s.parameters()[spec.PLACEMENT_KEY]
        assert doc["obstacle"][0]["lane"] == lane
        assert doc["ego"]["route"][1] == lane.rsplit("_", 1)[0]
        assert doc["simulation"]["strategies"] == [s.strategy]


def test_qualifying_lanes_need_assistance():
    net = read_net(NETWORKS / "urban_street" / "net.net.xml")
    single = {p.lane for p in placement.qualifying_lanes(net, "passenger", "single_lane_roads", 5)}
    any_lane = {p.lane for p in placement.qualifying_lanes(net, "passenger", "any_driving_lane", 5)}
    assert "E0_1" in any_lane and "E0_2" in any_lane  # a solid line between them
    assert "E0_1" not in single  # two passenger lanes on E0
    assert "E2_1" not in any_lane and "E2_2" not in any_lane  # a dashed line: nominal passing
    assert single <= any_lane and "-E0_1" in single
    e0 = next(p for p in placement.qualifying_lanes(net, "passenger", ["E0_1"], 5))
    assert e0.route == ("Wstub", "E0", "E1")


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ('[grid]\n"odd.colour" = ["red"]\n', "unknown key"),
        ('[grid]\n"weather.rain" = [1]\n', "grid.weather.rain: unknown scenario key"),
        (
            '[grid]\n"obstacle.duration" = [300.0, -5.0]\n',
            "obstacle.duration = -5.0 gives an invalid",
        ),
        ('[grid]\n"simulation.seed" = []\n', "non-empty list"),
        ('[placement]\ncount = 2\nwhere = "motorways"\n', "placement.where: unknown 'motorways'"),
        ("[placement]\ncount = 500\n", "placement.count: 500 asked"),
        ('strategies = ["teleport"]\n', "unknown strategy 'teleport'"),
        ("colour = 1\n", "colour"),
    ],
)
def test_bad_sweeps_name_the_key(tmp_path, body, message):
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace(".", r"\.")) as info:
        spec.load_sweep(write_sweep(tmp_path, body))
    assert str(tmp_path / "s.toml") in str(info.value)


def test_cli_dry_run_lists_runs(tmp_path, capsys):
    assert cli.main(["sweep", str(write_sweep(tmp_path, PROFILES)), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "24 runs (15 to simulate, 9 shared)" in out and "odd.profile" in out


def test_cli_refuses_a_folder_of_another_sweep(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "sweep.json").write_text(json.dumps({"sweep_id": "someone-else"}))
    code = cli.main(["sweep", str(write_sweep(tmp_path, PROFILES)), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "holds a different sweep" in err and len(err.strip().splitlines()) == 1
    assert json.loads((out / "sweep.json").read_text()) == {"sweep_id": "someone-else"}


def test_cli_ray_address_that_does_not_answer(tmp_path, capsys):
    with socket.socket() as s:  # a free port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    sweep = write_sweep(tmp_path, PROFILES)
    code = cli.main(["sweep", str(sweep), "--out", str(tmp_path / "o"), "--backend", "ray",
                     "--ray-address", f"127.0.0.1:{port}"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "no Ray cluster answers" in err
    assert not (tmp_path / "o").exists()


def test_ids_follow_the_contents_of_the_input_files(tmp_path):
    for source in (ROOT / "odd_profiles").glob("*.toml"):  # urban extends paper
        (tmp_path / source.name).write_text(source.read_text())
    profile = tmp_path / "urban.toml"
    body = f'[grid]\n"odd.profile" = ["{profile}"]\n"simulation.seed" = [1]\n'
    before = {s.strategy: s.id for s in spec.expand(spec.load_sweep(write_sweep(tmp_path, body)))}
    profile.write_text(profile.read_text() + "\n# the same profile, edited\n")
    after = {s.strategy: s.id for s in spec.expand(spec.load_sweep(write_sweep(tmp_path, body)))}
    assert before["dcpp"] != after["dcpp"]  # the profile is part of what dcpp runs
    assert before["wait"] == after["wait"]  # waiting does not read it (but its vehicle class)


def test_replicates_add_seeds_per_case(tmp_path):
    body = '[grid]\n"simulation.seed" = [1, 2]\n'
    plain = spec.load_sweep(write_sweep(tmp_path, body))
    sweep = spec.load_sweep(write_sweep(tmp_path, "replicates = 3\n" + body))
    specs, before = spec.expand(sweep), spec.expand(plain)
    assert sweep.replicates == 3 and len(specs) == 3 * len(before)
    # replicate 0 is the sweep without replicates: the same ids, combinations 0 and 3
    assert [s.id for s in specs if s.replicate == 0] == [s.id for s in before]
    assert sorted({s.combination for s in specs}) == list(range(6))
    assert {s.combination for s in specs if s.replicate == 0} == {0, 3}
    seeds = {}
    for s in specs:
        seed = spec.scenario_of(sweep, s)["simulation"]["seed"]
        seeds.setdefault((s.parameters()["simulation.seed"], s.replicate), set()).add(seed)
    assert all(len(v) == 1 for v in seeds.values())  # every strategy of a replicate: one seed
    flat = {k: v.pop() for k, v in seeds.items()}
    assert flat[(1, 0)] == 1 and flat[(2, 0)] == 2  # replicate 0 keeps the case's seed
    assert len(set(flat.values())) == 6 and all(0 <= v <= 2**31 - 1 for v in flat.values())
    assert flat[(1, 1)] == spec.replicate_seed(1, 1)  # the same on every machine
    again = spec.expand(spec.load_sweep(write_sweep(tmp_path, body), replicates=3))
    assert [s.id for s in again] == [s.id for s in specs]  # --replicates: the same runs
    ids = {s.id for s in specs}
    assert len(ids) == len(spec.unique_runs(specs)) == 2 * 3 * 4  # no run shared by two seeds


def test_replicate_rows_name_the_replicate_and_its_seed(tmp_path, capsys):
    path = write_sweep(tmp_path, '[grid]\n"simulation.seed" = [5]\n')
    assert cli.main(["sweep", str(path), "--dry-run", "--replicates", "2"]) == 0
    out = capsys.readouterr().out
    assert "8 runs (8 to simulate, 0 shared)" in out
    header = next(line for line in out.splitlines() if line.startswith("run_id"))
    assert header.split()[-2:] == ["replicate", "seed"]
    seed = str(spec.replicate_seed(5, 1))
    assert any(line.split()[-2:] == ["1", seed] for line in out.splitlines())


def test_replicates_table_without_simulating(tmp_path):
    from dcpp_sumo.sweep import execute

    sweep = spec.load_sweep(write_sweep(tmp_path, '[grid]\n"simulation.seed" = [5]\n'), 2)
    specs = spec.expand(sweep)
    (tmp_path / "out" / "runs").mkdir(parents=True)
    table = pd.read_parquet(execute.write_table(tmp_path / "out", sweep, specs))
    assert table["replicate"].tolist() == [0] * 4 + [1] * 4
    assert set(table["seed"]) == {5, spec.replicate_seed(5, 1)}
    assert table["combination"].tolist() == [0] * 4 + [1] * 4


@pytest.mark.parametrize("value", ["0", "1001", "true", '"3"', "2.0"])
def test_bad_replicates_name_the_key(tmp_path, value):
    with pytest.raises(InputError, match=r"replicates: must be an integer from 1 to 1000"):
        spec.load_sweep(write_sweep(tmp_path, f"replicates = {value}\n"))


def test_bad_replicates_option(tmp_path, capsys):
    path = write_sweep(tmp_path, PROFILES)
    assert cli.main(["sweep", str(path), "--dry-run", "--replicates", "0"]) == 2
    err = capsys.readouterr().err
    assert "--replicates: must be an integer from 1 to 1000, got 0" in err
    assert str(path) in err and len(err.strip().splitlines()) == 1


def test_a_second_sweep_into_a_folder_in_use_is_refused(tmp_path):
    """Another sweep running into the folder holds it: this one would remove its runs in
    progress as stale. The lock goes with the sweep (here: the context's end)."""
    from dcpp_sumo.sweep import execute

    sweep = spec.load_sweep(write_sweep(tmp_path, PROFILES))
    out = tmp_path / "out"
    with execute.exclusive(out):
        with pytest.raises(InputError, match="another sweep is running into this folder"):
            execute.run_sweep(sweep, out)
        assert not (out / execute.RUNS_DIR).exists()  # nothing touched
    with execute.exclusive(out):  # free again
        pass
