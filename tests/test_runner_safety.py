"""Real SUMO: the geometric safety check counts a forced overlap once (together with SUMO's own
record of it), and a run whose process crashes leaves a folder that names the signal and the
simulated time and that plain SUMO replays."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import threading
import xml.etree.ElementTree as ET
from unittest import mock

import pytest

from dcpp_sumo.cosim.clearance import merge_contacts
from dcpp_sumo.cosim.session import SumoSession, sumo_command
from dcpp_sumo.ids import DEFAULT_EGO_ID
from dcpp_sumo.network.netconvert import sumo_binary
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import loop, process, setup, summary
from dcpp_sumo.study.scenario import load_scenario, parse_scenario
from tests.conftest import NETWORKS, ROOT
from tests.gate import HANG_GUARD, gate, held

pytestmark = pytest.mark.slow
NET = NETWORKS / "two_way_single" / "net.net.xml"


def test_an_overlap_forced_by_move_to_xy_is_one_contact(tmp_path):
    rec = loop.RunRecord()
    with SumoSession(sumo_command(NET, [], [], 1, 0.1, 100.0, tmp_path)) as session:
        session.add_type("car", length=4.6, width=1.9)
        session.add_vehicle("parked", ["E0", "Estub"], 0.0, "car", depart_pos="90",
                            depart_lane="1")  # fmt: skip
        session.park("parked", "E0_1", 100.0, 1000.0)
        session.add_vehicle(DEFAULT_EGO_ID, ["Wstub", "E0", "Estub"], 1.0, "car")
        while not session.present(DEFAULT_EGO_ID):
            session.step()
        session.watch_around(DEFAULT_EGO_ID, loop.SAFETY_RADIUS)
        parked = session.state("parked")
        (px, py), yaw = parked.centre, parked.yaw
        for i in range(40):  # clear, then 1 s on top of the parked car, then clear past it
            shift = -30.0 if i < 10 else (1.0 if i < 20 else 15.0)
            session.move_centre(DEFAULT_EGO_ID, px + shift, py, yaw, 4.6)
            session.step()
            loop.check_clearance(session, session.time, rec)
        rec.clearance.pause()
    assert rec.clearance.min_clearance == 0.0 and rec.clearance.min_clearance_to == "parked"
    assert len(rec.clearance.contacts) == 1
    sumo = summary.sumo_ego_collisions(runs.collision_records(tmp_path / runs.COLLISIONS))
    contacts = merge_contacts(rec.clearance, sumo)
    assert [c.other for c in contacts] == ["parked"]  # SUMO's records of it do not add one
    assert "geometric" in contacts[0].seen_by and contacts[0].counted


def test_a_crash_names_signal_and_time_and_leaves_a_replayable_folder(tmp_path):
    base = load_scenario(ROOT / "scenarios" / "two_way_single.toml")
    doc = base.resolved()
    doc["simulation"]["end"] = doc["demand"]["random_trips"]["end"] = 500.0
    scenario = parse_scenario(doc, base.source)
    folder = tmp_path / "crashed"
    fifo, env = gate(tmp_path, 60.0)
    done: dict = {}
    worker = threading.Thread(
        target=lambda: done.update(process.simulate_in_process(scenario, "wait", folder))
    )
    with mock.patch.dict(os.environ, env):
        worker.start()
        with held(fifo) as waiting:  # the run stands at simulated 60 s
            (pid,) = waiting
            os.kill(pid, signal.SIGSEGV)  # as SUMO's own segmentation faults do
    worker.join(HANG_GUARD)
    assert done["status"] == "failed"
    error = done["error"]
    assert "signal 11 (SIGSEGV)" in error and "sumo -c sumo.sumocfg" in error
    simulated = float(re.search(r"after simulated time ([\d.]+) s", error).group(1))
    assert simulated >= 60.0
    assert "Fatal Python error" in _text(folder / runs.RUN_LOG)  # faulthandler's stack
    left = {p.name for p in folder.iterdir()}
    assert left <= {runs.SUMMARY, *process.FAILED_KEEP}
    assert {runs.SUMO_CONFIG, runs.REPLAY_ROUTES, runs.DEMAND_ROUTES, runs.INPUTS} <= left
    # the inputs from outside the folder were copied in: it replays anywhere
    config = ET.parse(folder / runs.SUMO_CONFIG).getroot()
    net = config.find("input/net-file").get("value")
    assert net.startswith(f"{runs.INPUTS}/") and (folder / net).is_file()
    proc = subprocess.run([str(sumo_binary("sumo")), "-c", str(folder / runs.SUMO_CONFIG)],
                          cwd=tmp_path, capture_output=True, text=True, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-500:]
    replayed = runs.read_tripinfo(folder / f"{setup.REPLAY_PREFIX}{runs.TRIPINFO}")
    assert "ego" in replayed.index and "parked_car" in replayed.index


def _text(path) -> str:
    return path.read_text(errors="replace") if path.is_file() else ""
