"""Handing the ego back to SUMO in real SUMO: from the oncoming lane, a side road, a junction
lane and a dead end; never an exception (the crash seen on real cities: "ChangeTarget
failed ... destination edge unreachable" from the oncoming edge)."""

from __future__ import annotations

import itertools
import math

import pytest

from dcpp_sumo.cosim.ego import AutomatedEgo
from dcpp_sumo.cosim.manoeuvre import Manoeuvre
from dcpp_sumo.cosim.session import SumoSession, sumo_command
from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.planning import Vehicle
from dcpp_sumo.ids import DEFAULT_EGO_ID
from dcpp_sumo.network.segments import load_segment_map
from tests.conftest import NETWORKS, ROOT

NET = NETWORKS / "two_way_single" / "net.net.xml"
ROUTE = ["Wstub", "E0", "Estub"]
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def segment_map():
    return load_segment_map(NET)


def handed_back_from(tmp_path, segment_map, x, y, yaw, speed=5.0, steps=200, keep=False):
    """Drive the ego by moveToXY to (x, y, yaw) at ``speed``, call resume() until it is done
    (at most 5 steps), then let SUMO drive (``keep``: keep it standing where it is, as the
    loop does after a failed hand-back): (the hand-backs, the lanes it was on, its headings
    [rad], whether it arrived)."""
    profile = odd.load_profile(ROOT / "odd_profiles" / "urban.toml")
    command = sumo_command(NET, [], [], seed=1, step_length=0.1, end=60.0, outputs=tmp_path)
    with SumoSession(command) as s:
        s.add_type("av", length=4.6, width=1.9, max_speed=13.9)
        s.add_vehicle(DEFAULT_EGO_ID, ROUTE, depart=0.0, vtype="av")
        s.step()
        ego = AutomatedEgo(s, segment_map, profile, Vehicle(), [], route=ROUTE)
        for i in range(3):  # under remote control, as at the end of a manoeuvre
            d = speed * 0.1 * (i - 2)
            s.move_centre(DEFAULT_EGO_ID, x + d * math.cos(yaw), y + d * math.sin(yaw), yaw, 4.6)
            s.set_speed(DEFAULT_EGO_ID, speed)
            s.step()
        ego.manoeuvre = Manoeuvre(ego.seen, Vehicle(), ego.dynamics, moved=True, pose=(x, y, yaw))
        answers = [ego.resume()]
        while answers[-1].pending and len(answers) < 5:
            s.step()
            answers.append(ego.resume())
        lanes, headings, arrived = [], [], False
        for _ in range(steps):
            if keep:
                ego.stand()
            s.step()
            if DEFAULT_EGO_ID in s.arrived():
                arrived = True
                break
            st = s.state(DEFAULT_EGO_ID)
            lanes.append(st.lane)
            headings.append(st.yaw)
    return answers, lanes, headings, arrived


def test_from_the_oncoming_lane_it_is_not_handed_back_there(tmp_path, segment_map):
    """SUMO would turn it round and drive it off the wrong way: it stays under remote control
    (the loop plans its way back to its lane), facing its way."""
    answers, lanes, headings, arrived = handed_back_from(
        tmp_path, segment_map, 200.0, 1.6, 0.0, steps=50, keep=True
    )
    assert len(answers) == 1 and not answers[0].ok and not answers[0].pending
    assert "against its heading" in answers[0].how
    assert set(lanes) == {"-E0_1"} and not arrived
    assert all(abs(math.remainder(h, 2 * math.pi)) < 0.05 for h in headings)


def test_from_a_junction_lane_it_takes_the_rest_of_its_route(tmp_path, segment_map):
    answers, lanes, _, arrived = handed_back_from(tmp_path, segment_map, 300.0, -1.6, 0.0)
    assert answers[-1].ok and "rest of the route" in answers[-1].how
    assert arrived and "Estub_1" in lanes


def test_from_a_side_road_sumo_routes_it_to_its_destination(tmp_path, segment_map):
    answers, lanes, _, arrived = handed_back_from(tmp_path, segment_map, 298.4, 30.0, -math.pi / 2)
    assert answers[-1].ok and answers[-1].how == "SUMO's route from -EN to Estub"
    assert arrived and lanes[-1] == "Estub_1"


def test_from_a_dead_end_it_stops_and_says_why(tmp_path, segment_map):
    answers, lanes, _, arrived = handed_back_from(
        tmp_path, segment_map, -30.0, 1.6, math.pi, steps=100
    )
    last = answers[-1]
    assert not last.ok and not last.pending
    assert "no continuation from -Wstub_1" in last.how and "unreachable" in last.how
    assert not arrived and set(lanes) == {"-Wstub_1"}  # it stands there (stopped safely)


def test_past_a_car_on_its_own_lane_sumo_drives_it_on(tmp_path, segment_map):
    """moveToXY carried the ego past a standing car without leaving the lane (as on an
    off-road strip, which is no SUMO lane): after the hand-back SUMO must not take that car
    for its leader (it stopped the ego at -9 m/s² and drove it backwards)."""
    profile = odd.load_profile(ROOT / "odd_profiles" / "urban.toml")
    command = sumo_command(NET, [], [], seed=1, step_length=0.1, end=60.0, outputs=tmp_path)
    with SumoSession(command) as s:
        s.add_type("car", length=4.6, width=1.9, max_speed=13.9)
        s.add_type("av", length=4.6, width=1.9, max_speed=13.9)
        s.add_vehicle("parked", ["E0", "Estub"], depart=0.0, vtype="car", depart_pos="90",
                      depart_lane="1")  # fmt: skip
        s.park("parked", "E0_1", 100.0, 10_000.0)
        s.add_vehicle(DEFAULT_EGO_ID, ROUTE, depart=0.0, vtype="av")
        for _ in range(50):
            s.step()
        ego = AutomatedEgo(s, segment_map, profile, Vehicle(), ["parked"], route=ROUTE)
        x = 80.0
        while x < 125.0:  # along E0_1 through the parked car's place (SUMO keeps it on E0_1)
            s.move_centre(DEFAULT_EGO_ID, x, -1.6, 0.0, 4.6)
            s.set_speed(DEFAULT_EGO_ID, 5.0)
            s.step()
            x += 0.5
        ego.manoeuvre = Manoeuvre(ego.seen, Vehicle(), ego.dynamics, moved=True)
        assert ego.resume().ok
        positions, leaders = [], []
        for _ in range(20):
            s.step()
            positions.append(s.state(DEFAULT_EGO_ID).pos)
            leaders.append(s.leader(DEFAULT_EGO_ID, 50.0))
    assert all(b > a for a, b in itertools.pairwise(positions))  # forwards
    assert set(leaders) == {None}
