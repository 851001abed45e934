"""The oncoming lane, one definition (dcpp/oncoming.py), on networks/two_way_single: -E0_1 runs
west from x = 292.8 to 7.2 (y ∈ [0, 3.2]) beside the eastbound E0_1 (y ∈ [-3.2, 0]).

A real bypass through it: the metres of the candidates JSON, the summary, the trajectory's
labels and the lanes the picture hatches agree, and agree with the metres measured from the
path's poses against that band by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from dcpp_sumo.dcpp.oncoming import is_oncoming, oncoming_metres, oncoming_poses
from dcpp_sumo.network.segments import load_segment_map
from dcpp_sumo.report.plotting import oncoming_lanes
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import process
from dcpp_sumo.study.scenario import load_scenario, parse_scenario
from tests.conftest import NETWORKS, ROOT

NET = NETWORKS / "two_way_single" / "net.net.xml"


@pytest.fixture(scope="module")
def segment_map():
    return load_segment_map(NET)


@pytest.mark.parametrize(
    ("lane", "yaw", "expected"),
    [
        ("-E0_1", 0.0, True),  # east on the westbound lane
        ("-E0_1", math.radians(50.0), True),  # 130° off its direction
        ("-E0_1", math.radians(70.0), False),  # 110° off: crossing, not oncoming
        ("-E0_1", math.pi, False),  # along it
        ("E0_1", 0.0, False),  # its own lane
        ("E0_1", math.pi, True),
        ("-E0_0", 0.0, False),  # a sidewalk is no driving lane
        (":E_8_0", math.radians(-30.0), False),  # a junction lane never is
    ],
)
def test_is_oncoming(segment_map, lane, yaw, expected):
    assert is_oncoming(segment_map[lane], 100.0 if ":" not in lane else 5.0, yaw) is expected


def by_hand(poses: np.ndarray) -> float:
    """Metres of the steps that start with the centre on -E0_1 heading more than 120° off
    west (its direction is -x: cos(yaw) > -cos(120°))."""
    x, y, yaw = poses[:, 0], poses[:, 1], poses[:, 2]
    on = (y > 0.0) & (y < 3.2) & (x > 7.2) & (x < 292.8) & (np.cos(yaw) > -math.cos(ONCOMING))
    steps = np.append(np.hypot(np.diff(x), np.diff(y)), 0.0)
    return float(steps[on].sum())


ONCOMING = math.radians(120.0)


def test_a_path_into_the_oncoming_lane_and_back(segment_map):
    x = np.arange(150.0, 240.0, 0.4)
    y = np.interp(x, [150.0, 162.0, 180.0, 191.6, 240.0], [-1.6, 1.6, 1.6, -1.6, -1.6])
    poses = np.column_stack([x, y, np.arctan2(np.gradient(y), np.gradient(x)), np.ones(len(x))])
    assert set(oncoming_poses(segment_map, poses)) == {"-E0_1"}
    metres, entries, _ = oncoming_metres(segment_map, poses)
    assert entries == 1 and metres == pytest.approx(by_hand(poses), abs=1e-6)
    assert 24.0 < metres < 36.0


@pytest.mark.slow
def test_a_real_bypass_reports_the_same_oncoming_metres_everywhere(tmp_path, segment_map):
    """two_way_single (its operator prefers the oncoming lane), shortened to 200 s."""
    base = load_scenario(ROOT / "scenarios" / "two_way_single.toml")
    doc = base.resolved()
    doc["simulation"]["end"] = doc["demand"]["random_trips"]["end"] = 200.0
    out = tmp_path / "run"
    process.run_isolated(parse_scenario(doc, base.source), "dcpp", out)
    events = runs.read_events(out)
    executing = events.loc[events["kind"] == "executing", "details"].tolist()
    assert executing, "the ego executed no candidate"
    chosen = int(executing[-1].split()[-1]) - 1
    rounds = sorted((out / runs.CANDIDATES).glob("round-*.json"))
    candidate = json.loads(rounds[-1].read_text())["candidates"][chosen]
    poses = np.array(candidate["path"], dtype=float)
    listed = {m["parameter"]: m for m in candidate["odd_modifications"]}
    in_json = listed["opposite_lane"]["length_m"]
    assert in_json == pytest.approx(by_hand(poses), abs=0.02)  # independent of the code
    assert in_json > 10.0 and listed["opposite_lane"]["count"] == 1
    summary = {m["parameter"]: m for m in runs.read_summary(out)["ego"]["odd_modifications"]}
    assert summary["opposite_lane"]["length_m"] == in_json
    trajectory = runs.read_trajectory(out)
    xy = trajectory[["x", "y"]].to_numpy()
    steps = np.append(np.hypot(*np.diff(xy, axis=0).T), 0.0)
    labelled = trajectory["odd_parameter"].str.contains("opposite_lane").to_numpy()
    assert float(steps[labelled].sum()) == pytest.approx(in_json, abs=1.5)
    assert oncoming_lanes(segment_map, [poses]) == ["-E0_1"]  # the picture hatches it
