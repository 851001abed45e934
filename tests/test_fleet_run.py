"""Fleet runs in real SUMO: the ego under its scenario id, its vehicle type in the manoeuvre,
automated vehicles of the background traffic asking one control centre (grid_town), and a
single-ego run unchanged by a one-operator centre."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pandas as pd
import pytest

from dcpp_sumo.cosim.fleet import fleet_summary, is_automated
from dcpp_sumo.events import Event, Reason, spans
from dcpp_sumo.operators import control_centre
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import process
from dcpp_sumo.study.scenario import load_scenario, parse_scenario
from tests.conftest import ROOT

TWO_WAY = ROOT / "scenarios" / "two_way_single.toml"
FLEET = ROOT / "scenarios" / "grid_town_fleet.toml"
FLEET_END = 500.0


def _doc(path, end: float) -> tuple[dict, str]:
    base = load_scenario(path)
    doc = base.resolved()
    doc["simulation"]["end"] = end
    doc["demand"]["random_trips"]["end"] = end
    return doc, str(base.source)


# --- pure ------------------------------------------------------------------------------------


def test_automated_trips_are_a_stable_share():
    ids = [f"bg{i}" for i in range(4000)]
    chosen = [v for v in ids if is_automated(v, 42, 0.25)]
    assert abs(len(chosen) / len(ids) - 0.25) < 0.03
    assert chosen == [v for v in ids if is_automated(v, 42, 0.25)]  # deterministic
    assert set(chosen) <= {v for v in ids if is_automated(v, 42, 0.5)}  # nested shares
    assert set(chosen) != {v for v in ids if is_automated(v, 43, 0.25)}  # per seed
    assert not any(is_automated(v, 42, 0.0) for v in ids)


def test_blocked_time_and_fleet_summary():
    events = {
        "a": [Event(10.0, "blocked"), Event(40.0, "resumed"), Event(50.0, "blocked")],
        "b": [Event(5.0, "arrived")],
        "c": [Event(1.0, "blocked"), Event(2.0, "mrm", Reason.LINK_OUTAGE), Event(3.0, "cleared")],
    }
    assert spans(events["a"], 60.0).blocked == pytest.approx(40.0)
    out = fleet_summary(None, events, 60.0, automated=3)
    assert out["automated"] == 3 and out["resolved"] == 1 and out["mrm"] == 1
    assert out["link_outages"] == 1 and out["blocked_vehicles"] == 2
    assert out["blocked_s"] == pytest.approx(42.0) and out["mean_blocked_s"] == pytest.approx(21.0)


# --- real SUMO -------------------------------------------------------------------------------


@pytest.mark.slow
def test_the_ego_runs_under_its_scenario_id_with_its_vehicle_type(tmp_path):
    """``ego.id = "av7"`` is the SUMO id (tripinfo, trajectory, readers); its type's accel and
    decel bound the assisted manoeuvre."""
    doc, source = _doc(TWO_WAY, 400.0)
    doc["ego"]["id"] = "av7"
    doc["ego"]["vtype"].update(accel=1.2, decel=2.5)
    folder = tmp_path / "av7"
    summary = process.run_isolated(parse_scenario(doc, source), "dcpp", folder)
    assert summary["status"] == "resolved", summary.get("error")
    trips = runs.read_tripinfo(folder / runs.TRIPINFO)
    assert "av7" in set(trips.index) and "ego" not in set(trips.index)
    assert summary["ego"]["arrived"] and summary["ego"]["time_loss_s"] is not None
    assert runs.ego_id(folder) == "av7" and "av7" in runs.excluded_ids(folder)
    trajectory = runs.read_trajectory(folder)
    assisted = trajectory[trajectory["assisted"]]
    assert len(assisted) > 20
    dv = np.diff(assisted["speed"].to_numpy()) / 0.1
    assert dv.max() <= 1.2 + 0.05, "the manoeuvre accelerated harder than the ego's type"
    assert dv.max() > 0.9, "the manoeuvre never reached the type's acceleration"
    assert not (folder / runs.REQUESTS).exists() and "fleet" not in summary


@pytest.mark.slow
def test_a_one_operator_centre_decides_as_the_egos_own_operator(tmp_path):
    """A single-ego run through a control centre of one operator (no [link]: the operator's
    latency) gives the summary of the run with the ego's own operator."""
    doc, source = _doc(TWO_WAY, 400.0)
    own = process.run_isolated(parse_scenario(doc, source), "dcpp", tmp_path / "own")
    doc["operators"] = {"count": 1}
    shared = process.run_isolated(parse_scenario(doc, source), "dcpp", tmp_path / "centre")
    fleet = shared.pop("fleet")
    assert fleet["automated"] == 1 and fleet["requests"] == own["ego"]["rounds"] >= 1
    for summary in (own, shared):
        summary.pop("timing")
        summary["ego"].pop("planning_ms")
    assert shared == own
    rows = pd.read_csv(tmp_path / "centre" / runs.REQUESTS)
    assert list(rows.columns) == list(control_centre.REQUEST_COLUMNS)
    assert set(rows["vehicle"]) == {"ego"}


@pytest.fixture(scope="module")
def staffed(tmp_path_factory):
    """grid_town_fleet shortened to FLEET_END s, dcpp, with 1 and with 4 operators."""
    out = tmp_path_factory.mktemp("fleet")
    doc, source = _doc(FLEET, FLEET_END)

    def one(count: int):
        d = {**doc, "operators": {**doc["operators"], "count": count}}
        folder = out / f"ops{count}"
        return folder, process.run_isolated(parse_scenario(d, source), "dcpp", folder)

    with ThreadPoolExecutor(2) as pool:
        return dict(zip((1, 4), pool.map(one, (1, 4)), strict=True))


def _requests(folder) -> pd.DataFrame:
    return pd.read_csv(folder / runs.REQUESTS)


@pytest.mark.slow
def test_blocked_automated_vehicles_are_resolved_through_the_centre(staffed):
    folder, summary = staffed[4]
    assert summary["status"] != "failed", summary.get("error")
    fleet = summary["fleet"]
    requests = _requests(folder)
    assert len(requests) == fleet["requests"] and fleet["operators"] == 4
    assert requests["vehicle"].nunique() >= 3, "fewer than 3 vehicles asked"
    assert fleet["resolved"] >= 3 and fleet["automated"] > 20
    events = pd.read_csv(folder / runs.FLEET_EVENTS)
    assert list(events.columns) == list(runs.FLEET_EVENT_COLUMNS)
    resumed = set(events.loc[events["kind"] == "resumed", "vehicle"])
    assert len(resumed - {"ego"}) >= 2, "no automated vehicle of the fleet was resolved"
    assert summary["traffic"]["teleports"] == 0


@pytest.mark.slow
def test_no_operator_serves_two_requests_at_once(staffed):
    for folder, _ in staffed.values():
        rows = _requests(folder).dropna(subset=["assigned", "decided"])
        records = rows.to_dict("records")
        assert records and control_centre.busy_overlaps(records) == []


@pytest.mark.slow
def test_one_operator_makes_them_wait_longer_than_four(staffed):
    one, four = staffed[1][1]["fleet"], staffed[4][1]["fleet"]
    assert one["mean_wait_s"] > four["mean_wait_s"] + 5.0
    assert one["p95_wait_s"] > four["p95_wait_s"]
    assert one["operator_utilisation"] > four["operator_utilisation"]


@pytest.mark.slow
def test_vehicles_under_remote_control_touch_nobody(staffed):
    for folder, summary in staffed.values():
        fleet = summary["fleet"]
        events = pd.read_csv(folder / runs.FLEET_EVENTS)
        assert fleet["contacts"] == 0, events[events["kind"] == "contact"]
        assert fleet["min_clearance_m"] is not None and fleet["min_clearance_m"] > 0.0


def test_the_fleet_contact_check_finds_overlapping_footprints():
    from types import SimpleNamespace

    from dcpp_sumo.cosim.fleet import Fleet
    from dcpp_sumo.cosim.session import VehicleState

    def car(vid, x):  # heading east (SUMO angle 90), front at x
        return VehicleState(vid, "l_0", 0.0, 0.0, x, 0.0, 90.0, 5.0, 2.0)

    others = {"near": car("near", 14.0), "apart": car("apart", 30.0)}
    session = SimpleNamespace(
        observed=lambda vid: car(vid, 10.0),
        neighbours=lambda at, r, skip: [v for v in others.values() if abs(v.x - at[0]) <= r],
    )
    moved = SimpleNamespace(ego=SimpleNamespace(moved=True))
    standing = SimpleNamespace(ego=SimpleNamespace(moved=False))
    fleet = SimpleNamespace(session=session, active={"av": moved, "still": standing},
                            contacts={}, min_clearance=float("inf"))  # fmt: skip
    Fleet.check_contacts(fleet, 12.5)
    assert fleet.contacts == {("av", "near"): 12.5}  # 5-m cars 4 m apart overlap
    assert fleet.min_clearance == 0.0
    others["near"] = car("near", 16.0)  # 1 m between them
    fleet.contacts, fleet.min_clearance = {}, float("inf")
    Fleet.check_contacts(fleet, 13.0)
    assert fleet.contacts == {} and fleet.min_clearance == pytest.approx(1.0)
