"""Overlay, drivable area and Phase I routes on the bundled networks, with known costs."""

from __future__ import annotations

from dataclasses import replace
from types import MappingProxyType

import pytest

from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.drivable import calculate_drivable_area, lane_obstacle, update_map
from dcpp_sumo.dcpp.routing import Location, NoRoute, find_routes
from dcpp_sumo.errors import InputError
from dcpp_sumo.network.segments import load_segment_map
from tests.conftest import NETWORKS

PROFILES = NETWORKS.parent / "odd_profiles"


@pytest.fixture(scope="module")
def urban():
    folder = NETWORKS / "urban_street"
    return load_segment_map(folder / "net.net.xml", [folder / "urban_street.add.xml"])


def _routes(segment_map, profile, lane, pos, target, **kw):
    overlay = update_map(segment_map, [lane_obstacle(segment_map, lane, pos, 5.0)])
    area = calculate_drivable_area(segment_map, overlay, profile)
    return find_routes(area, Location(lane, pos - 8.5), target, **kw), area


def test_overlay_blocks_an_interval_and_leaves_the_map_alone(urban):
    before = dict(urban.segments)
    overlay = update_map(urban, [lane_obstacle(urban, "E2_1", 60.0, 5.0)])
    assert overlay.blocked["E2_1"] == pytest.approx((53.0, 62.0))  # 55..60 plus 2 m each side
    assert dict(urban.segments) == before


def test_drivable_area_preferences(urban):
    profile = odd.load_profile(PROFILES / "paper.toml")
    area = calculate_drivable_area(urban, update_map(urban, []), profile)
    assert area.preference["E2_2"] == profile.nominal_preference
    assert area.params["E2_0"] == {"sidewalk"} and area.preference["E2_0"] == 3.0
    assert area.preference["parkingArea:pa_E2"] == 4.0 and area.preference["E1_1"] == 5.0
    assert not area.usable("busStop:bs_E1")  # bus stops are not in the paper's O+


def _expected_cost(profile, segment_map, lane, via, p_via, tail):
    gap = (segment_map[lane].width + segment_map[via].width) / 2.0
    return (
        2 * profile.w1 * gap
        + profile.w2 / profile.nominal_preference
        + profile.w2 / p_via
        + profile.w1 * tail
    )


def test_paper_order_parking_before_sidewalk_with_formula_costs(urban):
    profile = odd.load_profile(PROFILES / "paper.toml")
    routes, _ = _routes(urban, profile, "E2_1", 60.0, Location("E2_1", 100.0), k=3)
    assert [r.nodes[1] for r in routes] == ["E2_2", "parkingArea:pa_E2", "E2_0"]
    assert [r.rank for r in routes] == [1, 2, 3]
    assert routes[0].odd_modifications == ()  # the dashed-line lane is nominal
    assert routes[1].parameters == {"parking"} and routes[2].parameters == {"sidewalk"}
    tail = 100.0 - 62.0
    for route, via, p in zip(
        routes, ["E2_2", "parkingArea:pa_E2", "E2_0"], [10.0, 4.0, 3.0], strict=True
    ):
        assert route.cost == pytest.approx(_expected_cost(profile, urban, "E2_1", via, p, tail))
        assert route.cost == pytest.approx(route.distance_cost + route.preference_cost)
    assert routes[1].odd_modifications[0].length_m == pytest.approx(9.0)  # the blocked extent


def test_changing_preferences_changes_the_order(urban):
    profile = odd.load_profile(PROFILES / "paper.toml")
    params = dict(profile.parameters)
    params["sidewalk"] = replace(params["sidewalk"], preference=6.0)
    flipped = replace(profile, parameters=MappingProxyType(params))
    routes, _ = _routes(urban, flipped, "E2_1", 60.0, Location("E2_1", 100.0), k=3)
    assert [r.nodes[1] for r in routes] == ["E2_2", "E2_0", "parkingArea:pa_E2"]


def test_bus_lane_before_solid_line(urban):
    profile = odd.load_profile(PROFILES / "paper.toml")
    routes, _ = _routes(urban, profile, "E1_2", 80.0, Location("E1_2", 120.0), k=3)
    assert routes[0].nodes[1] == "E1_3" and routes[1].parameters == {"bus_lane"}


def test_solid_line_crossing_is_counted(urban):
    profile = odd.load_profile(PROFILES / "paper.toml")
    without_sidewalk = replace(
        profile,
        parameters=MappingProxyType(
            {k: v for k, v in profile.parameters.items() if k != "sidewalk"}
        ),
    )
    routes, _ = _routes(urban, without_sidewalk, "E0_1", 80.0, Location("E0_1", 100.0), k=3)
    solid = [r for r in routes if "solid_line" in r.parameters]
    assert solid and solid[0].nodes == ("E0_1#before", "E0_2", "E0_1#after")
    crossing = {m.parameter: m for m in solid[0].odd_modifications}["solid_line"]
    assert crossing.count == 2


def test_nominal_profile_finds_zero_candidates_on_a_single_lane_street():
    m = load_segment_map(NETWORKS / "two_way_single" / "net.net.xml")
    with pytest.raises(NoRoute, match="Zero candidates found"):
        _routes(m, odd.NOMINAL, "E0_1", 100.0, Location("E0_1", 140.0))
    routes, _ = _routes(
        m, odd.load_profile(PROFILES / "urban.toml"), "E0_1", 100.0, Location("E0_1", 140.0)
    )
    assert routes[0].parameters == {"opposite_lane"}  # the most preferred O+ parameter
    assert {p for r in routes for p in r.parameters} >= {"opposite_lane", "sidewalk"}


def test_routes_are_sorted_loopless_and_distinct(urban):
    profile = odd.load_profile(PROFILES / "urban.toml")
    routes, _ = _routes(urban, profile, "E0_1", 80.0, Location("E1_2", 20.0), k=3)
    costs = [r.cost for r in routes]
    assert costs == sorted(costs)
    for r in routes:
        assert len(set(r.nodes)) == len(r.nodes)
    pure, _ = _routes(urban, profile, "E0_1", 80.0, Location("E1_2", 20.0), k=3, distinct=False)
    assert pure[0].nodes == routes[0].nodes


def test_bad_locations(urban):
    profile = odd.load_profile(PROFILES / "paper.toml")
    with pytest.raises(InputError, match="blocked part"):
        _routes(urban, profile, "E2_1", 60.0, Location("E2_1", 58.0))
    with pytest.raises(InputError, match="not a usable segment"):
        _routes(urban, odd.NOMINAL, "E2_1", 60.0, Location("E0_0", 10.0))  # a sidewalk


def test_paper_order_sidewalk_before_solid_line(urban):
    """E0_1 has a solid line to E0_2 on its left and the sidewalk on its right."""
    profile = odd.load_profile(PROFILES / "paper.toml")
    routes, _ = _routes(urban, profile, "E0_1", 80.0, Location("E0_1", 100.0), k=3)
    by_via = {r.nodes[1]: r for r in routes}
    assert [r.nodes[1] for r in routes][:2] == ["E0_0", "E0_2"]
    gap = (urban["E0_1"].width + urban["E0_0"].width) / 2.0
    gap_solid = (urban["E0_1"].width + urban["E0_2"].width) / 2.0
    base = profile.w2 / profile.nominal_preference + profile.w1 * (100.0 - 82.0)
    assert by_via["E0_0"].cost == pytest.approx(base + 2 * gap + profile.w2 / 3.0)
    # two solid-line crossings, each w2 / p_solid_line, plus leaving E0_2 (nominal)
    solid = by_via["E0_2"]
    assert solid.cost == pytest.approx(
        base + 2 * gap_solid + 2 * profile.w2 / 1.0 + profile.w2 / profile.nominal_preference
    )
