"""Paired runs on real networks (CARLA Town03, Bologna Pasubio; nets prepared with opposite
lanes): DCPP resolves the blockage, the ego arrives, nobody collides, and the followers lose
less time than behind an automated ego that waits."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import paired as paired_runs
from dcpp_sumo.run import process
from dcpp_sumo.study.scenario import load_scenario, parse_scenario
from tests.conftest import DATA, ROOT, shared_network

pytestmark = pytest.mark.slow
CASES = {
    "town03": "carla-town03/Town03.net.xml",
    "bologna_pasubio": "bologna/pasubio",
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_dcpp_beats_waiting_on_a_real_network(name, tmp_path):
    shared_network(CASES[name])
    scenario = load_scenario(DATA / "scenarios" / f"{name}.toml")
    result = paired_runs.run_paired(scenario, tmp_path / name, workers=2)
    strategies = result["strategies"]
    for strategy, entry in strategies.items():
        assert entry["status"] != "failed", (strategy, entry.get("error"))
        collisions = runs.read_collisions(tmp_path / name / strategy / runs.COLLISIONS)
        ego = (collisions["collider"] == "ego") | (collisions["victim"] == "ego")
        # SUMO's ego records the geometric check refutes do not count (docs/runs.md)
        assert (~ego).sum() == 0 and entry["traffic"]["ego_collisions"] == 0, strategy
        assert entry["traffic"]["teleports"] == 0, strategy
        assert entry["ego"]["arrived"], strategy
    dcpp, wait = strategies["dcpp"], strategies["wait"]
    assert dcpp["status"] == "resolved"
    assert dcpp["ego"]["resolution_s"] < wait["ego"]["resolution_s"]
    assert (
        dcpp["traffic"]["obstacle_edge_time_loss_s"] < wait["traffic"]["obstacle_edge_time_loss_s"]
    )
    summary = runs.read_summary(tmp_path / name / "dcpp")
    listed = {m["parameter"] for m in summary["ego"]["odd_modifications"]}
    trajectory = runs.read_trajectory(tmp_path / name / "dcpp")
    used = set(trajectory.loc[trajectory["assisted"], "odd_parameter"]) - {""}
    assert used, "the assisted bypass entered no O+ area (it passed the obstacle in its ODD?)"
    assert used <= listed, f"entered {used - listed} that the chosen candidate did not list"
    # outside the assisted manoeuvre the automated ego stays in its nominal ODD
    assert not set(trajectory.loc[~trajectory["assisted"], "odd_parameter"]) - {""}


def test_wait_on_hamburg_with_followers_overtaking_does_not_crash(tmp_path):
    """A run that SUMO itself killed (signal 11) while a follower carrying the SSM device
    overtook the waiting ego and the obstacle through the oncoming lane (docs/runs.md, "SUMO
    crashes"): now only the automated ego carries the device, and the run completes."""
    shared_network("TAVF-Hamburg/network.net.xml.gz")
    base = load_scenario(ROOT / "scenarios" / "hamburg_tavf.toml")
    doc = base.resolved()
    doc["demand"]["random_trips"].update(period=1.5, end=400.0)
    doc["ego"].update(route=["gneE157", "-142954620", "566711300"], depart=150.0)
    doc["obstacle"][0].update(lane="-142954620_0", pos=44.83, length=4.6, width=1.9,
                              begin=140.0, duration=400.0)  # fmt: skip
    doc["simulation"].update(seed=1, end=400.0)
    summary = process.run_isolated(parse_scenario(doc, base.source), "wait", tmp_path / "wait")
    assert summary["status"] != "failed", summary.get("error")
    assert summary["ego"]["blocked_at"] is not None  # the followers overtook it
    assert summary["ego"]["min_clearance_m"] > 0.0 and summary["traffic"]["ego_collisions"] == 0
    config = ET.parse(tmp_path / "wait" / runs.SUMO_CONFIG).getroot()
    assert config.find("ssm_device/device.ssm.explicit").get("value") == "ego"
