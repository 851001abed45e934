"""The libsumo session against real SUMO: parking, stopping behind it, driving the ego by XY."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from dcpp_sumo.cosim.controller import PathTracker, speed_profile
from dcpp_sumo.cosim.lane_users import LaneUser
from dcpp_sumo.cosim.session import SumoSession, sumo_command
from dcpp_sumo.dcpp import candidates, odd
from dcpp_sumo.dcpp.drivable import lane_obstacle
from dcpp_sumo.dcpp.routing import Location
from dcpp_sumo.ids import DEFAULT_EGO_ID
from dcpp_sumo.network.segments import load_segment_map
from tests.conftest import NETWORKS, ROOT

NET = NETWORKS / "two_way_single" / "net.net.xml"
pytestmark = pytest.mark.slow


@pytest.fixture
def session(tmp_path):
    command = sumo_command(NET, [], [], seed=1, step_length=0.1, end=300.0, outputs=tmp_path)
    with SumoSession(command) as s:
        s.add_type("av", length=4.6, width=1.9, max_speed=13.9, lcOpposite="0")
        s.add_vehicle(
            "parked", ["E0", "Estub"], depart=0.0, vtype="av", depart_pos="90", depart_lane="1"
        )
        s.park("parked", "E0_1", 100.0, 1000.0)
        s.add_vehicle(DEFAULT_EGO_ID, ["Wstub", "E0", "Estub"], depart=1.0, vtype="av")
        yield s


def run_until(session, predicate, limit=120.0):
    while session.time < limit:
        session.step()
        if predicate():
            return True
    return False


def test_ego_stops_behind_the_parked_car(session):
    assert run_until(session, lambda: session.present(DEFAULT_EGO_ID))
    session.set_lane_change_param(DEFAULT_EGO_ID, "lcOpposite", 0)  # no overtaking on its own
    run_until(session, lambda: session.time > 60)
    ego = session.state(DEFAULT_EGO_ID)
    assert ego.lane == "E0_1" and ego.speed < 0.1
    assert 95.0 - 3.5 < ego.pos < 95.0  # the parked car's rear is at 95 m
    cx, cy = ego.centre
    assert math.hypot(cx - ego.x, cy - ego.y) == pytest.approx(2.3)


def test_drive_the_ego_through_the_oncoming_lane_and_hand_back(session, tmp_path):
    run_until(session, lambda: session.present(DEFAULT_EGO_ID))
    session.set_lane_change_param(DEFAULT_EGO_ID, "lcOpposite", 0)
    run_until(session, lambda: session.time > 60)
    m = load_segment_map(NET)
    profile = odd.load_profile(ROOT / "odd_profiles" / "urban.toml")
    ego = session.state(DEFAULT_EGO_ID)
    result = candidates.find_path_candidates(
        m,
        [lane_obstacle(m, "E0_1", 100.0, 5.0)],
        profile,
        Location("E0_1", ego.pos),
        Location("E0_1", 140.0),
        seed=1,
    )
    poses = result.recommended.path.poses
    tracker = PathTracker(poses, speed_profile(poses, np.full(len(poses), 5.6), 2.0, 3.0))
    lanes = set()
    while not tracker.done and session.time < 200:
        x, y, yaw, _ = tracker.advance(0.1)
        session.move_centre(DEFAULT_EGO_ID, x, y, yaw, 4.6)
        session.step()
        lanes.add(session.state(DEFAULT_EGO_ID).lane)
        assert session.collisions() == 0
    assert tracker.done
    assert "-E0_1" in lanes  # mapped onto the oncoming lane (keepRoute 6)
    session.set_route(DEFAULT_EGO_ID, ["E0", "Estub"])
    session.set_speed(DEFAULT_EGO_ID, -1)
    assert run_until(session, lambda: DEFAULT_EGO_ID in session.arrived(), limit=260.0)


def test_lane_users_are_the_neighbours_on_those_lanes(tmp_path):
    """The vehicles on some lanes from SUMO's lists of the lanes' vehicles (the gap acceptance
    and the holds) are those all neighbours' positions and lanes give, lane by lane in the
    order asked for; a name that is no SUMO lane has none; a command changes nothing of what
    libsumo shows before the next step."""
    demand = ROOT / "benchmarks" / "grid_town_300.rou.xml"
    command = sumo_command(NETWORKS / "grid_town" / "net.net.xml", [demand], [], seed=42,
                           step_length=0.1, end=100.0, outputs=tmp_path)  # fmt: skip
    with SumoSession(command) as s:
        assert run_until(s, lambda: s.time >= 60.0)
        everyone = s.neighbours((0.0, 0.0), 1e6)
        assert len(everyone) > 100
        x, y = np.mean([(v.x, v.y) for v in everyone], axis=0)
        every = s.neighbours((x, y), 150.0, (everyone[0].id,))
        on = sorted({v.lane for v in every})
        lanes = ["no_such_lane", *on[::2], *(v.lane for v in everyone if v.lane.startswith(":"))]
        lanes = list(dict.fromkeys(lanes))
        users = list(s.lane_users((x, y), 150.0, lanes, (everyone[0].id,)))
        want = [LaneUser(v.id, v.lane, v.pos, v.speed, v.length) for v in every if v.lane in lanes]
        assert len(users) > 20 and any(u.lane.startswith(":") for u in users)
        assert sorted(users, key=lambda u: u.id) == sorted(want, key=lambda u: u.id)
        index = [lanes.index(u.lane) for u in users]
        assert index == sorted(index)
        first = next(s.lane_users((x, y), 150.0, lanes, (everyone[0].id,)))
        assert first == users[0]
        s.set_speed(first.id, 0.0)
        assert list(s.lane_users((x, y), 150.0, lanes, (everyone[0].id,))) == users


def test_neighbours_are_the_vehicles_states_in_the_order_of_sumos_ids(session):
    """The neighbours are the vehicles' states as :meth:`state` reads them, in the order of
    SUMO's ids (the holds' release order depends on it)."""
    assert run_until(session, lambda: session.present(DEFAULT_EGO_ID) and session.time > 30)
    ego = session.state(DEFAULT_EGO_ID)
    every = session.neighbours((ego.x, ego.y), 300.0, (DEFAULT_EGO_ID,))
    assert every and every == [session.state(v.id) for v in every]
    assert [v.id for v in every] == sorted(v.id for v in every)


CLOSED_WHILE_PLACED = """
import sys
from pathlib import Path
from dcpp_sumo.cosim.session import SumoSession, sumo_command
for i in range(3):
    command = sumo_command(sys.argv[1], [], [], seed=1, step_length=0.1, end=300.0,
                           outputs=Path(sys.argv[2]) / str(i))
    with SumoSession(command) as s:
        s.add_type("av", length=4.6, width=1.9, max_speed=13.9)
        for k in range(40 * i):  # other vehicles first: the memory of the last run is reused
            s.add_vehicle(f"bg{k}", ["Wstub", "E0", "Estub"], depart=k * 0.2, vtype="av")
        s.add_vehicle("ego", ["Wstub", "E0", "Estub"], depart=5.0 + 10 * i, vtype="av")
        while not s.present("ego"):
            s.step()
        s.step()
        x, y = s.state("ego").centre
        s.move_centre("ego", x + 1.0, y, 0.0, 4.6)  # the run ends with the placement pending
        s.set_speed("ego", 5.0)
print("three runs")
"""


def test_runs_one_after_another_in_a_process_survive_a_placement_left_at_the_end(tmp_path):
    """libsumo keeps the vehicles placed by moveToXY in a table of the process that only the
    next step empties; a simulation closed with one pending made the next simulation of the
    process crash (SIGSEGV) once a vehicle of the same id existed (a console study's
    sittings)."""
    for i in range(3):
        (tmp_path / str(i)).mkdir()
    done = subprocess.run([sys.executable, "-c", CLOSED_WHILE_PLACED, str(NET), str(tmp_path)],
                          capture_output=True, text=True, cwd=ROOT, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    assert "three runs" in done.stdout


def test_the_radius_queries_of_a_watched_vehicle_give_what_a_scan_of_all_gives(tmp_path):
    """While SUMO collects the road users around a vehicle, its radius queries look only at
    those: the same vehicles in the same order as from every vehicle's position, at every
    step, up to the watch's radius (grid_town with its 300-car benchmark demand)."""
    net = NETWORKS / "grid_town" / "net.net.xml"
    demand = ROOT / "benchmarks" / "grid_town_300.rou.xml"
    command = sumo_command(net, [demand], [], seed=3, step_length=0.5, end=900.0,
                           outputs=tmp_path)  # fmt: skip
    with SumoSession(command) as s:
        while s.time < 400.0:
            s.step()
        watched = s.departed()[0] if s.departed() else None
        while watched is None:
            s.step()
            watched = next(iter(s.departed()), None)
        s.watch_around(watched, 60.0)
        compared = 0
        while s.present(watched) and s.time < 600.0:
            s.step()
            if not s.present(watched):
                break
            me = s.state(watched)
            for radius in (12.0, 30.0, 45.0, 59.0, 80.0):  # 80: beyond the watch (all read)
                seen = [v.id for v in s.neighbours((me.x, me.y), radius, (watched,), watched)]
                scan = [v.id for v in s.neighbours((me.x, me.y), radius, (watched,))]
                assert seen == scan, (s.time, radius)
                compared += bool(scan)
            own, ids, _ = s.around(watched, 30.0)
            near = [v.id for v in s.neighbours((me.x, me.y), 30.0, (watched,))]
            assert own is not None and sorted(ids) == near  # the safety check's 30 m
        assert compared > 100  # it met traffic


def test_an_obstacle_held_up_before_its_stop_drives_on_when_its_time_is_over(tmp_path):
    """An obstacle inserted behind a vehicle standing where it is to stop never reaches its
    stop; when its time is over it drives on (libsumo's resume refused it: a city run of an
    hour failed on Hamburg)."""
    command = sumo_command(NET, [], [], seed=1, step_length=0.1, end=300.0, outputs=tmp_path)
    with SumoSession(command) as s:
        s.add_type("car", length=4.6, width=1.9, max_speed=13.9)
        s.add_vehicle("standing", ["E0"], depart=0.0, vtype="car", depart_pos="100",
                      depart_lane="1")  # fmt: skip
        s.park("standing", "E0_1", 101.0, 1000.0)
        s.add_vehicle("obstacle", ["E0"], depart=1.0, vtype="car", depart_pos="90",
                      depart_lane="1")  # fmt: skip
        s.park("obstacle", "E0_1", 103.0, 1000.0)  # its stop is taken: it cannot get there
        while s.time < 20.0:
            s.step()
        held_at = s.state("obstacle").pos
        assert held_at < 98.0  # held up behind the standing car
        s.resume("obstacle")  # its time is over
        s.resume("standing")
        while s.present("obstacle") and s.time < 120.0:
            s.step()
        assert not s.present("obstacle")  # drove on to the end of its route
