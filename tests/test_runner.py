"""Runs in real SUMO: paired strategies on two_way_single, reproducibility, failures, the CLI.

The scenario is the bundled two_way_single (a car parked for good in the only eastbound lane)
shortened to 500 s: the automated ego that waits blocks the followers that would otherwise
pass the parked car through the oncoming lane, DCPP's bypass through that lane frees them.
"""

from __future__ import annotations

import json
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd
import pytest

from dcpp_sumo import cli
from dcpp_sumo.fileio import MARKER
from dcpp_sumo.network.netconvert import sumo_binary
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import paired as paired_runs
from dcpp_sumo.run import process, setup
from dcpp_sumo.study.scenario import load_scenario, parse_scenario
from tests.conftest import ROOT

pytestmark = pytest.mark.slow
SCENARIO = ROOT / "scenarios" / "two_way_single.toml"
END = 500.0


def shortened(end: float = END, **simulation):
    """two_way_single ending at ``end`` [s] (demand too), other simulation keys replaced."""
    base = load_scenario(SCENARIO)
    doc = base.resolved()
    doc["simulation"].update(end=end, **simulation)
    doc["demand"]["random_trips"]["end"] = end
    return parse_scenario(doc, base.source)


@pytest.fixture(scope="module")
def paired(tmp_path_factory):
    out = tmp_path_factory.mktemp("paired") / "two_way_single"
    result = paired_runs.run_paired(shortened(), out, workers=2)
    return out, result


def test_every_strategy_writes_a_complete_run_folder(paired):
    out, result = paired
    assert set(result["strategies"]) == {"baseline", "human", "wait", "dcpp"}
    assert json.loads((out / runs.PAIRED).read_text()) == result
    for strategy in result["strategies"]:
        folder = out / strategy
        for name in (runs.MANIFEST, runs.SUMMARY, runs.EVENTS, runs.TRAJECTORY, runs.TRIPINFO,
                     runs.STATISTICS, runs.COLLISIONS, runs.EDGEDATA, runs.SUMO_CONFIG,
                     runs.REPLAY_ROUTES):  # fmt: skip
            assert (folder / name).is_file(), f"{strategy}: {name} missing"
        # the SSM device only on a vehicle SUMO never drives into the oncoming lane
        assert (folder / runs.SSM).is_file() == (strategy != "human"), strategy
        summary = runs.read_summary(folder)
        assert summary["strategy"] == strategy and summary["seed"] == 42
        manifest = runs.read_json(folder / runs.MANIFEST)
        assert manifest["scenario"]["simulation"]["end"] == END
        assert manifest["versions"]["eclipse-sumo"].startswith("1.")
    assert not list(out.parent.glob(".two_way_single.*"))  # no temporary folder left behind


def test_traffic_reacts_and_nobody_collides(paired):
    out, result = paired
    for strategy, entry in result["strategies"].items():
        traffic = entry["traffic"]
        collisions = runs.read_collisions(out / strategy / runs.COLLISIONS)
        others = collisions[(collisions["collider"] != "ego") & (collisions["victim"] != "ego")]
        # the ego's: SUMO's records that the geometric check does not confirm do not count
        assert len(others) == 0 and traffic["ego_collisions"] == 0, strategy
        assert traffic["teleports"] == 0, strategy
        assert traffic["emergency_brakes"] == 0, strategy
    wait, dcpp = result["strategies"]["wait"], result["strategies"]["dcpp"]
    assert wait["status"] == "unresolved" and not wait["ego"]["arrived"]
    assert wait["traffic"]["max_queue_vehicles"] >= 5  # followers queue behind the waiting ego
    assert dcpp["status"] == "resolved" and dcpp["ego"]["arrived"]
    # the followers' time loss: the ego that waits costs them far more than DCPP's bypass
    assert (
        dcpp["traffic"]["obstacle_edge_time_loss_s"] < wait["traffic"]["obstacle_edge_time_loss_s"]
    )
    assert dcpp["vs_baseline"]["time_loss_diff_s"] < wait["vs_baseline"]["time_loss_diff_s"]
    assert result["strategies"]["baseline"]["traffic"]["max_queue_vehicles"] == 0


def test_the_geometric_safety_check_sees_the_assisted_ego_clear(paired):
    out, _ = paired
    summaries = {s: runs.read_summary(out / s) for s in ("baseline", "human", "wait", "dcpp")}
    assert summaries["baseline"]["ego"]["min_clearance_m"] is None  # never assisted
    assert summaries["human"]["ego"]["min_clearance_m"] is None
    for strategy in ("wait", "dcpp"):  # blocked, assisted: the obstacle is within 30 m
        summary = summaries[strategy]
        assert 0.0 < summary["ego"]["min_clearance_m"] < 30.0, strategy
        assert summary["traffic"]["ego_collisions"] == 0 and summary["traffic"]["ego_overlaps"] == 0
        assert not [c for c in summary["contacts"] if c["counted"]], strategy
        assert summary["timing"]["safety_check_s"] > 0.0


def test_plain_sumo_replays_a_run_from_its_folder(paired, tmp_path):
    out, _ = paired
    folder = out / "wait"
    before = (folder / runs.TRIPINFO).read_bytes()
    sumo = str(sumo_binary("sumo"))
    proc = subprocess.run([sumo, "-c", str(folder / runs.SUMO_CONFIG)], cwd=tmp_path,
                          capture_output=True, text=True, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-500:]
    replayed = runs.read_tripinfo(folder / f"{setup.REPLAY_PREFIX}{runs.TRIPINFO}")
    assert {"ego", "parked_car"} <= set(replayed.index)  # added through libsumo in the run
    assert (folder / f"{setup.REPLAY_PREFIX}{runs.SSM}").is_file()
    assert (folder / runs.TRIPINFO).read_bytes() == before  # the run's own outputs stay
    assert not list(tmp_path.iterdir())  # nothing written where sumo was started
    files = [
        v
        for e in ET.parse(folder / runs.SUMO_CONFIG).iter()
        if e.tag.endswith("-file") or e.tag.endswith("-files") or e.tag.endswith("-output")
        for v in e.get("value", "").split(",")
    ]
    assert files and not [f for f in files if Path(f).is_absolute()]  # relative paths only


def test_dcpp_timeline_and_trajectory(paired):
    out, _ = paired
    events = runs.read_events(out / "dcpp")
    kinds = list(events["kind"])
    assert kinds[0] == "obstacle_placed"
    for later, earlier in [("assistance_requested", "blocked"),
                           ("candidates_ready", "assistance_requested"),
                           ("executing", "operator_decision"), ("resumed", "executing"),
                           ("arrived", "resumed")]:  # fmt: skip
        assert kinds.index(later) > kinds.index(earlier)
    rounds = sorted((out / "dcpp" / runs.CANDIDATES).glob("round-*.json"))
    assert len(rounds) == (events["kind"] == "candidates_ready").sum()
    assert json.loads(rounds[0].read_text())["schema"] == 1
    summary = runs.read_summary(out / "dcpp")
    listed = {m["parameter"] for m in summary["ego"]["odd_modifications"]}
    assert listed == {"opposite_lane"}
    trajectory = runs.read_trajectory(out / "dcpp")
    used = set(trajectory.loc[trajectory["assisted"], "odd_parameter"]) - {""}
    assert used and used <= listed  # the ego entered only areas its chosen candidate listed
    assert not (set(trajectory.loc[~trajectory["assisted"], "odd_parameter"]) - {""})
    assert trajectory["time"].is_monotonic_increasing


def test_same_seed_same_summary(paired, tmp_path):
    out, _ = paired
    again = process.run_isolated(shortened(), "dcpp", tmp_path / "again")
    assert runs.without_timings(again) == runs.without_timings(runs.read_summary(out / "dcpp"))
    first = pd.read_parquet(out / "dcpp" / runs.TRAJECTORY)
    pd.testing.assert_frame_equal(first, runs.read_trajectory(tmp_path / "again"))


def test_a_failing_run_is_recorded_not_half_written(tmp_path):
    bad_additional = tmp_path / "bad.add.xml"
    bad_additional.write_text('<additional><vType id="broken" accel="fast"/></additional>')
    base = shortened(end=100.0)
    doc = base.resolved()
    doc["network"]["additional"] = [*doc["network"]["additional"], str(bad_additional)]
    scenario = parse_scenario(doc, base.source)
    summary = process.run_isolated(scenario, "wait", tmp_path / "failed")
    assert summary["status"] == "failed" and "SUMO did not start" in summary["error"]
    assert runs.read_summary(tmp_path / "failed") == summary
    left = {p.name for p in (tmp_path / "failed").iterdir()}
    assert left <= {runs.SUMMARY, MARKER, *process.FAILED_KEEP} and runs.MANIFEST in left
    assert any("accel" in line for line in summary["log_tail"])


def test_cli_run_refuses_to_replace_a_folder(tmp_path, capsys):
    out = tmp_path / "existing"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    code = cli.main(["run", str(SCENARIO), "--out", str(out), "--strategy", "wait"])
    err = capsys.readouterr().err
    assert code == 2 and "exists already" in err and len(err.strip().splitlines()) == 1
    assert (out / "keep.txt").read_text() == "mine"


def test_cli_run_bad_scenario_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    text = SCENARIO.read_text().replace('"../', f'"{ROOT}/')  # the same files, absolute paths
    bad.write_text(text.replace('lane = "E0_1"', 'lane = "nowhere_1"'))
    code = cli.main(["run", str(bad), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "obstacle[0].lane" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_sumo_outputs_name_no_temporary_folder(paired):
    """SUMO records its options (the output files) at the top of each output; the run folder
    was written under a temporary name, which must not survive in them."""
    out, _ = paired
    outputs = sorted((out / "wait").glob("*.xml"))
    assert any(p.name == runs.TRIPINFO for p in outputs)
    for path in outputs:
        head = path.read_bytes()[:65536].decode("utf-8", "replace")
        assert ".tmp" not in head, path.name
