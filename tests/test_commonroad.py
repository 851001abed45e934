"""CommonRoad export and import, judged by CommonRoad's own tools (commonroad-io reads every
file back without a warning; the drivability checker's collision and road-compliance verdicts
agree with our clearance and ODD-modification figures). The run-folder tests simulate one
real-city request in SUMO (slow)."""

from __future__ import annotations

import json
import logging
import subprocess
import sys
import warnings

import pytest

# commonroad-io's generated protobuf modules warn on import (protobuf 3.20.2, its pin)
warnings.filterwarnings("ignore", "Call to deprecated create function", DeprecationWarning)
pytest.importorskip("commonroad", reason="the commonroad extra is not installed")
pytest.importorskip("commonroad_dc", reason="the commonroad extra is not installed")

from commonroad.common.file_reader import CommonRoadFileReader  # noqa: E402
from commonroad.common.solution import CommonRoadSolutionReader  # noqa: E402
from commonroad.scenario.lanelet import LaneletType  # noqa: E402
from shapely.geometry import Point  # noqa: E402

from dcpp_sumo import cli  # noqa: E402
from dcpp_sumo.commonroad import check  # noqa: E402
from tests.conftest import ROOT, shared_network  # noqa: E402
from tests.urban_export import PROFILE, export_urban_scene  # noqa: E402


def read_back(folder, caplog):
    """The scenario, its solutions and meta of an exported folder, asserting no warnings."""
    caplog.clear()
    with warnings.catch_warnings(record=True) as seen, caplog.at_level(logging.WARNING):
        warnings.simplefilter("always")
        scenario, problems = CommonRoadFileReader(str(folder / "scenario.xml")).open()
        meta = json.loads((folder / "meta.json").read_text())
        solutions = {
            c["rank"]: CommonRoadSolutionReader.open(str(folder / c["solution"]))
            for c in meta["candidates"]
        }
        if meta.get("driven_solution"):
            solutions["driven"] = CommonRoadSolutionReader.open(str(folder / "driven.solution.xml"))
    assert not [str(w.message) for w in seen]
    assert not [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    return scenario, problems, meta, solutions


def trajectory(solution):
    return solution.planning_problem_solutions[0].trajectory


def verdicts_agree(scenario, meta, solutions):
    """Per candidate: static collision ⇔ no clearance; leaves the nominal road ⇔ uses an O+
    area; stays in the lanelets its own modifications open (``check.disagreements``)."""
    trajs = {c["rank"]: trajectory(solutions[c["rank"]]) for c in meta["candidates"]}
    assert check.disagreements(scenario, meta, trajs) == []
    return {m["parameter"] for c in meta["candidates"] for m in c["odd_modifications"]}


def test_plan_scene_exports_reads_back_and_imports(tmp_path, caplog):
    folder = export_urban_scene(tmp_path, 52.5)
    scenario, problems, meta, solutions = read_back(folder, caplog)
    types = set().union(*(ll.lanelet_type for ll in scenario.lanelet_network.lanelets))
    assert {LaneletType.URBAN, LaneletType.SIDEWALK, LaneletType.PARKING} <= types
    two_way = [
        ll for ll in scenario.lanelet_network.lanelets if ll.adj_left_same_direction is False
    ]
    assert two_way  # the oncoming lane is adjacent, opposite direction
    assert len(scenario.static_obstacles) == 1 and not scenario.dynamic_obstacles
    assert {"parking"} <= verdicts_agree(scenario, meta, solutions)
    wrong = json.loads(json.dumps(meta))  # figures the checker contradicts are reported
    (area,) = [c for c in wrong["candidates"] if "parking" in str(c["odd_modifications"])][:1]
    area["min_clearance_m"], area["odd_modifications"] = 0.0, []
    trajs = {c["rank"]: trajectory(solutions[c["rank"]]) for c in meta["candidates"]}
    found = check.disagreements(scenario, wrong, trajs)
    assert f"candidate {area['rank']}: collision vs clearance 0.0" in found
    assert f"candidate {area['rank']}: nominal road vs []" in found
    problem = problems.planning_problem_dict[1]
    start = json.loads((tmp_path / "c.json").read_text())["candidates"][0]["path"][0]
    assert problem.initial_state.position.tolist() == pytest.approx(start[:2], abs=1e-3)

    again = tmp_path / "again.json"  # import: our planner on the CommonRoad scenario
    code = cli.main(["plan", "--commonroad", str(folder / "scenario.xml"), "--odd",
                     str(PROFILE), "--out", str(again)])  # fmt: skip
    assert code == 0
    doc = json.loads(again.read_text())
    first = doc["candidates"][0]["path"]
    assert first[0][:2] == pytest.approx(start[:2], abs=1e-3)
    goal = problem.goal.state_list[0].position.shapely_object
    assert goal.buffer(0.5).contains(__import__("shapely").Point(first[-1][:2]))


def test_bad_inputs_are_one_line_exit_2(tmp_path, capsys):
    cands = tmp_path / "c.json"
    cands.write_text(json.dumps({"candidates": [{"path": [[0, 0, 0, 1]]}]}))
    assert cli.main(["export", "commonroad", str(cands), "--out", str(tmp_path / "o")]) == 2
    assert "needs --net" in capsys.readouterr().err
    assert cli.main(["export", "commonroad", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    assert "neither a run" in capsys.readouterr().err
    bad = tmp_path / "bad.xml"
    bad.write_text("<nothing/>")
    code = cli.main(["plan", "--commonroad", str(bad), "--odd", str(PROFILE), "--out",
                     str(tmp_path / "x.json")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and str(bad) in err and len(err.strip().splitlines()) == 1
    assert cli.main(["plan", "--odd", str(PROFILE), "--out", str(tmp_path / "x.json")]) == 2
    assert "--commonroad" in capsys.readouterr().err


def test_the_core_imports_no_commonroad():
    code = (
        "import sys, dcpp_sumo.cli, dcpp_sumo.dcpp.candidates, dcpp_sumo.run.runner, "
        "dcpp_sumo.sweep.execute, dcpp_sumo.report.document\n"
        "bad = [m for m in sys.modules if m.split('.')[0].startswith('commonroad') "
        "or m.startswith('dcpp_sumo.commonroad')]\n"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.fixture(scope="module")
def city_run(tmp_path_factory):
    """One Hamburg (TAVF) run with dcpp, its first placement of the city sweep, 330 s."""
    from dcpp_sumo.run import process
    from dcpp_sumo.study.scenario import parse_scenario
    from dcpp_sumo.sweep import spec

    shared_network("TAVF-Hamburg/network.net.xml.gz")
    sweep = spec.load_sweep(ROOT / "sweeps" / "hamburg_tavf_city.toml")
    first = next(s for s in spec.expand(sweep) if s.strategy == "dcpp")
    doc = spec.scenario_of(sweep, first)
    doc["simulation"]["end"] = 330.0
    out = tmp_path_factory.mktemp("city") / "run"
    summary = process.run_isolated(parse_scenario(doc, sweep.base.source), "dcpp", out)
    assert summary["status"] != "failed", summary.get("error")
    return out, summary


@pytest.mark.slow
def test_a_city_run_exports_and_the_checker_agrees(city_run, tmp_path, caplog):
    run, summary = city_run
    out = tmp_path / "cr"
    assert cli.main(["export", "commonroad", str(run), "--out", str(out)]) == 0
    folders = sorted(p for p in out.iterdir() if p.is_dir())
    assert len(folders) == summary["ego"]["rounds"] >= 1
    driven = 0
    for folder in folders:
        scenario, _, meta, solutions = read_back(folder, caplog)
        verdicts_agree(scenario, meta, solutions)
        if "driven" in solutions:
            driven += 1
            traj = trajectory(solutions["driven"])
            assert len(traj.state_list) > 10
            assert summary["ego"]["min_clearance_m"] > 0
            length, width = meta["vehicle"]["length"], meta["vehicle"]["width"]
            assert not check.collides(scenario, traj, length, width)  # static and dynamic
    assert driven == summary["ego"]["executions"]
    assert any(f.name.endswith("round-1") for f in folders)
    first = read_back(folders[0], caplog)[0]
    meta = json.loads((folders[0] / "meta.json").read_text())
    fcd = __import__("pandas").read_parquet(run / "fcd.parquet")
    boxes = [o.occupancy_at_time(0).shape.shapely_object for o in first.static_obstacles]

    def parked(rows):  # centre always inside an obstacle box: the obstacle's own vehicle
        points = [Point(x, y) for x, y in zip(rows.x, rows.y, strict=True)]
        return any(all(b.contains(q) for q in points) for b in boxes)

    assert any(parked(rows) for _, rows in fcd.groupby("vehicle"))  # recorded, ...
    for name in meta["dynamic_obstacles"].values():  # ... but no dynamic obstacle again
        assert not parked(fcd[fcd.vehicle == name]), name
