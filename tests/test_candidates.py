"""FindPathCandidates end to end: paths checked with shapely, independently of the planner."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely import affinity
from shapely.geometry import Polygon, box

from dcpp_sumo.dcpp import candidates, odd
from dcpp_sumo.dcpp.drivable import box_obstacle, calculate_drivable_area, lane_obstacle, update_map
from dcpp_sumo.dcpp.odd import AREA_PARAMETERS
from dcpp_sumo.dcpp.planning import PlannerSettings, Vehicle
from dcpp_sumo.dcpp.routing import Location
from dcpp_sumo.errors import NoCandidates
from dcpp_sumo.network.segments import load_segment_map
from tests.conftest import NETWORKS, ROOT, shared_network

PROFILES = ROOT / "odd_profiles"
VEHICLE = Vehicle()
MARGIN = PlannerSettings().margin


def load(name: str):
    folder = NETWORKS / name
    return load_segment_map(folder / "net.net.xml", sorted(folder.glob("*.add.xml")))


def rectangle(x: float, y: float, yaw: float) -> Polygon:
    """The footprint, built here with shapely.affinity (not with the library's helper)."""
    rect = box(-VEHICLE.length / 2, -VEHICLE.width / 2, VEHICLE.length / 2, VEHICLE.width / 2)
    return affinity.translate(affinity.rotate(rect, yaw, origin=(0, 0), use_radians=True), x, y)


def plan(segment_map, profile_name, lane, pos, length=5.0, target=None, **kw):
    profile = odd.load_profile(PROFILES / f"{profile_name}.toml")
    obstacle = lane_obstacle(segment_map, lane, pos, length)
    ego = Location(lane, pos - length - 2.5)  # SUMO stops the ego 2.5 m behind
    target = target or Location(lane, min(pos + 30.0, segment_map[lane].length))
    result = candidates.find_path_candidates(
        segment_map, [obstacle], profile, ego, target, seed=3, **kw
    )
    return result, profile, obstacle


def check_paths(segment_map, result, profile, obstacle):
    """Every footprint clears the obstacle by the margin and stays in its route's segments."""
    area = calculate_drivable_area(segment_map, update_map(segment_map, [obstacle]), profile)
    for cand in result.candidates:
        corridor = shapely.union_all([segment_map[s].polygon for s in cand.route.segments]).buffer(
            0.06
        )
        prints = [rectangle(x, y, yaw) for x, y, yaw, _ in cand.path.poses]
        assert min(p.distance(obstacle.polygon) for p in prints) >= MARGIN - 1e-6
        assert all(corridor.covers(p) for p in prints), cand.route.segments
        steps = np.linalg.norm(np.diff(cand.path.poses[:, :2], axis=0), axis=1)
        assert steps.max() <= 0.5 + 1e-6
        assert set(np.unique(cand.path.poses[:, 3])) <= {-1.0, 1.0}
        check_modifications(area, cand, prints)


def check_modifications(area, cand, prints):
    """Listed area modifications = areas the footprints overlap outside the route's own space."""
    m = area.segment_map
    own = [m[s] for s in cand.route.segments]
    own_union = shapely.union_all([s.polygon for s in own])
    listed = {mod.parameter for mod in cand.odd_modifications} & set(AREA_PARAMETERS)
    touched = set()
    for param in AREA_PARAMETERS:
        if not area.profile.allows(param):
            continue
        mine = [s.polygon for s in own if param in area.params.get(s.id, ())]
        others = [s.polygon for s in m if area.usable(s.id) and param in area.params[s.id]]
        region = shapely.union_all([*mine, shapely.union_all(others).difference(own_union)])
        if any(p.intersection(region).area > 0.02 for p in prints):
            touched.add(param)
    # a hair's breadth of tolerance either way: areas touched by < 0.02 m² may or may not count
    assert listed - touched <= {p for p in listed if _barely(prints, m, area, p)}
    assert touched <= listed


def _barely(prints, m, area, param) -> bool:
    region = shapely.union_all(
        [s.polygon for s in m if area.usable(s.id) and param in area.params[s.id]]
    )
    return max(p.intersection(region).area for p in prints) < 0.05


@pytest.mark.parametrize(
    ("network", "profile", "lane", "pos"),
    [
        ("urban_street", "urban", "E2_1", 60.0),
        ("urban_street", "paper", "E0_1", 80.0),
        ("urban_street", "paper", "E1_2", 80.0),
        ("two_way_single", "urban", "E0_1", 100.0),
        ("grid_town", "urban", "A0B0_1", 80.0),
    ],
)
def test_candidates_clear_the_obstacle_and_stay_in_their_routes(network, profile, lane, pos):
    segment_map = load(network)
    result, prof, obstacle = plan(segment_map, profile, lane, pos)
    assert result.candidates
    check_paths(segment_map, result, prof, obstacle)
    costs = [c.cost for c in result.candidates]
    assert costs == sorted(costs) and result.recommended.recommended
    assert [c.rank for c in result.candidates] == list(range(1, len(costs) + 1))
    assert sum(c.recommended for c in result.candidates) == 1


def test_candidate_cost_is_the_documented_sum():
    """The cost recomputed from the path itself (length from the poses, clearance from
    shapely rectangles, direction changes from the pose directions); only the preference term
    is taken from the candidate."""
    segment_map = load("urban_street")
    result, profile, obstacle = plan(segment_map, "urban", "E2_1", 60.0)
    s = candidates.Scoring()
    assert result.candidates
    for c in result.candidates:
        poses = c.path.poses
        length = float(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1).sum())
        clearance = min(rectangle(x, y, yaw).distance(obstacle.polygon) for x, y, yaw, _ in poses)
        turns = int(np.count_nonzero(np.diff(np.sign(poses[:, 3]))))
        penalty = max(0.0, s.clearance_ref - clearance)
        expected = (
            profile.w1 * length
            + c.cost_terms["preference"]
            + s.w_modifications * len(c.odd_modifications)
            + s.w_clearance * penalty
            + s.w_direction * turns
        )
        assert c.cost == pytest.approx(expected, abs=2e-3)
        assert c.min_clearance == pytest.approx(clearance, abs=2e-3)
        assert c.cost_terms["length"] == pytest.approx(length, abs=2e-3)


def test_solid_line_crossings_are_counted():
    segment_map = load("urban_street")
    result, _, _ = plan(segment_map, "paper", "E0_1", 80.0)
    solid = [c for c in result.candidates if "E0_2" in c.route.segments]
    assert solid
    mods = {m.parameter: m for m in solid[0].odd_modifications}
    assert mods["solid_line"].count == 2  # out and back across E0_1 | E0_2


def test_oncoming_lane_time_is_measured():
    segment_map = load("two_way_single")
    result, _, _ = plan(segment_map, "urban", "E0_1", 100.0)
    oncoming = [c for c in result.candidates if "-E0_1" in c.route.segments]
    assert oncoming
    mods = {m.parameter: m for m in oncoming[0].odd_modifications}
    assert mods["opposite_lane"].count == 1 and mods["opposite_lane"].length_m > 5.0


def test_no_sidewalk_profile_never_touches_a_sidewalk():
    segment_map = load("urban_street")
    result, _, _ = plan(segment_map, "no_sidewalk", "E0_1", 80.0)
    sidewalks = shapely.union_all([s.polygon for s in segment_map.with_attribute("sidewalk")])
    for cand in result.candidates:
        assert all(
            rectangle(x, y, yaw).intersection(sidewalks).area < 1e-6
            for x, y, yaw, _ in cand.path.poses
        )


def test_forbidden_zone_is_never_entered(tmp_path):
    segment_map = load("urban_street")
    zone = [[0, -30], [130, -30], [130, -6.5], [0, -6.5]]  # the sidewalk E0_0 and beyond
    text = (
        f'extends = "{PROFILES / "urban.toml"}"\n[[zones]]\nname = "school"\n'
        f"polygon = {zone}\nforbidden = true\n"
    )
    (tmp_path / "zoned.toml").write_text(text)
    profile = odd.load_profile(tmp_path / "zoned.toml")
    obstacle = lane_obstacle(segment_map, "E0_1", 80.0, 5.0)
    result = candidates.find_path_candidates(
        segment_map, [obstacle], profile, Location("E0_1", 72.5), Location("E0_1", 110.0), seed=3
    )
    forbidden = Polygon(zone)
    for cand in result.candidates:
        assert not any(s in cand.route.segments for s in ("E0_0", "off_road:E0:right"))
        assert all(
            not rectangle(x, y, yaw).intersects(forbidden) for x, y, yaw, _ in cand.path.poses
        )


def test_fully_blocked_street_gives_no_candidates():
    segment_map = load("two_way_single")
    profile = odd.load_profile(PROFILES / "urban.toml")
    seg = segment_map["E0_1"]
    p = seg.centerline.interpolate(100.0)
    wall = box_obstacle(p.x, 0.0, math.pi / 2, 40.0, 6.0)  # across both directions and beyond
    with pytest.raises(NoCandidates, match="Zero candidates found"):
        candidates.find_path_candidates(
            segment_map, [wall], profile, Location("E0_1", 80.0), Location("E0_1", 130.0), seed=3
        )


def test_json_schema():
    segment_map = load("urban_street")
    result, _, _ = plan(segment_map, "urban", "E2_1", 60.0)
    data = candidates.to_json(result)
    assert data["schema"] == 1
    assert set(data["vehicle"]) == {"length", "width", "min_turning_radius"}
    assert set(data["timing_ms"]) == {"map_update", "phase1", "phase2", "total"}
    first = data["candidates"][0]
    assert set(first) >= {
        "rank",
        "recommended",
        "cost",
        "cost_terms",
        "length_m",
        "min_clearance_m",
        "route_segments",
        "odd_modifications",
        "path",
    }
    assert all(len(row) == 4 for row in first["path"])
    assert "timing_ms" not in candidates.to_json(result, timings=False)


def _real_scene(segment_map):
    """The first long straight driving lane with a driving neighbour on its left (sorted ids)."""
    for seg in sorted(segment_map, key=lambda s: s.id):
        nb = segment_map.left.get(seg.id)
        if (
            seg.kind == "lane"
            and "driving" in seg.attributes
            and "junction" not in seg.attributes
            and seg.length > 70
            and nb
            and "driving" in segment_map[nb.segment].attributes
            and shapely.distance(  # straight: the chord is (almost) the whole length
                shapely.Point(seg.centerline.coords[0]), shapely.Point(seg.centerline.coords[-1])
            )
            > 0.99 * seg.centerline.length
        ):
            return seg.id
    pytest.skip("no suitable lane")


@pytest.mark.slow
@pytest.mark.parametrize(
    "relative",
    [
        "carla-town03/Town03.net.xml",
        "TAVF-Hamburg/network.net.xml.gz",
        "Doerpfeldstr/net.net.xml.gz",
        "bologna/acosta/acosta_buslanes.net.xml",
    ],
)
def test_real_networks(relative):
    segment_map = load_segment_map(shared_network(relative))
    lane = _real_scene(segment_map)
    result, profile, obstacle = plan(segment_map, "urban", lane, 40.0)
    assert result.candidates
    check_paths(segment_map, result, profile, obstacle)


def test_time_on_a_parameter_at_its_speed_cap():
    segment_map = load("two_way_single")
    result, profile, _ = plan(segment_map, "urban", "E0_1", 100.0)
    mod = {m.parameter: m for m in result.recommended.odd_modifications}["opposite_lane"]
    cap = profile.parameters["opposite_lane"].max_speed
    assert mod.duration_s == pytest.approx(mod.length_m / cap, abs=0.01)


def test_routes_that_drive_the_same_path_are_one_option():
    """Two routes that part only beyond where their paths end are offered once, the cheaper."""
    from dcpp_sumo.dcpp.planning import PlannedPath

    poses = np.column_stack([np.linspace(0, 20, 51), np.zeros(51), np.zeros(51), np.ones(51)])
    other = poses.copy()
    other[20:30, 1] = 1.0  # a different path

    def cand(p, cost, name):
        route = candidates.routing.Route((name,), (name,), cost, cost, 0.0, 20.0, ())
        return candidates.Candidate(route, PlannedPath(p, 20.0, 0, 1.0), (), {}, cost, 1.0)

    kept = candidates.distinct_paths([cand(poses, 1.0, "a"), cand(poses + 0.01, 2.0, "b"),
                                       cand(other, 3.0, "c")])  # fmt: skip
    assert [c.route.nodes for c in kept] == [("a",), ("c",)]
