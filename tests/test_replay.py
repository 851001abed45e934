"""The replay configuration of a run (what plain SUMO is given), the SSM device's carriers, the
opposite-lane test of a net and the self-contained folder of a failed run (no simulation)."""

from __future__ import annotations

import gzip
import xml.etree.ElementTree as ET

from dcpp_sumo.network.prepare import has_opposites
from dcpp_sumo.network.segments import load_segment_map
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import setup
from dcpp_sumo.study import strategies
from dcpp_sumo.study.scenario import load_scenario
from tests.conftest import DATA, NETWORKS, ROOT

SCENARIO = ROOT / "scenarios" / "two_way_single.toml"


def test_has_opposites(tmp_path):
    assert has_opposites(NETWORKS / "two_way_single" / "net.net.xml")
    plain = tmp_path / "plain.net.xml"
    plain.write_text("".join(ln for ln in (DATA / "tiny.net.xml").open() if "<neigh " not in ln))
    assert not has_opposites(plain)
    packed = tmp_path / "tiny.net.xml.gz"
    packed.write_bytes(gzip.compress((DATA / "tiny.net.xml").read_bytes()))
    assert has_opposites(packed)


def test_the_ssm_device_only_on_vehicles_sumo_never_drives_into_the_oncoming_lane(tmp_path):
    scenario = load_scenario(SCENARIO)
    routes = tmp_path / "r.rou.xml"
    edge = scenario.obstacles[0].edge
    routes.write_text(
        f'<routes><vehicle id="a" depart="0"><route edges="{edge}"/></vehicle>'
        '<vehicle id="b" depart="0"><route edges="elsewhere"/></vehicle></routes>'
    )
    plans = strategies.STRATEGIES
    assert setup.ssm_vehicles(scenario, plans["wait"], [routes], opposites=True) == ["ego"]
    assert setup.ssm_vehicles(scenario, plans["dcpp"], [routes], opposites=True) == ["ego"]
    assert setup.ssm_vehicles(scenario, plans["human"], [routes], opposites=True) == []
    assert setup.ssm_vehicles(scenario, plans["human"], [routes], opposites=False) == ["ego", "a"]


def test_replay_routes_hold_what_the_run_adds_through_libsumo():
    scenario = load_scenario(SCENARIO)
    types = setup.vehicle_types(scenario, load_segment_map(scenario.network.net))
    root = ET.fromstring(
        setup.replay_routes(scenario, strategies.STRATEGIES["wait"], types, ["Wstub", "E0"])
    )
    vtypes = {t.get("id"): t for t in root.iter("vType")}
    ego_type = vtypes[setup.AV_TYPE]
    assert ego_type.get("vClass") == scenario.odd.vehicle_class  # not the run's own class
    assert ego_type.get("lcOpposite") == "0" and ego_type.get("minGap") == "12"
    departs = [float(v.get("depart")) for v in root.iter("vehicle")]
    assert departs == sorted(departs)  # SUMO reads a route file by departure
    obstacle = scenario.obstacles[0]
    car = next(v for v in root.iter("vehicle") if v.get("id") == obstacle.id)
    assert car.find("stop").get("lane") == obstacle.lane
    assert car.find("route").get("edges") == obstacle.edge
    ego = next(v for v in root.iter("vehicle") if v.get("id") == "ego")
    assert ego.find("route").get("edges") == "Wstub E0"
    baseline = ET.fromstring(
        setup.replay_routes(scenario, strategies.STRATEGIES["baseline"], types, ["Wstub"])
    )
    assert [v.get("id") for v in baseline.iter("vehicle")] == ["ego"]  # no obstacle


def test_the_replay_config_is_sumos_own_with_relative_paths(tmp_path):
    folder = tmp_path / "runs" / "one"
    folder.mkdir(parents=True)
    net = NETWORKS / "two_way_single" / "net.net.xml"
    cmd = setup.sumo_command(net, [folder / "demand.rou.xml"], [], 7, 0.1, 300.0, folder)
    cmd += ["--device.ssm.explicit", "ego", "--device.ssm.file", str(folder / runs.SSM)]
    assert setup.write_replay_config(cmd, folder) == (folder / runs.SUMO_CONFIG).resolve()
    config = ET.parse(folder / runs.SUMO_CONFIG).getroot()
    value = {e.tag: e.get("value") for e in config.iter() if e.get("value") is not None}
    assert value["route-files"] == f"demand.rou.xml,{runs.REPLAY_ROUTES}"
    assert (folder / value["net-file"]).resolve() == net.resolve()
    assert value["tripinfo-output"] == runs.TRIPINFO and value["device.ssm.file"] == runs.SSM
    assert value["output-prefix"] == setup.REPLAY_PREFIX
    assert value["seed"] == "7" and value["time-to-teleport"] == "-1"
    assert str(tmp_path) not in (folder / runs.SUMO_CONFIG).read_text()


def test_a_failed_runs_folder_gets_copies_of_its_outside_inputs(tmp_path):
    outside = tmp_path / "cache"
    outside.mkdir()
    (outside / "net.net.xml").write_text("<net/>")
    (outside / "city.rou.xml").write_text("<routes/>")
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / runs.DEMAND_ROUTES).write_text("<routes/>")
    (folder / runs.SUMO_CONFIG).write_text(
        '<sumoConfiguration><input><net-file value="../cache/net.net.xml"/>'
        f'<route-files value="{runs.DEMAND_ROUTES},../cache/city.rou.xml"/></input>'
        '<output><tripinfo-output value="tripinfo.xml"/></output></sumoConfiguration>'
    )
    copies = runs.bundle_inputs(folder)
    assert sorted(p.name for p in copies) == ["city.rou.xml", "net.net.xml"]
    config = ET.parse(folder / runs.SUMO_CONFIG).getroot()
    assert config.find("input/net-file").get("value") == f"{runs.INPUTS}/net.net.xml"
    assert config.find("input/route-files").get("value") == (
        f"{runs.DEMAND_ROUTES},{runs.INPUTS}/city.rou.xml"
    )
    assert config.find("output/tripinfo-output").get("value") == "tripinfo.xml"  # untouched
    assert (folder / runs.INPUTS / "net.net.xml").read_text() == "<net/>"
