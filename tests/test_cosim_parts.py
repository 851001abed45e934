"""The parts of the automated vehicle on networks/two_way_single: the speed caps of a path
(pure, on the real map), keeping the drivers near it in their lanes and holding the traffic
that would meet it (real SUMO through libsumo)."""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np
import pytest

from dcpp_sumo.cosim.caps import MANOEUVRE_MAX_SPEED, oncoming_stretches, speed_caps
from dcpp_sumo.cosim.gap import HOLD_STAND_OFF
from dcpp_sumo.cosim.holds import FOLLOW_GAP, KEEP_LANE_RADIUS, TrafficHold
from dcpp_sumo.cosim.manoeuvre import Dynamics, Manoeuvre
from dcpp_sumo.cosim.perception import Perception
from dcpp_sumo.cosim.session import SumoSession, sumo_command
from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.planning import Vehicle
from dcpp_sumo.ids import DEFAULT_EGO_ID
from dcpp_sumo.network.segments import load_segment_map
from tests.conftest import NETWORKS, ROOT

NET = NETWORKS / "two_way_single" / "net.net.xml"
ROUTE = ["Wstub", "E0", "Estub"]
EAST_END = 292.8  # x [m] where E0 ends (-E0_1 starts there, running west)


@pytest.fixture(scope="module")
def segment_map():
    return load_segment_map(NET)


@pytest.fixture(scope="module")
def profile():
    return odd.load_profile(ROOT / "odd_profiles" / "urban.toml")


def shifted(y_out: float, at: float = 150.0, x0: float = 130.0, x1: float = 240.0) -> np.ndarray:
    """Centre poses east along E0_1 (y = -1.6) from ``x0``, shifted to ``y_out`` between
    x = ``at`` and ``at`` + 12, held to ``at`` + 30, back by ``at`` + 41.6, then on to ``x1``."""
    x = np.arange(x0, x1, 0.4)
    xs = [x0, at, at + 12.0, at + 30.0, at + 41.6, x1]
    y = np.interp(x, xs, [-1.6, -1.6, y_out, y_out, -1.6, -1.6])
    yaw = np.arctan2(np.gradient(y), np.gradient(x))
    return np.column_stack([x, y, yaw, np.ones(len(x))])


def caps_of(segment_map, profile, poses, obstacles=()):
    vehicle = Vehicle()
    stretches = oncoming_stretches(poses, segment_map, vehicle, lambda lane: {lane: 0.0})
    caps = speed_caps(
        poses, segment_map, profile, classes=odd.classify(segment_map, profile),
        stretches=stretches, obstacles=list(obstacles), vehicle=vehicle, max_speed=10.0,
    )  # fmt: skip
    return stretches, caps


def test_the_oncoming_lane_is_driven_at_the_profiles_cap_then_the_lane_speed(segment_map, profile):
    """Through the oncoming lane -E0_1: opposite_lane's 5.6 m/s while the centre is on it,
    the manoeuvre's 8.3 m/s before, the lane's 13.9 m/s capped at the ego's 10 m/s once it is
    a vehicle length past the last pose on the oncoming stretch."""
    poses = shifted(1.6)
    stretches, caps = caps_of(segment_map, profile, poses)
    assert set(stretches) == {"-E0_1"}
    x, y = poses[:, 0], poses[:, 1]
    assert profile.parameters["opposite_lane"].max_speed == 5.6
    assert np.all(caps[y > 0.5] == 5.6)  # the centre well in the oncoming lane
    assert np.all(caps[x < 145.0] == MANOEUVRE_MAX_SPEED)
    exit_x = x[np.flatnonzero(caps < MANOEUVRE_MAX_SPEED).max()]
    assert 185.0 < exit_x < 191.6  # where its footprint leaves -E0_1
    assert np.all(caps[x > exit_x + Vehicle().length + 0.5] == 10.0)


def test_the_sidewalk_is_driven_at_its_cap(segment_map, profile):
    poses = shifted(-4.2)
    stretches, caps = caps_of(segment_map, profile, poses)
    assert not stretches
    assert np.all(caps[poses[:, 1] < -3.6] == 2.8)  # the centre on the sidewalk E0_0


def test_near_an_obstacle_the_manoeuvre_speed_holds(segment_map, profile):
    """A path along its own lane past a parked car: 8.3 m/s up to a vehicle length past
    where its footprint is within a vehicle length of the car; the lane's speed only then
    (without the car, the manoeuvre's speed throughout)."""
    from shapely.geometry import box

    poses = shifted(-1.6)
    _, free = caps_of(segment_map, profile, poses)
    assert np.all(free == MANOEUVRE_MAX_SPEED)  # nothing special on it: the manoeuvre's speed
    car = box(140.0, -2.5, 144.8, -0.7)
    _, caps = caps_of(segment_map, profile, poses, [car])
    x = poses[:, 0]
    assert np.all(caps[x < 144.8 + 2 * Vehicle().length] == MANOEUVRE_MAX_SPEED)
    assert np.all(caps[x > 144.8 + 4 * Vehicle().length] == 10.0)


@contextmanager
def _session(tmp_path):
    command = sumo_command(NET, [], [], seed=1, step_length=0.1, end=120.0, outputs=tmp_path)
    with SumoSession(command) as s:
        s.add_type("car", length=4.6, width=1.9, max_speed=13.9)
        yield s


@pytest.mark.slow
def test_drivers_near_the_ego_change_no_lane_and_get_their_mode_back(tmp_path, segment_map,
                                                                     profile):  # fmt: skip
    import libsumo

    with _session(tmp_path) as s:
        s.add_vehicle(DEFAULT_EGO_ID, ROUTE[1:], depart=0.0, vtype="car", depart_pos="100")
        s.add_vehicle("near", ["-E0", "-Wstub"], depart=0.0, vtype="car", depart_pos="180")
        s.add_vehicle("far", ["-E0", "-Wstub"], depart=0.0, vtype="car", depart_pos="100")
        s.step()
        default = libsumo.vehicle.getLaneChangeMode("near")
        seen = Perception(s, segment_map, profile, DEFAULT_EGO_ID, [], ROUTE)
        hold = TrafficHold(seen, Vehicle())
        ego = s.state(DEFAULT_EGO_ID)
        others = seen.others(ego, 100.0)
        dist = {v.id: np.hypot(v.x - ego.x, v.y - ego.y) for v in others}
        assert dist["near"] <= KEEP_LANE_RADIUS < dist["far"]
        hold.keep_in_lane(ego, others)
        assert libsumo.vehicle.getLaneChangeMode("near") == 0
        assert libsumo.vehicle.getLaneChangeMode("far") == default
        for _ in range(100):  # "near" drives off west, the ego east
            s.step()
        ego = s.state(DEFAULT_EGO_ID)
        hold.keep_in_lane(ego, seen.others(ego, 100.0))
        assert libsumo.vehicle.getLaneChangeMode("near") == default
        hold.keep_in_lane(ego, [s.state("far")] if s.present("far") else [])
        hold.release()
        assert all(libsumo.vehicle.getLaneChangeMode(v) == default for v in ("near", "far"))


@pytest.mark.slow
def test_the_ego_in_the_oncoming_lane_holds_oncoming_drivers_and_those_behind(
    tmp_path, segment_map, profile
):
    """The ego stands in -E0_1 half-way through its bypass: an oncoming car stops about
    HOLD_STAND_OFF before where the ego's path leaves that lane, a car behind stops FOLLOW_GAP
    behind the place the ego started from; released, the oncoming car drives on."""
    poses = shifted(1.6, at=250.0, x0=250.0, x1=292.0)
    with _session(tmp_path) as s:
        s.add_vehicle(DEFAULT_EGO_ID, ROUTE[1:], depart=0.0, vtype="car", depart_pos="243")
        s.step()
        s.set_speed(DEFAULT_EGO_ID, 0.0)
        seen = Perception(s, segment_map, profile, DEFAULT_EGO_ID, [], ROUTE)
        hold = TrafficHold(seen, Vehicle())
        m = Manoeuvre(seen, Vehicle(), Dynamics())
        m.origin = seen.route_lane(s.state(DEFAULT_EGO_ID))
        m.behind = hold.way_back(m.origin.segment)
        t = m.follow(poses)
        t.s = float(t.along[np.argmin(np.abs(poses[:, 0] - 270.0))])  # in the oncoming lane
        m.moved, m.entered_oncoming, m.driving = True, True, False
        m.place(*t.pose()[:3], 0.0)
        s.step()
        s.add_moving("oncoming", ["-Estub", "-E0", "-Wstub"], s.time + 0.1, "car", 1, 5.0, 13.0)
        s.add_moving("behind", ["E0", "Estub"], s.time + 0.1, "car", 1, 150.0, 10.0)
        held, rows = set(), []
        for _ in range(300):
            m.stand()
            new, _ = hold.hold(m)
            held |= set(new)
            s.step()
            if s.present("oncoming") and s.present("behind"):
                rows.append((s.state("oncoming"), s.state("behind")))
        exit_x = EAST_END - m.oncoming["-E0_1"].exit  # the stretch's exit point, net x
        assert held == {"oncoming", "behind"} and len(rows) > 250
        oncoming, behind = rows[-1]
        assert oncoming.speed < 0.1 and behind.speed < 0.1
        assert min(o.x for o, _ in rows) > exit_x + HOLD_STAND_OFF - 1.0
        assert max(b.pos for _, b in rows) < m.origin.pos - Vehicle().length - FOLLOW_GAP + 1.0
        assert set(hold.release()) == {"oncoming", "behind"} and not hold.held
        for _ in range(20):
            m.stand()
            s.step()
        assert s.state("oncoming").speed > 1.0
