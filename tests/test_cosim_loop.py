"""Algorithm 1 in real SUMO: an automated ego blocked by a parked car, the remote operator,
the manoeuvre through the oncoming lane with gap checks, and the traffic around."""

from __future__ import annotations

import pytest

from dcpp_sumo.cosim.assistance import AssistanceConfig, AssistanceLoop
from dcpp_sumo.cosim.ego import AutomatedEgo
from dcpp_sumo.cosim.session import EGO_ID, SumoSession, sumo_command
from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.planning import Vehicle
from dcpp_sumo.network.segments import load_segment_map
from dcpp_sumo.operators.remote_operator import operator_from_config
from tests.conftest import NETWORKS, ROOT

NET = NETWORKS / "two_way_single" / "net.net.xml"
pytestmark = pytest.mark.slow


def test_blocked_ego_is_assisted_through_the_oncoming_lane(tmp_path):
    m = load_segment_map(NET)
    profile = odd.load_profile(ROOT / "odd_profiles" / "urban.toml")
    command = sumo_command(NET, [], [], seed=1, step_length=0.1, end=400.0, outputs=tmp_path)
    collisions, brakes = 0, set()
    with SumoSession(command) as s:
        s.add_type("car", length=4.6, width=1.9, max_speed=13.9)
        # an automated vehicle keeps room to manoeuvre behind a standing obstacle
        s.add_type("av", length=4.6, width=1.9, max_speed=13.9, min_gap=12.0)
        s.add_vehicle(
            "parked", ["E0", "Estub"], depart=0.0, vtype="car", depart_pos="90", depart_lane="1"
        )
        s.park("parked", "E0_1", 100.0, 10_000.0)
        route = ["Wstub", "E0", "Estub"]
        s.add_vehicle(EGO_ID, route, depart=5.0, vtype="av")
        for i in range(8):  # followers behind the ego and oncoming traffic
            s.add_vehicle(f"follow{i}", route, depart=10.0 + 6 * i, vtype="car")
            s.add_vehicle(
                f"oncoming{i}", ["-Estub", "-E0", "-Wstub"], depart=2.0 + 25 * i, vtype="car"
            )
        ego = AutomatedEgo(s, m, profile, Vehicle(), ["parked"], route=route[1:], seed=1)
        operator = operator_from_config(
            {"policy": "recommended", "response_time": {"dist": "fixed", "value": 4.0}}, 1, tmp_path
        )
        loop = AssistanceLoop(ego, operator, AssistanceConfig(blocked_time=5.0))
        arrived = False
        while s.time < 400.0 and not arrived:
            s.step()
            collisions += s.collisions()
            brakes |= set(s.emergency_brakes()) - {EGO_ID}
            arrived = EGO_ID in s.arrived()
            if EGO_ID in s.departed():
                ego.restrict_to_nominal()
            if s.present(EGO_ID):
                loop.step(s.time)
    kinds = [e.kind for e in loop.events]
    assert kinds[:5] == [
        "blocked",
        "assistance_requested",
        "candidates_ready",
        "operator_decision",
        "executing",
    ]
    assert "resumed" in kinds and arrived
    assert collisions == 0
    chosen = loop.rounds[0].recommended
    assert "opposite_lane" in {mod.parameter for mod in chosen.odd_modifications}
    times = {e.kind: e.time for e in loop.events}
    assert times["operator_decision"] - times["candidates_ready"] == pytest.approx(4.0, abs=0.11)
    assert not brakes, f"road users braked hard: {brakes}"
