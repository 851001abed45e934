"""The runner's simulation loop (:func:`dcpp_sumo.run.loop.simulate`) in real SUMO, checked
against SUMO's own outputs of the same run.

The scenario is the bundled two_way_single (a car parked in the only eastbound lane, followers
and oncoming traffic from randomTrips) with an operator who answers after exactly 4 s and a car
that leaves after 250 s, so that the run ends before ``simulation.end`` when the last vehicle
has left. One dcpp run, through the real set-up, loop and summary, in its own process.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd
import pytest

from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import process
from dcpp_sumo.run.loop import EDGE_SAMPLE_PERIOD
from dcpp_sumo.study.scenario import load_scenario, parse_scenario
from tests.conftest import ROOT

pytestmark = pytest.mark.slow
SCENARIO = ROOT / "scenarios" / "two_way_single.toml"
END = 900.0
STEP = 0.1
RESPONSE = 4.0
PARKED_FOR = 250.0
OBSTACLE = "parked_car"
OBSTACLE_EDGE = "E0"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    base = load_scenario(SCENARIO)
    doc = base.resolved()
    doc["simulation"].update(end=END, step_length=STEP)
    doc["demand"]["random_trips"]["end"] = 200.0
    doc["operator"].update(response_time={"dist": "fixed", "value": RESPONSE}, latency=0.0)
    (obstacle,) = doc["obstacle"]
    obstacle.update(begin=0.0, duration=PARKED_FOR)
    folder = tmp_path_factory.mktemp("loop") / "dcpp"
    summary = process.run_isolated(parse_scenario(doc, base.source), "dcpp", folder)
    assert summary["status"] == "resolved", summary
    tripinfo = runs.read_tripinfo(folder / runs.TRIPINFO)
    return folder, summary, tripinfo


def test_the_timeline_is_algorithm_1_in_simulation_time(run):
    folder, _, tripinfo = run
    events = runs.read_events(folder)
    kinds = list(events["kind"])
    core = [k for k in kinds if k in {"blocked", "assistance_requested", "candidates_ready",
                                      "operator_decision", "executing", "resumed"}]  # fmt: skip
    assert core == ["blocked", "assistance_requested", "candidates_ready", "operator_decision",
                    "executing", "resumed"]  # fmt: skip
    assert kinds[0] == "obstacle_placed" and kinds[-1] == "obstacle_removed"
    assert kinds.index("arrived") > kinds.index("resumed")
    assert events["time"].is_monotonic_increasing
    at = dict(zip(events["kind"], events["time"], strict=False))
    # the operator's fixed response time, counted in simulated seconds
    assert at["operator_decision"] - at["candidates_ready"] == pytest.approx(RESPONSE, abs=STEP)
    # the loop hears of an arrival in the step SUMO carries it out
    assert at["arrived"] == pytest.approx(tripinfo.loc["ego", "arrival"] + STEP, abs=1e-6)
    # the parked car pulls out when its 250 s are over (nobody beside it), then drives off
    assert at["obstacle_removed"] == pytest.approx(at["obstacle_placed"] + PARKED_FOR,
                                                   abs=STEP + 1e-6)  # fmt: skip
    assert tripinfo.loc[OBSTACLE, "arrival"] > at["obstacle_removed"]


def test_the_trajectory_is_the_ego_every_step_from_departure_to_arrival(run):
    folder, summary, tripinfo = run
    trajectory = runs.read_trajectory(folder)
    times = trajectory["time"].to_numpy()
    assert np.allclose(np.diff(times), STEP)  # no step left out, none twice
    assert times[0] == pytest.approx(tripinfo.loc["ego", "depart"] + STEP)
    assert times[-1] == pytest.approx(tripinfo.loc["ego", "arrival"])
    assert summary["ego"]["arrived"]
    assert summary["ego"]["arrival"] == pytest.approx(times[-1] + STEP)
    # assisted rows are the executing phase, between the executing and the resumed events
    events = runs.read_events(folder)
    at = dict(zip(events["kind"], events["time"], strict=False))
    assisted = trajectory[trajectory["assisted"]]
    assert (trajectory["assisted"] == (trajectory["phase"] == "executing")).all()
    assert len(assisted) > 0
    assert at["executing"] <= assisted["time"].min() <= assisted["time"].max() <= at["resumed"]
    first = trajectory.groupby("phase")["time"].min()
    assert first["blocked"] == pytest.approx(at["blocked"])
    assert first["nominal"] < first["blocked"] < first["executing"] < first["resumed"]
    # the O+ label: the oncoming lane while assisted, nothing on the ego's own lanes
    on_opposite = assisted["lane"] == "-E0_1"
    assert on_opposite.any()
    assert (assisted.loc[on_opposite, "odd_parameter"] == "opposite_lane").all()
    assert (trajectory.loc[trajectory["lane"] != "-E0_1", "odd_parameter"] == "").all()
    # it drove the whole route and left at the route's end
    assert trajectory["lane"].iloc[-1].rsplit("_", 1)[0] == "Estub"


def test_the_obstacle_edge_is_sampled_every_second_with_everybody_on_it(run):
    folder, summary, _ = run
    samples = pd.read_parquet(folder / runs.EDGE_SAMPLES)
    ticks = np.unique(samples["time"].to_numpy())
    assert np.allclose(np.diff(ticks), EDGE_SAMPLE_PERIOD)  # (the parked car is always there)
    assert ticks[0] == pytest.approx(STEP) and ticks[-1] > PARKED_FOR
    assert set(samples["lane"].str.rsplit("_", n=1).str[0]) == {OBSTACLE_EDGE}
    # every vehicle whose route leads over the edge (all have arrived: the run ran out)
    routes = ET.parse(folder / runs.DEMAND_ROUTES).getroot()
    through = {v.get("id") for v in routes.iter("vehicle")
               if OBSTACLE_EDGE in v.find("route").get("edges").split()}  # fmt: skip
    assert through and set(samples["vehicle"]) == through | {"ego", OBSTACLE}
    assert summary["traffic"]["obstacle_edge_vehicles"] == len(through)
    # the longest queue on the obstacle's lane, every step, is at least any sampled one
    standing = samples[(samples["lane"] == "E0_1") & (samples["speed"] < 0.1)]
    sampled_max = standing.groupby("time").size().max()
    assert summary["traffic"]["max_queue_vehicles"] >= sampled_max >= 2  # a follower queued


def test_the_run_ends_when_the_last_vehicle_has_left_and_nobody_braked_hard(run):
    folder, summary, tripinfo = run
    last = tripinfo["arrival"].max()
    assert last < END - 100
    assert summary["timing"]["simulated_s"] == pytest.approx(last + STEP)
    assert summary["traffic"]["arrived"] == summary["traffic"]["vehicles"] == len(tripinfo) - 2
    assert summary["traffic"]["emergency_brakes"] == 0
    assert summary["traffic"]["ego_emergency_brakes"] == 0
    assert len(runs.read_collisions(folder / runs.COLLISIONS)) == 0
