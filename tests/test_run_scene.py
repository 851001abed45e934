"""What a run records for the pictures of the blockage: fcd.parquet (the vehicles around the
obstacle every 0.5 s), checked against the net with sumolib; and the progress of a running run."""

from __future__ import annotations

import io

import numpy as np
import pandas as pd
import pytest
import sumolib

from dcpp_sumo.cosim import scene
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import loop, process
from dcpp_sumo.study.scenario import load_scenario
from dcpp_sumo.terminal import RunProgress
from tests.conftest import ROOT

SCENARIO = ROOT / "scenarios" / "two_way_single.toml"


@pytest.fixture(scope="module")
def dcpp_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("scene") / "dcpp"
    seen = []
    summary = process.run_isolated(
        load_scenario(SCENARIO).with_overrides(strategies=["dcpp"]), "dcpp", out,
        watch=lambda t, n, phase: seen.append((t, n, phase)),
    )  # fmt: skip
    assert summary["status"] == "resolved"
    return out, seen


def test_fcd_holds_the_vehicles_around_the_obstacle(dcpp_run):
    out, _ = dcpp_run
    fcd = pd.read_parquet(out / runs.FCD)
    assert list(fcd.columns) == list(scene.COLUMNS)
    s = load_scenario(SCENARIO)
    (obstacle,) = s.obstacles
    net = sumolib.net.readNet(str(s.network.net))
    shape = sumolib.geomhelper.positionAtShapeOffset(
        net.getLane(obstacle.lane).getShape(), obstacle.pos - obstacle.length / 2.0
    )
    centre = np.array(shape)
    distance = np.hypot(fcd["x"] - centre[0], fcd["y"] - centre[1])
    assert distance.max() <= scene.RADIUS + 1e-6
    times = np.unique(fcd["time"])
    assert np.allclose(np.diff(times), scene.PERIOD, atol=0.11)
    assert times.max() >= s.simulation.end - scene.PERIOD - 0.2  # the obstacle stays
    parked = fcd[fcd["vehicle"] == obstacle.id]
    assert (parked["speed"].iloc[-20:] == 0).all()
    assert np.hypot(parked["x"].iloc[-1] - centre[0], parked["y"].iloc[-1] - centre[1]) < 0.5
    ego = fcd[fcd["vehicle"] == s.ego.id]
    trajectory = runs.read_trajectory(out)
    assert len(ego) > 20  # the ego passed the obstacle: its centre agrees with ego.parquet's
    joined = ego.merge(trajectory, on="time", suffixes=("", "_ego"))
    assert len(joined) > 10
    assert np.hypot(joined["x"] - joined["x_ego"], joined["y"] - joined["y_ego"]).max() < 0.05


def test_a_running_run_reports_its_progress(dcpp_run):
    _, seen = dcpp_run
    times = [t for t, _, _ in seen]
    assert len(seen) >= 2 and times == sorted(times)
    assert {str(p) for _, _, p in seen if p is not None} <= {p.value for p in loop.PHASES}
    assert all(n >= 0 for _, n, _ in seen)


def test_progress_lines_off_a_terminal():
    stream = io.StringIO()
    shown = RunProgress(1000.0, stream)
    for t in (50.0, 120.0, 150.0, 260.0, 1000.0):
        shown.watch("dcpp", t, 42, loop.PHASES[0])
    lines = stream.getvalue().splitlines()
    assert [line.split(":")[2].split()[0] for line in lines] == ["12", "26", "100"]
    assert lines[0] == "run: dcpp: 12 % (t = 120 of 1000 s, 42 vehicles, ego nominal)"
