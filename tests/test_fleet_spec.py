"""Fleet-scale scenario keys: validation with key paths, and obstacles over the day."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from dcpp_sumo.errors import InputError
from dcpp_sumo.network.sumo_reader import read_net
from dcpp_sumo.operators.remote_operator import Fixed, LogNormal
from dcpp_sumo.study import fleet
from dcpp_sumo.study.placement import qualifying_lanes
from tests.conftest import NETWORKS

SRC = "s.toml"


@pytest.fixture(scope="module")
def net():
    return read_net(NETWORKS / "grid_town" / "net.net.xml")


def test_a_full_fleet_table_reads(net):
    data = {
        "fleet": {"automated_share": 0.2},
        "operators": {"count": 3, "discipline": "most_blocked_first"},
        "obstacle_process": [
            {"rate_per_h": 60.0, "duration": {"dist": "lognormal", "median": 240.0, "sigma": 0.5}}
        ],
        "link": {
            "latency": {"dist": "fixed", "value": 0.1},
            "outage": {"rate_per_h": 0.5, "duration": {"dist": "fixed", "value": 20.0}},
        },
    }
    assert fleet.read_fleet(data, SRC).automated_share == 0.2
    assert fleet.read_operators(data, SRC) == fleet.OperatorsSpec(3, "most_blocked_first")
    (process,) = fleet.read_processes(data, Path("."), net, SRC)
    assert process.where == "single_lane_roads" and process.duration == LogNormal(240.0, 0.5)
    link = fleet.read_link(data, Path("."), SRC)
    assert link.latency == Fixed(0.1) and link.outage_rate_per_h == 0.5
    assert fleet.read_operators({}, SRC) == fleet.OperatorsSpec(1, "fifo")
    mixed = {"operators": {"count": 3, "seats": ["alice", "bob"], "human_timeout_s": 60.0,
                           "on_timeout": "simulated"}}  # fmt: skip
    spec = fleet.read_operators(mixed, SRC)
    assert (spec.count, spec.seats, spec.human_timeout_s, spec.on_timeout) == (
        3, ("alice", "bob"), 60.0, "simulated",
    )  # fmt: skip
    people = fleet.read_operators({"operators": {"seats": ["alice"]}}, SRC)
    assert (people.count, people.timeout_policy) == (0, "recommended")  # no simulated ones


@pytest.mark.parametrize(
    "data, message",
    [
        ({"fleet": {"automated_share": 1.5}}, "fleet.automated_share: must be <= 1, got 1.5"),
        ({"fleet": {"share": 0.2}}, "fleet.share: unknown key (valid: automated_share)"),
        ({"operators": {"count": 0}}, "operators.count: expected an integer >= 1, got 0"),
        ({"operators": {"count": True}}, "operators.count: expected an integer >= 1, got True"),
        ({"operators": {"count": 10**30}}, "operators.count: too large"),
        ({"operators": {"discipline": "lifo"}}, "operators.discipline: unknown discipline 'lifo'"),
        ({"operators": {"seats": "alice"}}, "operators.seats: expected a list, got 'alice'"),
        ({"operators": {"seats": ["a", "a"]}}, "operators.seats[1]: 'a' listed twice"),
        ({"operators": {"seats": ["al ice"]}}, "operators.seats[0]: 'al ice': 1 to 40 letters"),
        ({"operators": {"seats": [3]}}, "operators.seats[0]: expected a seat name, got 3"),
        ({"operators": {"seats": ["a"], "count": -1}},
         "operators.count: expected an integer >= 0, got -1"),
        ({"operators": {"human_timeout_s": 0}}, "operators.human_timeout_s: must be > 0, got 0"),
        ({"operators": {"human_timeout_s": "1m"}},
         "operators.human_timeout_s: expected a number, got '1m'"),
        ({"operators": {"on_timeout": "mrm"}},
         "operators.on_timeout: unknown on_timeout 'mrm' (valid: reject, simulated)"),
        ({"operators": {"timeout_policy": "human"}},
         "operators.timeout_policy: unknown policy 'human'"),
        ({"obstacle_process": [{"duration": {"dist": "fixed", "value": 1}}]},
         "obstacle_process[0].rate_per_h: missing"),
        ({"obstacle_process": [{"rate_per_h": 5, "duration": {"dist": "normal"}}]},
         "obstacle_process[0].duration.dist: unknown distribution 'normal'"),
        ({"obstacle_process": [{"rate_per_h": 5, "duration": {"dist": "fixed", "value": 1},
                                "where": ["nope_0"]}]},
         "obstacle_process[0].where: lanes not in"),
        ({"obstacle_process": {"rate_per_h": 5}}, "obstacle_process: expected an array of tables"),
        ({"link": {"outage": {"rate_per_h": 1.0}}}, "link.outage.duration: missing"),
        ({"link": {"latency": {"dist": "fixed", "value": "1s"}}},
         "link.latency.value: expected a number, got '1s'"),
    ],
)  # fmt: skip
def test_bad_fleet_keys_name_file_key_and_reason(net, data, message):
    with pytest.raises(InputError) as info:
        fleet.read_fleet(data, SRC)
        fleet.read_operators(data, SRC)
        fleet.read_processes(data, Path("."), net, SRC)
        fleet.read_link(data, Path("."), SRC)
    assert str(info.value).startswith(f"{SRC}: {message}")


def test_obstacles_over_the_day(net):
    process = fleet.ObstacleProcess(rate_per_h=30.0, where="single_lane_roads",
                                    duration=Fixed(600.0))  # fmt: skip
    horizon = 36_000.0
    events = fleet.obstacle_events(process, 0, net, "passenger", horizon, seed=4)
    assert events == fleet.obstacle_events(process, 0, net, "passenger", horizon, seed=4)
    assert events != fleet.obstacle_events(process, 0, net, "passenger", horizon, seed=5)
    qualifying = {p.lane for p in qualifying_lanes(net, "passenger", "single_lane_roads", 5.0)}
    assert {e.lane for e in events} <= qualifying
    assert 240 <= len(events) <= 360  # 300 expected in 10 h (some skipped when all are busy)
    by_lane: dict[str, list] = {}
    for e in events:
        by_lane.setdefault(e.lane, []).append(e)
    for items in by_lane.values():  # one obstacle at a time per lane
        for a, b in itertools.pairwise(items):
            assert b.begin >= a.begin + a.duration - 0.1
    assert len({e.id for e in events}) == len(events)
    assert all(0 < e.begin < horizon for e in events)


def _grid_town_with_fleet(tmp_path):
    import tomllib

    from tests.conftest import ROOT

    source = ROOT / "scenarios" / "grid_town.toml"
    data = tomllib.loads(source.read_text())
    data["network"]["net"] = str((source.parent / data["network"]["net"]).resolve())
    data["network"]["additional"] = [
        str((source.parent / a).resolve()) for a in data["network"].get("additional", [])
    ]
    data["odd"] = {"profile": str(ROOT / "odd_profiles" / "urban.toml")}
    data["fleet"] = {"automated_share": 0.3}
    data["operators"] = {"count": 2, "discipline": "most_blocked_first"}
    data["obstacle_process"] = [
        {"rate_per_h": 120.0, "duration": {"dist": "fixed", "value": 90.0}, "length": 6.0}
    ]
    data["link"] = {"latency": {"dist": "fixed", "value": 0.2}}
    return data, tmp_path / "fleet.toml"


def test_a_scenario_with_fleet_tables(tmp_path):
    from dcpp_sumo.study.scenario import parse_scenario

    data, path = _grid_town_with_fleet(tmp_path)
    s = parse_scenario(data, path)
    placed = [o for o in s.obstacles if o.process == 0]
    listed = [o for o in s.obstacles if o.process is None]
    assert placed and len(listed) == len(data.get("obstacle", []))
    assert all(o.length == 6.0 and o.duration == 90.0 for o in placed)
    assert s.fleet.shared_centre and s.fleet.operators.count == 2
    again = parse_scenario(s.resolved(), path)
    assert again.resolved() == s.resolved() and again.obstacles == s.obstacles
    other = s.with_overrides(seed=s.simulation.seed + 1)
    assert [o for o in other.obstacles if o.process is None] == listed
    assert [o.begin for o in other.obstacles if o.process == 0] != [o.begin for o in placed]
    assert (
        "obstacle_process"
        not in parse_scenario(
            {k: v for k, v in data.items() if k not in fleet.TABLES}, path
        ).resolved()
    )


def test_no_obstacle_appears_where_another_stands(tmp_path):
    """The bundled fleet scenario's process never puts a parked car on the lane of its fixed
    breakdown while that stands, nor two of its own at once."""
    from dcpp_sumo.study.scenario import UNTIL_END, load_scenario
    from tests.conftest import ROOT

    base = load_scenario(ROOT / "scenarios" / "grid_town_fleet.toml")
    end = base.simulation.end
    for seed in range(1, 13):
        scenario = base.with_overrides(seed=seed)
        by_lane: dict[str, list[tuple[float, float]]] = {}
        for o in scenario.obstacles:
            stop = end if o.duration == UNTIL_END else o.begin + o.duration
            by_lane.setdefault(o.lane, []).append((o.begin, stop))
        assert sum(o.process is not None for o in scenario.obstacles) > 10
        for spans in by_lane.values():
            spans.sort()
            assert all(a1 >= b0 - 0.15 for (_, b0), (a1, _) in itertools.pairwise(spans)), spans


def test_seats_and_the_human_policy_in_a_scenario(tmp_path):
    """Mixed pools and ``policy = "human"`` read, survive ``resolved`` and build the centre."""
    from dcpp_sumo.run.setup import control_centre
    from dcpp_sumo.study.scenario import parse_scenario

    data, path = _grid_town_with_fleet(tmp_path)
    data["operators"] = {"count": 3, "seats": ["alice", "bob"], "human_timeout_s": 45.0,
                         "on_timeout": "simulated"}  # fmt: skip
    s = parse_scenario(data, path)
    again = parse_scenario(s.resolved(), path)
    assert again.resolved() == s.resolved() and again.fleet.operators == s.fleet.operators
    centre = control_centre(s)
    assert (centre.count, centre.seats, centre.timeout) == (3, ("alice", "bob"), 45.0)
    single, _ = _grid_town_with_fleet(tmp_path)
    for key in ("fleet", "operators", "obstacle_process", "link"):
        single.pop(key)
    single["operator"] = {"policy": "human"}
    s = parse_scenario(single, path)
    assert s.shared_centre and not s.fleet.shared_centre
    centre = control_centre(s, seat="ann")
    assert (centre.count, centre.seats) == (0, ("ann",))
    assert parse_scenario(s.resolved(), path).resolved() == s.resolved()
    with pytest.raises(InputError, match="seat: 'a b'"):
        control_centre(s, seat="a b")
