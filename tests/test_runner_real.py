"""Paired runs on real networks (CARLA Town03, Bologna Pasubio; nets prepared with opposite
lanes): DCPP resolves the blockage, the ego arrives, nobody collides, and the followers lose
less time than behind an automated ego that waits."""

from __future__ import annotations

import pytest

from dcpp_sumo import runner, runs
from dcpp_sumo.scenario import load_scenario
from tests.conftest import DATA, shared_network

pytestmark = pytest.mark.slow
CASES = {
    "town03": "carla-town03/Town03.net.xml",
    "bologna_pasubio": "bologna/pasubio",
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_dcpp_beats_waiting_on_a_real_network(name, tmp_path):
    shared_network(CASES[name])
    scenario = load_scenario(DATA / "scenarios" / f"{name}.toml")
    result = runner.run_paired(scenario, tmp_path / name, workers=2)
    strategies = result["strategies"]
    for strategy, entry in strategies.items():
        assert entry["status"] != "failed", (strategy, entry.get("error"))
        assert entry["traffic"]["collisions"] == 0, strategy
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
    assert used <= listed, f"entered {used - listed} that the chosen candidate did not list"
    # outside the assisted manoeuvre the automated ego stays in its nominal ODD
    assert not set(trajectory.loc[~trajectory["assisted"], "odd_parameter"]) - {""}
