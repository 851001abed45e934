"""The ODD profile's settings at work on networks/two_way_single (a car parked on E0_1 at
x = 212.4-217.2; the ways past it: the oncoming lane -E0_1, the sidewalk E0_0): a zone's speed
cap in a real run, a parameter's lateral clearance and category in the candidates."""

from __future__ import annotations

import json

import numpy as np
import pytest
import shapely
from shapely.geometry import box

from dcpp_sumo.dcpp import candidates, odd
from dcpp_sumo.dcpp.drivable import Obstacle
from dcpp_sumo.dcpp.planning import Vehicle, footprints
from dcpp_sumo.dcpp.routing import Location
from dcpp_sumo.network.segments import load_segment_map
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import process
from dcpp_sumo.study.scenario import load_scenario, parse_scenario
from tests.conftest import NETWORKS, ROOT

URBAN = ROOT / "odd_profiles" / "urban.toml"
PARKED = Obstacle(box(212.4, -2.5, 217.2, -0.7), "parked_vehicle", "parked")


@pytest.fixture(scope="module")
def segment_map():
    return load_segment_map(NETWORKS / "two_way_single" / "net.net.xml")


def plan(segment_map, profile: odd.OddProfile, users=()) -> candidates.CandidateSet:
    return candidates.find_path_candidates(
        segment_map, [PARKED], profile, Location("E0_1", 195.0), Location("E0_1", 240.0),
        road_users=users,
    )  # fmt: skip


def sidewalk_clearance(tmp_path, value: float) -> odd.OddProfile:
    path = tmp_path / f"sidewalk_{value}.toml"
    path.write_text(f'extends = "{URBAN}"\n[parameters.sidewalk]\npreference = 3.0\n'
                    f"max_speed = 2.8\nlateral_clearance = {value}\n")  # fmt: skip
    return odd.load_profile(path)


def used(c) -> set[str]:
    return {m.parameter for m in c.odd_modifications}


def test_a_path_closer_than_the_lateral_clearance_to_a_road_user_is_not_offered(
    tmp_path, segment_map
):
    """A person stands just off the sidewalk beside the parked car: the sidewalk path passes
    it at about 0.6 m. Offered when the sidewalk asks for 0.5 m (urban.toml), not for 1 m;
    with nobody there, offered for 1 m too (the parked car it bypasses is no road user)."""
    person = box(213.0, -5.9, 214.0, -5.5)
    strict = sidewalk_clearance(tmp_path, 1.0)
    urban = plan(segment_map, odd.load_profile(URBAN), [person])
    on_sidewalk = [c for c in urban.candidates if "sidewalk" in used(c)]
    assert on_sidewalk
    prints = footprints(on_sidewalk[0].path.poses, Vehicle())
    assert 0.5 <= shapely.distance(prints, person).min() < 1.0
    found = plan(segment_map, strict, [person])
    assert [used(c) for c in found.candidates] == [{"opposite_lane"}]
    assert "sidewalk" in set().union(*(used(c) for c in plan(segment_map, strict).candidates))


def test_every_modification_names_its_category(segment_map):
    profile = odd.load_profile(URBAN)
    data = candidates.to_json(plan(segment_map, profile))
    mods = [m for c in data["candidates"] for m in c["odd_modifications"]]
    assert mods
    for m in mods:
        assert m["category"] == profile.parameters[m["parameter"]].category
    assert {m["category"] for m in mods} == {  # the oncoming lane, the sidewalk
        "operational_constraints",
        "physical_infrastructure",
    }


ZONE_CAP = 2.0  # [m/s]: below opposite_lane's 5.6 and the manoeuvre's 8.3


@pytest.mark.slow
def test_a_zones_speed_cap_holds_the_manoeuvre_in_the_zone(tmp_path):
    """A preferred zone over the parked car's stretch with max_speed 2 m/s: inside it the
    assisted ego never drives faster (from the trajectory), and the candidates' zone
    modification takes its metres at that speed."""
    zone_x = (190.0, 235.0)
    profile = tmp_path / "zoned.toml"
    profile.write_text(
        f'extends = "{ROOT / "odd_profiles" / "urban.toml"}"\n'
        '[[zones]]\nname = "school"\ncrs = "net_xy"\n'
        f"polygon = [[{zone_x[0]}, -8.0], [{zone_x[1]}, -8.0], [{zone_x[1]}, 8.0],"
        f" [{zone_x[0]}, 8.0]]\npreference = 0.1\nmax_speed = {ZONE_CAP}\n"
    )
    base = load_scenario(ROOT / "scenarios" / "two_way_single.toml")
    doc = base.resolved()
    doc["simulation"]["end"] = doc["demand"]["random_trips"]["end"] = 200.0
    doc["odd"]["profile"] = str(profile)
    out = tmp_path / "run"
    process.run_isolated(parse_scenario(doc, base.source), "dcpp", out)
    trajectory = runs.read_trajectory(out)
    t = trajectory[trajectory["assisted"]]
    assert len(t) > 50, "the ego was not assisted"
    xy = t[["x", "y"]].to_numpy()
    moved = np.append(np.hypot(*np.diff(xy, axis=0).T) / 0.1, 0.0)  # from the positions [m/s]
    inside = (xy[:, 0] > zone_x[0]) & (xy[:, 0] < zone_x[1])
    assert inside.sum() > 100  # it drove through the zone under remote control
    assert t["speed"].to_numpy()[inside].max() <= ZONE_CAP + 1e-6
    both = np.append(inside[:-1] & inside[1:], False)  # steps from inside to inside
    assert moved[both].max() <= ZONE_CAP + 0.02  # (positions in mm: ≤ 0.014 m/s rounding)
    assert t["speed"].max() > ZONE_CAP + 1.0  # faster outside the zone
    rounds = sorted((out / runs.CANDIDATES).glob("round-*.json"))
    for c in json.loads(rounds[-1].read_text())["candidates"]:
        zone = {m["parameter"]: m for m in c["odd_modifications"]}["zone:school"]
        assert zone["category"] == "zones"
        assert zone["duration_s"] == pytest.approx(zone["length_m"] / ZONE_CAP, abs=0.01)
