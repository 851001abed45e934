"""The CommonRoad reactive planner as the benchmark drives it (dcpp_sumo.commonroad.reactive):
it leaves standstill towards its desired speed, samples laterally to the oncoming lane's
centre, keeps its frame past the goal, and its cached collision checker gives the verdicts
of the plain one."""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest

warnings.filterwarnings("ignore", "Call to deprecated create function", DeprecationWarning)
pytest.importorskip("commonroad_rp", reason="the commonroad extra is not installed")

import commonroad_dc.pycrcc as pycrcc  # noqa: E402
from commonroad.common.file_reader import CommonRoadFileReader  # noqa: E402
from commonroad.scenario.lanelet import LaneletType  # noqa: E402

from dcpp_sumo.commonroad import reactive  # noqa: E402
from tests import real_streets  # noqa: E402
from tests.urban_export import export_urban_scene  # noqa: E402


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """The urban street, the ego standing 8 m behind a parked car, exported to CommonRoad."""
    folder = export_urban_scene(tmp_path_factory.mktemp("reactive"), 47)
    scenario, problems = CommonRoadFileReader(str(folder / "scenario.xml")).open()
    return scenario, problems.planning_problem_dict[1]


def test_it_leaves_standstill_towards_the_desired_speed(scene):
    scenario, problem = scene
    assert problem.initial_state.velocity == 0.0
    planner = reactive.planner_for(scenario, copy.deepcopy(problem), *real_streets.VEHICLE)
    optimal, why = reactive.plan_cycle(planner)
    assert why is None
    assert planner.cost_function.desired_speed == reactive.DESIRED_SPEED
    speeds = [s.velocity for s in optimal[0].state_list]
    assert max(speeds) > 1.0  # not the standstill trajectory (desired speed 0 at 0 m/s)


def test_lateral_range_is_the_start_lanes_width(scene):
    scenario, problem = scene
    xy = problem.initial_state.position
    network = scenario.lanelet_network
    lanes = [network.find_lanelet_by_id(i) for i in network.find_lanelet_by_position([xy])[0]]
    lanes = [ll for ll in lanes if LaneletType.URBAN in ll.lanelet_type]
    assert lanes  # the start is on a driving lane
    width = np.linalg.norm(lanes[0].left_vertices - lanes[0].right_vertices, axis=1)
    assert width.min() - 1e-6 <= reactive.lateral_range(scenario, problem) <= width.max() + 1e-6
    config = reactive.configuration(scenario, problem, *real_streets.VEHICLE)
    assert (
        config.sampling.d_max == -config.sampling.d_min == reactive.lateral_range(scenario, problem)
    )


def test_the_reference_path_is_extended_past_both_ends():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]])
    out = reactive.extended(path, 3.0)
    assert out[:3].tolist() == [[-3.0, 0.0], [-2.0, 0.0], [-1.0, 0.0]]
    assert out[3:6].tolist() == path.tolist()
    assert out[-1].tolist() == pytest.approx([2.0 + 3.0, 1.0 + 3.0])


def test_the_slice_cache_gives_the_plain_checkers_verdicts(scene):
    scenario, problem = scene
    planner = reactive.planner_for(scenario, copy.deepcopy(problem), *real_streets.VEHICLE)
    cached = planner.collision_checker
    assert isinstance(cached, reactive.SliceCache)
    x, y = problem.initial_state.position
    obstacle = scenario.static_obstacles[0].occupancy_at_time(0).shape.center
    for px, py in [(x, y), tuple(obstacle), ((x + obstacle[0]) / 2, (y + obstacle[1]) / 2)]:
        box = pycrcc.RectOBB(2.3, 0.95, problem.initial_state.orientation, px, py)
        for k in (0, 5, 0):
            assert cached.time_slice(k).collide(box) == cached.checker.time_slice(k).collide(box)
    assert cached.time_slice(3) is cached.time_slice(3)
