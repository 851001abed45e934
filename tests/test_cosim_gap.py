"""Gap acceptance before the oncoming lane, on networks/two_way_single's geometry with a fake
session: the vehicles that can reach the stretch the ego uses count, also those turning into
it at the junction just ahead of it (their route says), and those that turn away do not."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dcpp_sumo.cosim.ego import AutomatedEgo
from dcpp_sumo.cosim.gap import arrival_time
from dcpp_sumo.cosim.session import EGO_ID, VehicleState
from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.planning import Vehicle
from dcpp_sumo.network.segments import load_segment_map
from tests.conftest import NETWORKS, ROOT

NET = NETWORKS / "two_way_single" / "net.net.xml"


class FakeSession:
    """The ego standing at the start of its path on E0_1, and given road users."""

    def __init__(self, others: list[tuple[VehicleState, list[str]]]):
        self.others = others

    def state(self, vid):
        return VehicleState(EGO_ID, "E0_1", 242.5, 0.0, 252.3, -1.6, 90.0, 4.6, 1.9)

    def present(self, vid):
        return vid == EGO_ID

    def neighbours(self, around, radius, exclude=()):
        return [v for v, _ in self.others if math.dist(around, (v.x, v.y)) <= radius]

    def persons(self, around, radius):
        return []

    def route_ahead(self, vid):
        return next(route for v, route in self.others if v.id == vid)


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
    profile = odd.load_profile(ROOT / "odd_profiles" / "urban.toml")
    ego = AutomatedEgo(FakeSession(others), segment_map, profile, Vehicle(), [],
                       route=["Wstub", "E0", "Estub"])  # fmt: skip
    ego._follow(bypass_path())
    assert set(ego.oncoming) == {"-E0_1"}
    stretch = ego.oncoming["-E0_1"]
    assert stretch.exit == pytest.approx(292.8 - 291.6 + 1.0, abs=2.0)  # lane pos where it leaves
    assert ":E_0_0" in stretch.upstream and "-EN_1" in stretch.upstream  # the junction ahead
    _, who = ego._conflict(ego.tracker)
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
