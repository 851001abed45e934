"""Scenario files: bundled ones, defaults, paths, validation rules, overrides, resolved()."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import shutil

import networkx as nx
import pytest

from dcpp_sumo.dcpp import odd
from dcpp_sumo.dcpp.assistance_settings import AssistanceConfig
from dcpp_sumo.errors import InputError, NetworkFileError
from dcpp_sumo.network.sumo_reader import read_net
from dcpp_sumo.operators import remote_operator as ro
from dcpp_sumo.study import scenario as sc
from dcpp_sumo.study import scenario_checks as checks
from dcpp_sumo.study import strategies as registry
from tests.conftest import DATA, NETWORKS, ROOT

SCENARIOS = ROOT / "scenarios"
PROFILES = ROOT / "odd_profiles"
URBAN = NETWORKS / "urban_street"
NET = str(URBAN / "net.net.xml")
ADD = str(URBAN / "urban_street.add.xml")
DELETE = object()

BASE = {
    "network": {"net": NET, "additional": [ADD]},
    "demand": {"random_trips": {"period": 5.0}},
    "ego": {"from": "Wstub", "to": "Estub", "depart": 10.0},
    "obstacle": [{"lane": "E0_1", "pos": 100.0, "length": 5.0}],
    "odd": {"profile": str(PROFILES / "paper.toml")},
    "operator": {"policy": "recommended", "response_time": {"dist": "fixed", "value": 5.0}},
    "simulation": {"end": 600.0},
}


# --- a small TOML writer for the test documents ----------------------------------------------


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if isinstance(v, int | float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(v)


def to_toml(doc: dict) -> str:
    lines = [
        f"{json.dumps(k)} = {_value(v)}"
        for k, v in doc.items()
        if not isinstance(v, dict) and not _is_tables(v)
    ]
    for name, value in doc.items():
        if isinstance(value, dict):
            lines.append(f"[{name}]")
            lines += [f"{json.dumps(k)} = {_value(v)}" for k, v in value.items()]
        elif _is_tables(value):
            for table in value:
                lines.append(f"[[{name}]]")
                lines += [f"{json.dumps(k)} = {_value(v)}" for k, v in table.items()]
    return "\n".join(lines) + "\n"


def _is_tables(value) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(t, dict) for t in value)


def patched(changes: dict, base: dict = BASE) -> dict:
    """``base`` with dotted-path changes (``"obstacle.0.pos"``; DELETE removes the key)."""
    doc = copy.deepcopy(base)
    for path, value in changes.items():
        *parents, last = path.split(".")
        node = doc
        for p in parents:
            node = node[int(p)] if isinstance(node, list) else node.setdefault(p, {})
        if isinstance(node, list):
            node[int(last)] = value
        elif value is DELETE:
            node.pop(last, None)
        else:
            node[last] = value
    return doc


def write(tmp_path, doc: dict, name: str = "scenario.toml"):
    path = tmp_path / name
    path.write_text(to_toml(doc))
    return path


def load(tmp_path, changes: dict | None = None, base: dict = BASE) -> sc.Scenario:
    return sc.load_scenario(write(tmp_path, patched(changes or {}, base)))


def test_the_toml_writer_round_trips(tmp_path):
    import tomllib

    doc = patched({"simulation.strategies": ["dcpp"], "network.prepare": False})
    assert tomllib.loads(to_toml(doc)) == doc


# --- bundled scenarios ------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["urban_street", "two_way_single", "grid_town"])
def test_bundled_scenarios_load(name):
    scenario = sc.load_scenario(SCENARIOS / f"{name}.toml")
    assert scenario.name == name
    assert scenario.network.net == NETWORKS / name / "net.net.xml"
    assert scenario.network.additional == (NETWORKS / name / f"{name}.add.xml",)
    assert scenario.demand.random_trips is not None
    assert len(scenario.obstacles) == 1
    assert scenario.simulation.strategies == ("baseline", "human", "wait", "dcpp")
    net = read_net(scenario.network.net)
    obstacle = scenario.obstacles[0]
    assert obstacle.pos <= net.lanes[obstacle.lane].length


def test_urban_street_blocks_the_lane_behind_the_solid_line():
    s = sc.load_scenario(SCENARIOS / "urban_street.toml")
    assert s.ego.route == ("Wstub", "E0", "E1", "E2", "Estub")
    assert s.ego.depart_lane == 1
    assert s.obstacles[0].lane == "E0_1" and s.obstacles[0].begin > s.ego.depart
    lane = read_net(s.network.net).lanes["E0_1"]
    assert lane.change_left is not None and "passenger" not in lane.change_left
    assert s.odd.name == "paper" and s.odd.allows("solid_line")


def test_two_way_single_parks_in_the_only_lane():
    s = sc.load_scenario(SCENARIOS / "two_way_single.toml")
    net = read_net(s.network.net)
    lane = s.obstacles[0].lane
    driving = [x for x in net.edges["E0"].lanes if "passenger" in net.lanes[x].allowed]
    assert driving == [lane] and net.lanes[lane].opposite == "-E0_1"
    assert s.obstacles[0].duration == sc.UNTIL_END and s.obstacles[0].end is None
    assert {"opposite_lane", "sidewalk"} <= set(s.odd.parameters)
    assert s.operator.policy == "preference_order"
    assert s.operator.preference_order == ("opposite_lane", "sidewalk")


def test_grid_town_blocks_a_single_lane_street():
    s = sc.load_scenario(SCENARIOS / "grid_town.toml")
    net = read_net(s.network.net)
    o = s.obstacles[0]
    driving = [x for x in net.edges[o.edge].lanes if "passenger" in net.lanes[x].allowed]
    assert driving == [o.lane] and o.edge in s.ego.route and o.kind == "breakdown"
    assert s.demand.random_trips.period == pytest.approx(1.3)


# --- defaults and paths ----------------------------------------------------------------------

MINIMAL = {
    "network": {"net": NET},
    "ego": {"from": "Wstub", "to": "Estub"},
    "simulation": {"end": 300.0},
}


def test_defaults_are_applied(tmp_path):
    s = sc.load_scenario(write(tmp_path, MINIMAL, "minimal.toml"))
    assert s.name == "minimal" and s.description == ""
    assert s.network == sc.NetworkSpec(URBAN / "net.net.xml", (), True)
    assert s.demand == sc.DemandSpec((), None, 1.0)
    assert s.ego == sc.EgoSpec("Wstub", "Estub", None, 0.0, "best", sc.VehicleType(), "ego")
    assert s.ego.vtype == sc.VehicleType(4.6, 1.9, 5.0, 13.9, 2.6, 4.5)
    assert s.obstacles == ()
    assert s.assistance == AssistanceConfig(5.0, 3, 30.0, 20.0)
    assert s.odd.source == str(sc.DEFAULT_PROFILE) and s.odd.name == "paper"
    assert s.operator == sc.OperatorSpec("recommended", ro.LogNormal(8.0, 0.5), 0.0, ())
    assert s.simulation == sc.SimulationSpec(300.0, 0.1, 42, ("baseline", "human", "wait", "dcpp"))


def test_obstacle_and_random_trip_defaults(tmp_path):
    s = load(tmp_path, {"demand.random_trips": {"period": 2.0}})
    assert s.obstacles == (sc.ObstacleSpec("obstacle0", "E0_1", 100.0, 5.0, None, 0.0, -1.0),)
    assert s.obstacles[0].kind == "parked_vehicle"
    assert s.demand.random_trips == sc.RandomTrips(2.0, 600.0, 1.0, 0.0, 0.0)


def test_relative_paths_resolve_against_the_scenario_file(tmp_path):
    nets, profiles, scen = tmp_path / "nets", tmp_path / "profiles", tmp_path / "scen"
    for folder in (nets, profiles, scen):
        folder.mkdir()
    shutil.copy(NET, nets / "net.net.xml")
    shutil.copy(ADD, nets / "stops.add.xml")
    shutil.copy(PROFILES / "paper.toml", profiles)
    shutil.copy(PROFILES / "nominal.toml", profiles)
    (scen / "routes.rou.xml").write_text("<routes/>\n")
    (scen / "times.csv").write_text("response_time_s\n4.0\n6.5\n")
    doc = patched(
        {
            "network.net": "../nets/net.net.xml",
            "network.additional": ["../nets/stops.add.xml"],
            "demand.route_files": ["routes.rou.xml"],
            "odd.profile": "../profiles/paper.toml",
            "operator.response_time": {"dist": "empirical", "file": "times.csv"},
        }
    )
    s = sc.load_scenario(write(scen, doc))
    assert s.source == scen / "scenario.toml"
    assert s.network.net == nets / "net.net.xml" and s.network.net.is_absolute()
    assert s.network.additional == (nets / "stops.add.xml",)
    assert s.demand.route_files == (scen / "routes.rou.xml",)
    assert s.odd.source == str(profiles / "paper.toml")
    assert s.operator.response_time == ro.Empirical((4.0, 6.5), scen / "times.csv")


def test_scenarios_are_frozen(tmp_path):
    s = load(tmp_path)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.name = "x"  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.simulation.seed = 1  # type: ignore[misc]
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.obstacles[0].pos = 1.0  # type: ignore[misc]


# --- validation --------------------------------------------------------------------------------

TOP = (
    "assistance, demand, description, ego, fleet, link, name, network, obstacle, "
    "obstacle_process, odd, operator, operators, simulation"
)
OBSTACLE_KEYS = "begin, duration, id, kind, lane, length, pos, width"
STRATEGY_LIST = "baseline, human, wait, nominal_reroute, dcpp"

CASES = [
    # unknown keys, at every level
    ({"colour": 1}, "colour", f"unknown key (valid: {TOP})"),
    ({"network.nett": 1}, "network.nett", "unknown key (valid: additional, net, prepare)"),
    (
        {"demand.routes": []},
        "demand.routes",
        "unknown key (valid: random_trips, route_files, scale)",
    ),
    (
        {"demand.random_trips.perod": 2},
        "demand.random_trips.perod",
        "unknown key (valid: begin, end, fringe_factor, min_distance, period)",
    ),
    (
        {"ego.speed": 3},
        "ego.speed",
        "unknown key (valid: depart, depart_lane, from, id, route, to, vtype)",
    ),
    (
        {"ego.vtype": {"colour": "red"}},
        "ego.vtype.colour",
        "unknown key (valid: accel, decel, length, max_speed, min_turning_radius, width)",
    ),
    ({"obstacle.0.colour": "red"}, "obstacle[0].colour", f"unknown key (valid: {OBSTACLE_KEYS})"),
    (
        {"assistance.patience": 3},
        "assistance.patience",
        "unknown key (valid: blocked_time, deadlock_after, hold_timeout, hold_traffic, "
        "max_rejections, retry_after)",
    ),
    ({"odd.file": "x"}, "odd.file", "unknown key (valid: profile)"),
    (
        {"operator.latancy": 0.1},
        "operator.latancy",
        "unknown key (valid: latency, policy, preference_order, response_time)",
    ),
    (
        {"simulation.duration": 5},
        "simulation.duration",
        "unknown key (valid: end, seed, step_length, strategies)",
    ),
    # wrong types
    ({"network.net": 5}, "network.net", "expected a non-empty string, got 5"),
    ({"network.prepare": "yes"}, "network.prepare", "expected true or false, got 'yes'"),
    ({"network.additional": ADD}, "network.additional", f"expected a list, got {ADD!r}"),
    ({"simulation.end": "600"}, "simulation.end", "expected a number, got '600'"),
    ({"simulation.seed": 1.5}, "simulation.seed", "expected an integer >= 0, got 1.5"),
    ({"simulation.seed": True}, "simulation.seed", "expected an integer >= 0, got True"),
    ({"simulation.strategies": "dcpp"}, "simulation.strategies", "expected a list, got 'dcpp'"),
    (
        {"assistance.max_rejections": 2.5},
        "assistance.max_rejections",
        "expected an integer >= 0, got 2.5",
    ),
    (
        {"ego.route": "E0", "ego.from": DELETE, "ego.to": DELETE},
        "ego.route",
        "expected a list, got 'E0'",
    ),
    ({"ego.vtype": 4.6}, "ego.vtype", "expected a table, got 4.6"),
    ({"demand.random_trips": 2}, "demand.random_trips", "expected a table, got 2"),
    (
        {"demand.random_trips.fringe_factor": "min"},
        "demand.random_trips.fringe_factor",
        "expected a number, got 'min'",
    ),
    ({"description": 3}, "description", "expected a string, got 3"),
    ({"obstacle.0.lane": 1}, "obstacle[0].lane", "expected a non-empty string, got 1"),
    ({"obstacle.0.pos": "far"}, "obstacle[0].pos", "expected a number, got 'far'"),
    ({"obstacle.0.duration": "long"}, "obstacle[0].duration", "expected a number, got 'long'"),
    ({"simulation.end": float("nan")}, "simulation.end", "expected a number, got nan"),
    ({"simulation.end": float("inf")}, "simulation.end", "expected a number, got inf"),
    # missing required keys
    ({"network": DELETE}, "network.net", "missing (required: the SUMO .net.xml)"),
    (
        {"ego.from": DELETE, "ego.to": DELETE},
        "ego.from",
        "missing (give ego.from and ego.to, or ego.route)",
    ),
    ({"ego.to": DELETE}, "ego.to", "missing (required with ego.from)"),
    ({"simulation.end": DELETE}, "simulation.end", "missing (required: the end time [s])"),
    ({"obstacle.0": {"pos": 50.0}}, "obstacle[0].lane", "missing (required: the lane id)"),
    ({"obstacle.0": {"lane": "E0_1"}}, "obstacle[0].pos", "missing (required: front position [m])"),
    (
        {"demand.random_trips": {"end": 50}},
        "demand.random_trips.period",
        "missing (a trip every period seconds)",
    ),
    # values out of range
    ({"simulation.step_length": 0}, "simulation.step_length", "must be > 0, got 0"),
    ({"simulation.end": -5}, "simulation.end", "must be > 0, got -5"),
    ({"ego.depart": -1}, "ego.depart", "must be >= 0, got -1"),
    ({"ego.depart": 600.0}, "ego.depart", "must be < simulation.end (600 s), got 600"),
    ({"ego.vtype": {"width": 0}}, "ego.vtype.width", "must be > 0, got 0"),
    (
        {"ego.vtype": {"min_turning_radius": -2}},
        "ego.vtype.min_turning_radius",
        "must be > 0, got -2",
    ),
    ({"obstacle.0.length": 0}, "obstacle[0].length", "must be > 0, got 0"),
    ({"obstacle.0.width": -1.8}, "obstacle[0].width", "must be > 0, got -1.8"),
    (
        {"obstacle.0.duration": 0},
        "obstacle[0].duration",
        "must be > 0 or -1 (until the end), got 0",
    ),
    (
        {"obstacle.0.duration": -2},
        "obstacle[0].duration",
        "must be > 0 or -1 (until the end), got -2",
    ),
    ({"obstacle.0.begin": -1}, "obstacle[0].begin", "must be >= 0, got -1"),
    ({"obstacle.0.begin": 700}, "obstacle[0].begin", "must be < simulation.end (600 s), got 700"),
    ({"demand.scale": 0}, "demand.scale", "must be > 0, got 0"),
    ({"demand.random_trips.period": 0}, "demand.random_trips.period", "must be > 0, got 0"),
    (
        {"demand.random_trips.begin": 50, "demand.random_trips.end": 50},
        "demand.random_trips.end",
        "must be > begin (50 s), got 50",
    ),
    ({"assistance.blocked_time": 0}, "assistance.blocked_time", "must be > 0, got 0"),
    ({"assistance.retry_after": -1}, "assistance.retry_after", "must be >= 0, got -1"),
    ({"assistance.deadlock_after": 0}, "assistance.deadlock_after", "must be > 0, got 0"),
    (
        {"assistance.hold_traffic": "yes"},
        "assistance.hold_traffic",
        "expected true or false, got 'yes'",
    ),
    (
        {"assistance.max_rejections": -1},
        "assistance.max_rejections",
        "expected an integer >= 0, got -1",
    ),
    ({"simulation.seed": -3}, "simulation.seed", "expected an integer >= 0, got -3"),
    # lanes and edges of the net
    (
        {"obstacle.0.lane": "E0_9"},
        "obstacle[0].lane",
        f"lane 'E0_9' is not in {NET} (edge E0 has lanes E0_0, E0_1, E0_2)",
    ),
    ({"obstacle.0.lane": "Q7xyz"}, "obstacle[0].lane", f"lane 'Q7xyz' is not in {NET}"),
    (
        {"obstacle.0.lane": ":J1_1_0"},
        "obstacle[0].lane",
        "lane :J1_1_0 is internal, not on a normal edge",
    ),
    ({"ego.from": "Q7xyz"}, "ego.from", f"edge 'Q7xyz' is not in {NET}"),
    (
        {"ego.to": "Estubb"},
        "ego.to",
        f"edge 'Estubb' is not in {NET} (did you mean Estub, -Estub, Wstub?)",
    ),
    ({"ego.from": ":J1_1"}, "ego.from", "edge :J1_1 is internal, not a normal edge"),
    # obstacle position along the lane (E0_1 is 118.8 m long)
    ({"obstacle.0.pos": 520}, "obstacle[0].pos", "520 m is beyond lane E0_1 (length 118.8 m)"),
    (
        {"obstacle.0.pos": 3},
        "obstacle[0].pos",
        "3 m minus length 5 m is before the start of lane E0_1",
    ),
    ({"obstacle.0.pos": -1}, "obstacle[0].pos", "must be >= 0, got -1"),
    # the ego's route
    (
        {"ego.from": "Estub", "ego.to": "Wstub"},
        "ego.to",
        "edge Wstub is not reachable from Estub for vehicle class passenger",
    ),
    (
        {"ego.from": "E1", "ego.to": "E0"},
        "ego.to",
        "edge E0 is not reachable from E1 for vehicle class passenger",
    ),
    (
        {"ego.from": DELETE, "ego.to": DELETE, "ego.route": ["Wstub", "E1"]},
        "ego.route[1]",
        "no connection from Wstub to E1 for vehicle class passenger",
    ),
    (
        {"ego.from": DELETE, "ego.to": DELETE, "ego.route": ["Wstub", "E0", "E1", "Nowhere"]},
        "ego.route[3]",
        f"edge 'Nowhere' is not in {NET}",
    ),
    (
        {"ego.from": DELETE, "ego.to": DELETE, "ego.route": []},
        "ego.route",
        "empty (list the edges the ego drives)",
    ),
    ({"ego.route": ["Wstub", "E0"]}, "ego.route", "give either ego.route or ego.from and ego.to"),
    (
        {"ego.depart_lane": "left"},
        "ego.depart_lane",
        "unknown value 'left' (valid: best, first, free, random, allowed or a lane index)",
    ),
    ({"ego.depart_lane": 3}, "ego.depart_lane", "edge Wstub has lanes 0..2, got 3"),
    (
        {"ego.depart_lane": 0},
        "ego.depart_lane",
        "lane Wstub_0 does not allow vehicle class passenger",
    ),
    # obstacles
    (
        {"obstacle.0.kind": "meteor"},
        "obstacle[0].kind",
        "unknown kind 'meteor' (valid: parked_vehicle, breakdown, construction)",
    ),
    (
        {"obstacle": {"lane": "E0_1", "pos": 50.0}},
        "obstacle",
        "expected an array of tables ([[obstacle]]), got {'lane': 'E0_1', 'pos': 50.0}",
    ),
    ({"obstacle.0.id": "ego"}, "obstacle[0].id", "'ego' is already the id of a vehicle"),
    (
        {
            "obstacle": [
                {"lane": "E0_1", "pos": 50.0, "id": "a"},
                {"lane": "E0_2", "pos": 50.0, "id": "a"},
            ]
        },
        "obstacle[1].id",
        "'a' is already the id of a vehicle",
    ),
    (
        {"obstacle.0.kind": ["breakdown"]},
        "obstacle[0].kind",
        "unknown kind ['breakdown'] (valid: parked_vehicle, breakdown, construction)",
    ),
    # strategies
    (
        {"simulation.strategies": [["dcpp"]]},
        "simulation.strategies[0]",
        f"unknown strategy ['dcpp'] (valid: {STRATEGY_LIST})",
    ),
    (
        {"simulation.strategies": ["dcpp", "teleport"]},
        "simulation.strategies[1]",
        f"unknown strategy 'teleport' (valid: {STRATEGY_LIST})",
    ),
    (
        {"simulation.strategies": ["dcpp", "dcpp"]},
        "simulation.strategies[1]",
        "'dcpp' listed twice",
    ),
    (
        {"simulation.strategies": []},
        "simulation.strategies",
        f"empty (give one or more of: {STRATEGY_LIST})",
    ),
    # operator
    (
        {"operator.policy": "best"},
        "operator.policy",
        "unknown policy 'best' (valid: recommended, preference_order, random, reject_first, "
        "reject_all, human)",
    ),
    (
        {"operator.policy": "human", "operators.count": 2},
        "operators.count",
        "simulated operators need a simulated operator.policy (it is 'human': the seats are "
        "the people)",
    ),
    (
        {"operator.policy": "preference_order"},
        "operator.preference_order",
        "missing (required by policy 'preference_order')",
    ),
    (
        {"operator.policy": "preference_order", "operator.preference_order": ["parking", "lava"]},
        "operator.preference_order[1]",
        "unknown O+ parameter 'lava' (valid: bus_lane, bus_stop, parking, sidewalk, bike_lane, "
        "shoulder, restricted_road, off_road, solid_line, opposite_lane)",
    ),
    (
        {"operator.response_time": {"dist": "gamma", "k": 2}},
        "operator.response_time.dist",
        "unknown distribution 'gamma' (valid: fixed, lognormal, empirical)",
    ),
    (
        {"operator.response_time": {"median": 8.0}},
        "operator.response_time.dist",
        "missing (one of: fixed, lognormal, empirical)",
    ),
    (
        {"operator.response_time": {"dist": "lognormal", "median": 8.0}},
        "operator.response_time.sigma",
        "missing",
    ),
    ({"operator.response_time": {"dist": "fixed"}}, "operator.response_time.value", "missing"),
    (
        {"operator.response_time": {"dist": "empirical"}},
        "operator.response_time.file",
        "missing (a CSV file with one column of seconds)",
    ),
    ({"operator.latency": -0.1}, "operator.latency", "must be >= 0, got -0.1"),
    # files
    ({"odd.profile": "/nonexistent/p.toml"}, "odd.profile", "file not found: /nonexistent/p.toml"),
    (
        {"network.net": "/nonexistent/n.net.xml"},
        "network.net",
        "file not found: /nonexistent/n.net.xml",
    ),
    (
        {"network.additional": [ADD, "/nonexistent/a.add.xml"]},
        "network.additional[1]",
        "file not found: /nonexistent/a.add.xml",
    ),
    (
        {"demand.route_files": ["/nonexistent/r.rou.xml"]},
        "demand.route_files[0]",
        "file not found: /nonexistent/r.rou.xml",
    ),
    ({"network.net": str(URBAN)}, "network.net", f"is a folder, not a file: {URBAN}"),
]


@pytest.mark.parametrize(("changes", "key", "reason"), CASES, ids=[c[1] for c in CASES])
def test_validation_names_file_key_and_reason(tmp_path, changes, key, reason):
    path = write(tmp_path, patched(changes))
    with pytest.raises(InputError) as info:
        sc.load_scenario(path)
    assert str(info.value) == f"{path.resolve()}: {key}: {reason}"


def test_every_case_starts_from_a_valid_scenario(tmp_path):
    s = load(tmp_path)
    assert s.ego.from_edge == "Wstub" and s.obstacles[0].lane == "E0_1"


def test_the_empirical_file_must_exist(tmp_path):
    changes = {"operator.response_time": {"dist": "empirical", "file": "times.csv"}}
    path = write(tmp_path, patched(changes))
    with pytest.raises(InputError) as info:
        sc.load_scenario(path)
    reason = f"{tmp_path.resolve() / 'times.csv'}: file not found"
    assert str(info.value) == f"{path.resolve()}: operator.response_time.file: {reason}"
    (tmp_path / "times.csv").write_text("4.0\nabout 3\n")
    with pytest.raises(InputError, match=r"operator\.response_time\.file: .*line 2: not a number"):
        sc.load_scenario(path)


def test_an_invalid_odd_profile_names_the_profile_file(tmp_path):
    profile = tmp_path / "bad.toml"
    profile.write_text('extends = "nominal.toml"\ncolour = 1\n')
    with pytest.raises(InputError) as info:
        load(tmp_path, {"odd.profile": str(profile)})
    assert str(info.value).startswith(f"{profile.resolve()}: colour: unknown key (valid: ")


def test_not_valid_toml(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[network\n")
    with pytest.raises(InputError, match=r"broken\.toml: not valid TOML"):
        sc.load_scenario(path)
    with pytest.raises(InputError, match="file not found"):
        sc.load_scenario(tmp_path / "absent.toml")


def test_additional_files_are_checked_against_the_net(tmp_path):
    grid_add = str(NETWORKS / "grid_town" / "grid_town.add.xml")
    with pytest.raises(NetworkFileError) as info:
        load(tmp_path, {"network.additional": [grid_add]})
    assert str(info.value).startswith(f"{grid_add}: busStop bs_A1B1: lane 'A1B1_1' is not in {NET}")


def test_the_route_check_respects_lane_permissions(tmp_path):
    # tiny.net.xml: E0 -> E1 through E0_2 -> E1_1 (driving) and E0_1 -> E1_0 (bus lane).
    # Without the first connection only a bus gets from E0 to E1.
    text = (DATA / "tiny.net.xml").read_text()
    cut = '<connection from="E0" to="E1" fromLane="2" toLane="1" via=":n1_0_0" dir="s" state="M"/>'
    assert cut in text
    bus_only = tmp_path / "bus_only.net.xml"
    bus_only.write_text(text.replace(cut, ""))
    base = {"network": {"net": str(bus_only)}, "ego": {"from": "E0", "to": "E1"}}
    base["simulation"] = {"end": 100.0}
    path = write(tmp_path, base)
    with pytest.raises(InputError) as info:
        sc.load_scenario(path)
    reason = "edge E1 is not reachable from E0 for vehicle class passenger"
    assert str(info.value) == f"{path.resolve()}: ego.to: {reason}"
    route = patched({"ego": {"route": ["E0", "E1"]}}, base)
    with pytest.raises(
        InputError, match=r"ego\.route\[1\]: no connection from E0 to E1 for vehicle"
    ):
        sc.load_scenario(write(tmp_path, route))
    bus = tmp_path / "bus.toml"
    bus.write_text(f'extends = "{PROFILES / "paper.toml"}"\n[nominal]\nvehicle_class = "bus"\n')
    assert (
        sc.load_scenario(write(tmp_path, patched({"odd.profile": str(bus)}, base))).ego.to_edge
        == "E1"
    )
    tiny = patched({"network.net": str(DATA / "tiny.net.xml")}, base)
    assert sc.load_scenario(write(tmp_path, tiny)).ego.to_edge == "E1"


def test_an_edge_without_a_lane_for_the_vehicle_class(tmp_path):
    text = (DATA / "tiny.net.xml").read_text()
    lane = '<lane id="E1_1" index="1" disallow="pedestrian"'
    assert lane in text
    buses = tmp_path / "buses.net.xml"
    buses.write_text(text.replace(lane, '<lane id="E1_1" index="1" allow="bus"'))
    doc = {"network": {"net": str(buses)}, "ego": {"from": "E0", "to": "E1"}}
    path = write(tmp_path, {**doc, "simulation": {"end": 100.0}})
    with pytest.raises(InputError) as info:
        sc.load_scenario(path)
    reason = "edge E1 has no lane that vehicle class passenger may use"
    assert str(info.value) == f"{path.resolve()}: ego.to: {reason}"


def test_valid_alternatives_load(tmp_path):
    s = load(
        tmp_path,
        {
            "ego.from": DELETE,
            "ego.to": DELETE,
            "ego.route": ["Wstub", "E0", "E1", "E2", "Estub"],
            "ego.depart_lane": 2,
            "obstacle.0.duration": -1,
            "obstacle.0.kind": "construction",
            "obstacle.0.pos": 5.0,
            "demand.random_trips.fringe_factor": "max",
            "operator.response_time": {"dist": "lognormal", "median": 6, "sigma": 0},
            "simulation.strategies": ["nominal_reroute", "dcpp"],
        },
    )
    assert s.ego.from_edge == "Wstub" and s.ego.to_edge == "Estub" and s.ego.depart_lane == 2
    assert s.obstacles[0].pos - s.obstacles[0].length == 0.0
    assert s.demand.random_trips.fringe_factor == "max"
    assert s.operator.response_time == ro.LogNormal(6.0, 0.0)
    assert s.simulation.strategies == ("nominal_reroute", "dcpp")


# --- the net's edge graph ------------------------------------------------------------------------


def test_grid_town_edges_are_strongly_connected_for_passenger_cars():
    net = read_net(NETWORKS / "grid_town" / "net.net.xml")
    graph = checks.edge_graph(net, "passenger")
    normal = {e.id for e in net.edges.values() if e.function == "normal"}
    assert len(normal) == 48
    assert checks.reachable(graph, "A0A1") == normal
    digraph = nx.DiGraph([(a, b) for a, nexts in graph.items() for b in nexts])
    assert nx.is_strongly_connected(digraph)


def test_reachable_matches_networkx_on_urban_street():
    net = read_net(URBAN / "net.net.xml")
    graph = checks.edge_graph(net, "passenger")
    digraph = nx.DiGraph([(a, b) for a, nexts in graph.items() for b in nexts])
    for start in digraph:
        assert checks.reachable(graph, start) == nx.descendants(digraph, start) | {start}
    assert checks.reachable(graph, "Estub") == {"Estub"}  # leaves the net, no turnarounds
    assert "E1" in graph["E0"] and "E0" not in checks.reachable(graph, "E1")


# --- overrides and the resolved document ------------------------------------------------------


def test_with_overrides_returns_a_new_value(tmp_path):
    s = load(tmp_path, {"simulation.seed": 7})
    t = s.with_overrides(seed=11, strategies=["dcpp"])
    assert t is not s
    assert (t.simulation.seed, t.simulation.strategies) == (11, ("dcpp",))
    assert (s.simulation.seed, s.simulation.strategies) == (7, registry.defaults())
    assert t.ego is s.ego and t.obstacles is s.obstacles and t.odd is s.odd
    assert s.with_overrides(strategies="wait").simulation.strategies == ("wait",)
    assert s.with_overrides().resolved() == s.resolved()


@pytest.mark.parametrize(
    ("overrides", "key", "reason"),
    [
        ({"seed": -1}, "simulation.seed", "expected an integer >= 0, got -1"),
        ({"strategies": ["fly"]}, "simulation.strategies[0]", "unknown strategy 'fly'"),
    ],
)
def test_with_overrides_validates(tmp_path, overrides, key, reason):
    s = load(tmp_path)
    with pytest.raises(InputError) as info:
        s.with_overrides(**overrides)
    assert str(info.value).startswith(f"{s.source} (override): {key}: {reason}")


def test_resolved_is_json_and_round_trips(tmp_path):
    (tmp_path / "times.csv").write_text("3.0\n5.0\n")
    s = load(
        tmp_path,
        {
            "obstacle.0.width": 1.8,
            "operator.response_time": {"dist": "empirical", "file": "times.csv"},
            "operator.preference_order": ["parking", "sidewalk"],
            "simulation.seed": 5,
            "network.prepare": False,
        },
    )
    resolved = json.loads(json.dumps(s.resolved()))
    assert resolved["network"] == {"net": NET, "additional": [ADD], "prepare": False}
    assert resolved["ego"]["from"] == "Wstub" and resolved["ego"]["to"] == "Estub"
    assert resolved["ego"]["vtype"]["min_turning_radius"] == 5.0
    assert resolved["obstacle"][0] == {
        "id": "obstacle0",
        "lane": "E0_1",
        "pos": 100.0,
        "length": 5.0,
        "width": 1.8,
        "begin": 0.0,
        "duration": -1.0,
        "kind": "parked_vehicle",
    }
    assert resolved["demand"]["random_trips"]["end"] == 600.0
    assert resolved["assistance"]["max_rejections"] == 3
    assert resolved["odd"]["profile"] == str(PROFILES / "paper.toml")
    assert resolved["operator"]["response_time"] == {
        "dist": "empirical",
        "file": str(tmp_path.resolve() / "times.csv"),
    }
    assert resolved["simulation"]["seed"] == 5 and resolved["simulation"]["step_length"] == 0.1
    again = sc.parse_scenario(resolved, s.source)
    assert again.resolved() == s.resolved() and again.network == s.network
    assert again.operator == s.operator and again.obstacles == s.obstacles
    # and through a TOML file in another folder (every path is absolute)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    assert sc.load_scenario(write(elsewhere, resolved)).resolved() == s.resolved()


@pytest.mark.parametrize("name", ["urban_street", "two_way_single", "grid_town"])
def test_bundled_resolved_round_trips(name):
    s = sc.load_scenario(SCENARIOS / f"{name}.toml")
    assert sc.parse_scenario(json.loads(json.dumps(s.resolved())), s.source).resolved() == (
        s.resolved()
    )


def test_operator_spec_builds_a_seeded_operator(tmp_path):
    s = load(tmp_path, {"operator.latency": 0.2})
    op = s.operator.build(seed=3)
    assert isinstance(op, ro.RemoteOperator)
    assert (op.policy, op.latency, op.seed) == ("recommended", 0.2, 3)
    assert op.response_time == ro.Fixed(5.0)


def test_obstacle_helpers_and_planning_vehicle(tmp_path):
    s = load(tmp_path, {"obstacle.0.begin": 20.0, "obstacle.0.duration": 100.0})
    o = s.obstacles[0]
    assert (o.edge, o.lane_index, o.end) == ("E0", 1, 120.0)
    vehicle = s.ego.vtype.planning_vehicle()
    assert (vehicle.length, vehicle.width, vehicle.min_turning_radius) == (4.6, 1.9, 5.0)


def test_odd_profile_is_the_loaded_value(tmp_path):
    s = load(tmp_path, {"odd.profile": str(PROFILES / "urban.toml")})
    assert isinstance(s.odd, odd.OddProfile)
    assert s.odd.allows("opposite_lane")


def test_reading_a_scenario_imports_no_co_simulation():
    """study sits beside cosim (docs/architecture.md): a scenario is read and validated
    without the state machine, libsumo or the planner loaded."""
    import subprocess
    import sys

    code = (
        "import sys; from dcpp_sumo.study import fleet, scenario; "
        f"scenario.load_scenario({str(ROOT / 'scenarios' / 'two_way_single.toml')!r}); "
        "print(sorted(m for m in sys.modules if m.startswith(('dcpp_sumo.cosim', 'libsumo', "
        "'ompl', 'dcpp_sumo.dcpp.planning'))))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
