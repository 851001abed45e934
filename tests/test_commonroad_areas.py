"""Imported CommonRoad lanelets that are areas beside a lane (``dcpp_sumo.commonroad.areas``):
an off-road strip our export wrote comes back as an off-road area beside its lane, so the
planner finds the bypass over it again; a scenario made elsewhere gets the same reading."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

warnings.filterwarnings("ignore", "Call to deprecated create function", DeprecationWarning)
pytest.importorskip("commonroad", reason="the commonroad extra is not installed")
pytest.importorskip("commonroad_dc", reason="the commonroad extra is not installed")

from commonroad.scenario.lanelet import Lanelet, LaneletNetwork, LaneletType  # noqa: E402

from dcpp_sumo import cli  # noqa: E402
from dcpp_sumo.commonroad import importer, lanelets  # noqa: E402
from tests.conftest import ROOT, shared_network  # noqa: E402

PROFILE = ROOT / "odd_profiles" / "urban.toml"
LANE = "-166506065.49_0"
"""A one-way street of Hamburg's test field: a car parked in its middle is passed only over
the off-road strip on its right (the co-simulation's candidate at this request)."""


def modifications(doc):
    return [{m["parameter"] for m in c["odd_modifications"]} for c in doc["candidates"]]


def test_an_exported_off_road_bypass_is_found_again_after_the_import(tmp_path):
    net = shared_network("TAVF-Hamburg/network.net.xml.gz")
    cands = tmp_path / "c.json"
    base = ["plan", "--net", str(net), "--odd", str(PROFILE), f"--ego={LANE}:40"]
    assert cli.main([*base, f"--obstacle={LANE}:55.81", "--out", str(cands)]) == 0
    assert {"off_road"} in modifications(json.loads(cands.read_text()))
    out = tmp_path / "cr"
    assert cli.main(["export", "commonroad", str(cands), "--net", str(net), "--out", str(out)]) == 0
    scene = out / "c" / "scenario.xml"
    meta = json.loads((out / "c" / "meta.json").read_text())
    strip = f"off_road:{LANE.rsplit('_', 1)[0]}:right"
    request = importer.request_of(scene, 4.6)
    imported = request.segment_map[lanelets.segment_id(meta["lanelets"][strip])]
    assert imported.kind == "off_road" and imported.attributes == {"off_road"}
    assert imported.host_lane == lanelets.segment_id(meta["lanelets"][LANE])
    again = tmp_path / "again.json"
    code = cli.main(["plan", "--commonroad", str(scene), "--odd", str(PROFILE), "--out",
                     str(again)])  # fmt: skip
    assert code == 0
    assert {"off_road"} in modifications(json.loads(again.read_text()))


def lanelet(lid, y0, y1, types, **kw):
    """A straight lanelet from x = 0 to 40 between y0 (right) and y1 (left), heading +x."""
    x = np.linspace(0.0, 40.0, 5)
    right, left = np.c_[x, np.full(5, y0)], np.c_[x, np.full(5, y1)]
    return Lanelet(left, (left + right) / 2, right, lid, lanelet_type=set(types), **kw)


def imported(*items):
    network = LaneletNetwork()
    for ll in items:
        network.add_lanelet(ll)
    return lanelets.to_segment_map(network, "made elsewhere")


def test_a_foreign_area_lanelet_beside_a_lane_is_an_area_of_that_lane():
    m = imported(
        lanelet(1, 0.0, 3.2, {LaneletType.URBAN}),
        lanelet(2, -1.0, 0.0, {LaneletType.BORDER}),  # beside lane 1, no relation written
        lanelet(3, 3.2, 5.7, {LaneletType.PARKING}),
        lanelet(4, 10.0, 11.0, {LaneletType.BORDER}),  # beside no lane
    )
    strip, parking, alone = m["lanelet2"], m["lanelet3"], m["lanelet4"]
    assert (strip.kind, strip.host_lane, strip.attributes) == ("off_road", "lanelet1", {"off_road"})
    assert strip.host_range == pytest.approx((0.0, 40.0))
    assert (parking.kind, parking.host_lane, parking.attributes) == (
        "parking_area", "lanelet1", {"parking"},
    )  # fmt: skip
    assert (alone.kind, alone.host_lane) == ("lane", None)
    assert (m["lanelet1"].kind, m["lanelet1"].host_lane) == ("lane", None)


def test_area_types_with_lane_relations_stay_lanes():
    m = imported(
        lanelet(1, 0.0, 3.2, {LaneletType.URBAN}, adjacent_right=2,
                adjacent_right_same_direction=True),
        lanelet(2, -3.0, 0.0, {LaneletType.SHOULDER}, adjacent_left=1,
                adjacent_left_same_direction=True),  # a hard shoulder: a lane neighbour
        lanelet(3, 3.2, 5.7, {LaneletType.PARKING}, successor=[5]),  # a parking lane
        lanelet(5, 3.2, 5.7, {LaneletType.PARKING}, predecessor=[3]),
        lanelet(6, -6.0, -3.0, {LaneletType.SIDEWALK}),  # not an area type
    )  # fmt: skip
    for sid in ("lanelet2", "lanelet3", "lanelet5", "lanelet6"):
        assert (m[sid].kind, m[sid].host_lane) == ("lane", None), sid
    assert m.right["lanelet1"].segment == "lanelet2"


def test_an_area_drawn_the_other_way_is_turned_to_its_lane():
    drawn = lanelet(2, -1.0, 0.0, {LaneletType.BORDER})
    back = Lanelet(drawn.right_vertices[::-1], drawn.center_vertices[::-1],
                   drawn.left_vertices[::-1], 2, lanelet_type={LaneletType.BORDER})  # fmt: skip
    m = imported(lanelet(1, 0.0, 3.2, {LaneletType.URBAN}), back)
    strip = m["lanelet2"]
    assert (strip.kind, strip.host_lane) == ("off_road", "lanelet1")
    assert strip.centerline.coords[0] == pytest.approx((0.0, -0.5))
    assert strip.left.coords[0] == pytest.approx((0.0, 0.0))  # the side facing the lane
    assert strip.host_range == pytest.approx((0.0, 40.0))


def road_user(oid, speeds):
    """A car at the origin heading +x with ``speeds`` [m/s] at steps 0, 1, ... (dt 0.1 s)."""
    from commonroad.geometry.shape import Rectangle
    from commonroad.prediction.prediction import TrajectoryPrediction
    from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType
    from commonroad.scenario.state import InitialState, KSState
    from commonroad.scenario.trajectory import Trajectory

    x = np.concatenate([[0.0], np.cumsum(np.asarray(speeds[:-1]) * 0.1)])
    states = [KSState(time_step=k, position=np.array([x[k], 0.0]), velocity=v, orientation=0.0,
                      steering_angle=0.0) for k, v in enumerate(speeds)]  # fmt: skip
    first = InitialState(
        time_step=0, position=states[0].position, velocity=speeds[0], orientation=0.0,
        yaw_rate=0.0, slip_angle=0.0, acceleration=0.0,
    )  # fmt: skip
    shape = Rectangle(4.6, 1.9)
    prediction = TrajectoryPrediction(Trajectory(1, states[1:]), shape)
    return DynamicObstacle(oid, ObstacleType.CAR, shape, first, prediction)


def test_a_road_user_standing_at_the_start_but_moving_later_is_traffic_not_an_obstacle():
    assert importer.parked(road_user(1, [0.0] * 50))
    queued = road_user(2, [0.0] * 30 + [1.0] * 20)  # waits behind the ego, then drives on
    assert not importer.parked(queued)
    assert not importer.parked(road_user(3, [2.0] * 50))


def test_a_strip_between_its_lane_and_a_lane_the_other_way_is_its_own_lanes():
    other = lanelet(3, -4.2, -0.9, {LaneletType.URBAN})  # overlaps the strip by 0.1 m
    back = Lanelet(other.right_vertices[::-1], other.center_vertices[::-1],
                   other.left_vertices[::-1], 3, lanelet_type={LaneletType.URBAN})  # fmt: skip
    m = imported(
        lanelet(1, 0.0, 3.2, {LaneletType.URBAN}), lanelet(2, -1.0, 0.0, {LaneletType.BORDER}), back
    )
    assert (m["lanelet2"].kind, m["lanelet2"].host_lane) == ("off_road", "lanelet1")
