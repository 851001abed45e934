"""Gap acceptance before the oncoming lane, on networks/two_way_single's geometry with a fake
session: the vehicles that can reach the stretch the ego uses count, also those turning into
it at the junction just ahead of it (their route says), and those that turn away do not."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dcpp_sumo.cosim import gap
from dcpp_sumo.cosim.gap import ONCOMING_MARGIN, OncomingStretch, arrival_time
from dcpp_sumo.cosim.manoeuvre import Dynamics, Manoeuvre
from dcpp_sumo.cosim.perception import Perception
from dcpp_sumo.cosim.session import VehicleState
from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.planning import Vehicle
from dcpp_sumo.ids import DEFAULT_EGO_ID
from dcpp_sumo.network.segments import load_segment_map
from tests.conftest import NETWORKS, ROOT

NET = NETWORKS / "two_way_single" / "net.net.xml"


class FakeSession:
    """The ego standing at the start of its path on E0_1, and given road users."""

    def __init__(self, others: list[tuple[VehicleState, list[str]]]):
        self.others = others

    def state(self, vid):
        return VehicleState(DEFAULT_EGO_ID, "E0_1", 242.5, 0.0, 252.3, -1.6, 90.0, 4.6, 1.9)

    def present(self, vid):
        return vid == DEFAULT_EGO_ID

    def neighbours(self, around, radius, exclude=(), of=None):
        return [v for v, _ in self.others if math.dist(around, (v.x, v.y)) <= radius]

    def lane_users(self, around, radius, lanes, exclude=()):  # lane by lane, as SUMO's
        near = self.neighbours(around, radius, exclude)
        return iter([v for lane in lanes for v in near if v.lane == lane])

    def persons(self, around, radius):
        return []

    def route_ahead(self, vid):
        return next(route for v, route in self.others if v.id == vid)

    def set_speed_mode(self, vid, mode):  # taking the ego over when it moves
        return 31

    def move_centre(self, vid, x, y, yaw, length):
        self.moved_to = (x, y)

    def set_speed(self, vid, speed):
        return None


def bypass_path() -> np.ndarray:
    """Centre poses from x = 250 on E0_1 into the oncoming lane -E0_1 and back before the
    junction E (x = 292.8)."""
    x = np.arange(250.0, 292.0, 0.4)
    y = np.interp(x, [250.0, 262.0, 280.0, 291.6], [-1.6, 1.6, 1.6, -1.6])
    yaw = np.arctan2(np.gradient(y), np.gradient(x))
    return np.column_stack([x, y, yaw, np.ones(len(x))])


def car(vid, lane, pos, speed, x, y, angle) -> VehicleState:
    return VehicleState(vid, lane, pos, speed, x, y, angle, 4.6, 1.9)


@pytest.fixture(scope="module")
def segment_map():
    return load_segment_map(NET)


def holds(segment_map, others) -> tuple[str, ...]:
    """Start the bypass and drive its first step: who holds the ego (it stands then)."""
    profile = odd.load_profile(ROOT / "odd_profiles" / "urban.toml")
    seen = Perception(FakeSession(others), segment_map, profile, DEFAULT_EGO_ID, [],
                      route=["Wstub", "E0", "Estub"])  # fmt: skip
    m = Manoeuvre(seen, Vehicle(), Dynamics())
    m.follow(bypass_path())
    assert set(m.oncoming) == {"-E0_1"}
    stretch = m.oncoming["-E0_1"]
    assert stretch.exit == pytest.approx(292.8 - 291.6 + 1.0, abs=2.0)  # lane pos where it leaves
    assert ":E_0_0" in stretch.upstream and "-EN_1" in stretch.upstream  # the junction ahead
    _, who = m.conflict()
    return who


def test_a_car_turning_in_from_the_side_road_ahead_counts(segment_map):
    side = car("side", "-EN_1", 40.0, 10.0, 298.4, 20.0, 180.0)  # 12.8 m before the junction
    assert holds(segment_map, [(side, ["-EN", "-E0", "-Wstub"])]) == ("side",)


def test_a_car_on_the_side_road_turning_away_does_not(segment_map):
    side = car("side", "-EN_1", 40.0, 10.0, 298.4, 20.0, 180.0)
    assert holds(segment_map, [(side, ["-EN", "ES"])]) == ()


def test_a_standing_car_on_the_side_road_may_start_and_counts(segment_map):
    """A car waiting at the junction: its arrival counts from rest at its acceleration."""
    side = car("side", "-EN_1", 50.0, 0.0, 298.4, 10.0, 180.0)
    assert holds(segment_map, [(side, ["-EN", "-E0", "-Wstub"])]) == ("side",)


def test_oncoming_traffic_counts_and_traffic_going_away_does_not(segment_map):
    near = car("near", "-Estub_1", 40.0, 13.9, 320.0, 1.6, 270.0)
    away = car("away", "Estub_1", 10.0, 13.9, 317.2, -1.6, 90.0)
    assert holds(segment_map, [(near, ["-Estub", "-E0"]), (away, ["Estub"])]) == ("near",)


def test_arrival_time_accelerates_from_the_speed_now():
    assert arrival_time(100.0, 10.0, 10.0) == pytest.approx(10.0)
    assert arrival_time(2.6 / 2, 0.0, 13.9, accel=2.6) == pytest.approx(1.0)
    assert arrival_time(50.0, 0.0, 13.9) < 50.0 / 6.95 + 1e-9  # faster than the mean speed


# --- the pure rules (cosim/gap.py) ------------------------------------------------------------

STRETCH = OncomingStretch(entry=60.0, exit=40.0, path_entry=5.0, path_exit=30.0,
                          upstream={"lane": 0.0, "before": 30.0, "side": 12.0})  # fmt: skip
LENGTHS = {"lane": 100.0, "before": 80.0, "side": 50.0}


def to_exit(lane, pos, heads_into=True):
    return gap.distance_to_exit(lane, pos, 4.6, "lane", STRETCH, LENGTHS.__getitem__,
                                lambda: heads_into)  # fmt: skip


def test_the_gap_is_accepted_only_when_the_vehicle_arrives_a_margin_after_the_ego_left():
    """The ego leaves the stretch in 6 s: a car at a steady 10 m/s (lane speed 10) accepts the
    gap only when it arrives at least ONCOMING_MARGIN later, i.e. from 100 m on."""
    need = gap.leave_time(6.0)
    assert need == 6.0 + ONCOMING_MARGIN == 10.0
    assert gap.rejects_gap(99.0, 10.0, 10.0, need)  # there at 9.9 s: it would meet the ego
    assert gap.rejects_gap(61.0, 10.0, 10.0, need)  # there 0.1 s after the ego: no margin
    assert not gap.rejects_gap(101.0, 10.0, 10.0, need)  # there at 10.1 s: the gap is taken
    assert not gap.rejects_gap(1000.0, 10.0, 10.0, need)


def test_a_vehicle_in_the_stretch_always_rejects_the_gap():
    assert gap.rejects_gap(0.0, 0.0, 10.0, 0.0)
    assert gap.rejects_gap(-5.0, 0.0, 10.0, 0.0)


def test_a_standing_vehicle_may_start_so_it_counts_from_rest_at_its_acceleration():
    """Standing 30 m before the exit on a 13.9 m/s lane: it needs √(2·30/2.6) ≈ 4.8 s."""
    t = math.sqrt(2.0 * 30.0 / gap.OTHERS_ACCEL)
    assert gap.rejects_gap(30.0, 0.0, 13.9, t + 0.1)
    assert not gap.rejects_gap(30.0, 0.0, 13.9, t - 0.1)


def test_distance_to_exit_along_the_lane_upstream_and_from_a_side_road():
    assert to_exit("lane", 10.0) == pytest.approx(30.0)  # on the lane, before the stretch
    assert to_exit("lane", 50.0) == pytest.approx(-10.0)  # in the stretch (≤ 0)
    assert to_exit("lane", 62.0) == pytest.approx(-22.0)  # its rear still in the stretch
    assert to_exit("lane", 70.0) is None  # gone by: its rear past the entry
    assert to_exit("before", 70.0) == pytest.approx(30.0 + 10.0 + 40.0)
    assert to_exit("side", 45.0) == pytest.approx(12.0 + 5.0 + 40.0)
    assert to_exit("side", 45.0, heads_into=False) is None  # its route turns away
    assert to_exit("elsewhere", 1.0) is None  # not upstream


def test_distance_to_exit_asks_for_the_route_only_off_the_lane():
    asked = []
    args = ("lane", STRETCH, LENGTHS.__getitem__, lambda: asked.append(1) or False)
    assert gap.distance_to_exit("lane", 10.0, 4.6, *args) == pytest.approx(30.0)
    assert not asked
    assert gap.distance_to_exit("side", 10.0, 4.6, *args) is None and asked


def test_the_route_is_asked_only_when_the_distance_would_count():
    """With ``counts``, a vehicle off the lane whose distance would not count is None without
    its route being asked; one whose distance counts is asked, and None when it turns away."""
    asked = []
    args = ("lane", STRETCH, LENGTHS.__getitem__, lambda: asked.append(1) or True)
    far = gap.distance_to_exit("side", 45.0, 4.6, *args, counts=lambda d: d < 50.0)
    assert far is None and not asked  # 57 m: would not count
    near = gap.distance_to_exit("side", 45.0, 4.6, *args, counts=lambda d: d < 60.0)
    assert near == pytest.approx(12.0 + 5.0 + 40.0) and asked
    turns = ("lane", STRETCH, LENGTHS.__getitem__, lambda: False)
    assert gap.distance_to_exit("side", 45.0, 4.6, *turns, counts=lambda d: True) is None


def test_once_in_the_lane_drivers_who_would_meet_the_ego_are_held():
    assert gap.meets_ego(50.0, 10.0, 10.0, leave=6.0, held=False)  # there at 5 s < 6 s
    assert not gap.meets_ego(70.0, 10.0, 10.0, leave=6.0, held=False)
    assert gap.meets_ego(70.0, 10.0, 10.0, leave=6.0, held=True)  # held stays held
    assert gap.meets_ego(1000.0, 10.0, 10.0, leave=math.inf, held=False)  # the ego stands


def test_hold_cap_stops_a_driver_at_its_stop_point():
    cap, limits = gap.hold_cap(24.0, 10.0)  # 10²/(2·3) = 16.7 m ≤ 24 m: comfortable
    assert cap == pytest.approx(12.0) and not limits  # 12 ≥ 10 + 0.5: no need to hold it
    cap, limits = gap.hold_cap(18.0, 10.0)
    assert cap == pytest.approx(math.sqrt(108.0)) and limits  # 10.39 < 10.5
    assert gap.hold_cap(10.0, 10.0) == (0.0, True)  # too close: stop as hard as SUMO lets it
    assert gap.hold_cap(-1.0, 0.0) == (0.0, True)


def test_upstream_lanes_are_the_nearest_ways_within_the_range():
    preds = {"lane": ["a", "b"], "a": ["c"], "b": ["c"], "c": ["far"]}
    lengths = {"lane": 100.0, "a": 30.0, "b": 10.0, "c": 300.0, "far": 10.0}
    found = gap.upstream_lanes("lane", preds, lengths.__getitem__, reach=250.0)
    assert found == {"lane": 0.0, "a": 0.0, "b": 0.0, "c": 10.0, "far": 310.0}
    assert "far" not in gap.upstream_lanes("lane", preds, lengths.__getitem__, reach=5.0)
