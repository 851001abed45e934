"""What keeps a run cheap (benchmarks/bench_run_overhead.py) without changing what it writes:
the pandas-free writers and summary figures agree with pandas to the byte and to the bit, the
libsumo subscriptions with the getters, a forked run with a spawned one; the command line and
a baseline run's process load no heavy library they do not use."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest

from dcpp_sumo.cosim.session import SumoSession, sumo_command
from dcpp_sumo.ids import DEFAULT_EGO_ID
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import loop, process, summary
from dcpp_sumo.study.scenario import load_scenario, parse_scenario
from tests.conftest import NETWORKS, ROOT

HEAVY = ("pandas", "scipy", "matplotlib", "ompl", "networkx", "lanelet2", "PIL")
"""Libraries a baseline run needs none of (the planner, plots, reports, frames)."""


@dataclass(frozen=True)
class Ev:
    time: float
    kind: str
    details: str


# --- writers: the bytes and frames pandas would give ---------------------------------------


@pytest.mark.parametrize(
    "events",
    [
        [],
        [Ev(0.1, "obstacle_placed", "van"), Ev(100.0, "blocked", "")],
        [
            Ev(12.3, "mrm", 'zero candidates: a "quoted", comma\nand a new line'),
            Ev(1e-05, "x", "\r"),
            Ev(1e16, "é", " lead,trail "),
        ],
    ],
)
def test_events_csv_is_what_pandas_writes(tmp_path, events):
    runs.write_events(tmp_path / runs.EVENTS, events)
    frame = pd.DataFrame([(e.time, e.kind, e.details) for e in events], columns=runs.EVENT_COLUMNS)
    frame.to_csv(tmp_path / "pandas.csv", index=False)
    assert (tmp_path / runs.EVENTS).read_bytes() == (tmp_path / "pandas.csv").read_bytes()
    assert len(runs.read_events(tmp_path)) == len(events)


TRAJECTORY_ROWS = [
    (0.1, 1.5, -2.25, 0.7854, 13.9, "E0_1", 3.5, "E0_1", "nominal", False, ""),
    (0.2, 2.5, math.nan, -3.1, 0.0, ":n1_0_0", 0.0, "", "executing", True, "opposite_lane"),
]
TABLES = {
    "trajectory": (loop.TRAJECTORY_COLUMNS, TRAJECTORY_ROWS),
    "edge samples": (loop.EDGE_COLUMNS, [(1.0, "bg1", "E0_0", 12.5, 8.0)]),
    "empty": (loop.TRAJECTORY_COLUMNS, []),
    "ints and missing": (("a", "b", "c"), [(1, None, "x"), (2, 2.5, None)]),
}


@pytest.mark.parametrize("name", list(TABLES))
def test_parquet_reads_back_as_the_pandas_written_frame(tmp_path, name):
    import pyarrow.parquet as pq

    columns, rows = TABLES[name]
    runs.write_trajectory(tmp_path / "new.parquet", rows, columns)
    pd.DataFrame(list(rows), columns=list(columns)).to_parquet(tmp_path / "pd.parquet", index=False)
    new, old = pd.read_parquet(tmp_path / "new.parquet"), pd.read_parquet(tmp_path / "pd.parquet")
    pd.testing.assert_frame_equal(new, old)
    a, b = pq.read_table(tmp_path / "new.parquet"), pq.read_table(tmp_path / "pd.parquet")
    assert a.schema.remove_metadata() == b.schema.remove_metadata()
    assert a.equals(b.replace_schema_metadata(None))  # values and nulls alike


# --- the summary's figures: pandas' sums and means to the last bit --------------------------


def _tripinfo(rows) -> str:
    lines = [
        f'  <tripinfo id="{vid}" depart="1.00" arrival="{arrival}" duration="9.00" '
        f'routeLength="50.00" waitingTime="0.00" timeLoss="{loss}" departDelay="0.00" '
        f'vType="t"/>'
        for vid, arrival, loss in rows
    ]
    return "<tripinfos>\n" + "\n".join(lines) + "\n</tripinfos>\n"


def test_traffic_figures_are_pandas_sums_and_means(tmp_path):
    rng = np.random.default_rng(7)
    rows = [(f"v{i}", "-1.00" if i % 7 == 0 else "20.00", f"{x:.2f}")
            for i, x in enumerate(rng.exponential(40.0, 3000))]  # fmt: skip
    rows += [("ego", "30.00", "3.30"), ("parked", "-1.00", "0.00"), ("nan", "5.00", "nan")]
    path = tmp_path / "tripinfo.xml"
    path.write_text(_tripinfo(rows))
    exclude = {"ego", "parked"}
    rec = loop.RunRecord(passed_obstacle_edges={f"v{i}" for i in range(0, 3000, 3)})
    got = summary.traffic_summary(runs.tripinfo_records(path), exclude, rec, {}, [], [])
    frame = runs.read_tripinfo(path)
    others = frame.loc[[i for i in frame.index if i not in exclude]]
    through = others.loc[[i for i in others.index if i in rec.passed_obstacle_edges]]
    assert got["vehicles"] == len(others)
    assert got["arrived"] == int(others["arrived"].sum())
    assert got["time_loss_s"] == round(float(others["timeLoss"].sum()), 3)
    assert got["mean_time_loss_s"] == round(float(others["timeLoss"].mean()), 3)
    assert got["obstacle_edge_time_loss_s"] == round(float(through["timeLoss"].sum()), 3)
    loss = others["timeLoss"].tolist()
    assert summary.column_sum(loss) == float(others["timeLoss"].sum())  # bit for bit
    assert summary.column_mean(loss) == float(others["timeLoss"].mean())


def test_records_are_the_frames_rows(tmp_path):
    path = tmp_path / "tripinfo.xml"
    path.write_text(_tripinfo([("a", "20.00", "1.50"), ("b", "-1.00", "7.25")]))
    records = runs.tripinfo_records(path)
    frame = runs.read_tripinfo(path)
    assert [r["id"] for r in records] == list(frame.index)
    for r in records:
        assert r == {"id": r["id"], **frame.loc[r["id"]].to_dict()}


def test_sumo_ego_collisions_from_records(tmp_path):
    (tmp_path / "c.xml").write_text(
        '<collisions>\n<collision time="3.10" type="collision" lane="E0_1" pos="5" '
        'collider="ego" victim="bg1"/>\n<collision time="4.00" type="frontal" lane="E0_0" '
        'pos="9" collider="bg2" victim="bg3"/>\n<collision time="7.50" type="collision" '
        'lane="E0_1" pos="2" collider="bg4" victim="ego"/>\n</collisions>\n'
    )
    records = runs.collision_records(tmp_path / "c.xml")
    assert summary.sumo_ego_collisions(records) == [(3.1, "bg1"), (7.5, "bg4")]
    assert len(runs.read_collisions(tmp_path / "c.xml")) == len(records)


# --- how a run's process starts -------------------------------------------------------------


def test_fork_only_where_nothing_is_shared(monkeypatch):
    for name in process.FORK_UNSAFE_MODULES:
        monkeypatch.delitem(sys.modules, name, raising=False)
    monkeypatch.setattr(threading, "active_count", lambda: 1)
    assert process.start_method() == "fork"
    monkeypatch.setitem(sys.modules, "libsumo", object())  # a process that simulated
    assert process.start_method() == "spawn"
    monkeypatch.delitem(sys.modules, "libsumo")
    monkeypatch.setitem(sys.modules, "ompl", object())  # ... or planned
    assert process.start_method() == "spawn"
    monkeypatch.delitem(sys.modules, "ompl")
    monkeypatch.setattr(threading, "active_count", lambda: 3)  # paired runs, sweeps
    assert process.start_method() == "spawn"


# --- in real SUMO ---------------------------------------------------------------------------

SCENARIO = ROOT / "scenarios" / "two_way_single.toml"


def _short(end: float = 200.0):
    base = load_scenario(SCENARIO)
    doc = base.resolved()
    doc["simulation"]["end"] = end
    doc["demand"]["random_trips"]["end"] = end
    return parse_scenario(doc, base.source)


@pytest.mark.slow
def test_subscriptions_give_what_the_getters_give(tmp_path):
    import libsumo

    net = NETWORKS / "two_way_single" / "net.net.xml"
    cmd = sumo_command(net, [], [], seed=1, step_length=0.1, end=80.0, outputs=tmp_path)
    seen = {"departed": 0, "arrived": 0, "present": 0}
    with SumoSession(cmd) as s:
        s.add_type("car", length=4.6, width=1.9)
        s.add_vehicle(DEFAULT_EGO_ID, ["Wstub", "E0", "Estub"], depart=1.0, vtype="car")
        for i in range(5):
            s.add_vehicle(f"c{i}", ["Wstub", "E0", "Estub"], depart=2.0 + 3 * i, vtype="car")
        while s.time < 80.0:
            s.step()
            assert s.departed() == list(libsumo.simulation.getDepartedIDList())
            assert s.arrived() == list(libsumo.simulation.getArrivedIDList())
            assert s.emergency_brakes() == list(
                libsumo.simulation.getEmergencyStoppingVehiclesIDList()
            )
            if DEFAULT_EGO_ID in s.departed():
                s.follow(DEFAULT_EGO_ID)
                seen["departed"] += 1
            seen["arrived"] += DEFAULT_EGO_ID in s.arrived()
            here = DEFAULT_EGO_ID in libsumo.vehicle.getIDList()
            assert s.present(DEFAULT_EGO_ID) == here
            assert (s.observed(DEFAULT_EGO_ID) is not None) == here
            if here:
                seen["present"] += 1
                assert s.observed(DEFAULT_EGO_ID) == s.state(DEFAULT_EGO_ID)
    assert seen["departed"] == seen["arrived"] == 1 and seen["present"] > 100


FORK_VS_SPAWN = """
import json, sys
from pathlib import Path
from dcpp_sumo.run import folder as runs
from dcpp_sumo.run import process
from tests.test_run_overhead import _short, _untimed

out, found = Path(sys.argv[1]), {}
assert process.start_method() == "fork"  # a fresh process: nothing shared
for method in ("fork", "spawn"):
    process.start_method = lambda m=method: m
    summary = process.run_isolated(_short(), "dcpp", out / method)
    found[method] = {
        "summary": runs.without_timings(summary),
        "events": (out / method / runs.EVENTS).read_text(),
        "round": _untimed(runs.read_json(runs.candidates_path(out / method, 1))),
        "trajectory": runs.read_trajectory(out / method).to_json(),
        "log": (out / method / runs.RUN_LOG).read_text(),
    }
print(json.dumps(found))
"""


@pytest.mark.slow
def test_a_forked_run_is_a_spawned_run(tmp_path):
    """From a process that loaded neither libsumo nor OMPL (the command line's), a forked run
    writes what a spawned one writes (this test's own process may have loaded both: the runs
    start from a fresh one)."""
    proc = subprocess.run([sys.executable, "-c", FORK_VS_SPAWN, str(tmp_path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=600, check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    found = json.loads(proc.stdout.strip().splitlines()[-1])
    fork, spawn = found["fork"], found["spawn"]
    assert fork["summary"]["status"] != "failed", fork["summary"]
    for key in ("summary", "events", "round", "trajectory"):
        assert fork[key] == spawn[key], key
    assert "t=60.0 s" in fork["log"] and "WARNING" not in fork["log"]


def _untimed(value):
    """A candidates document without its wall-clock ``timing_ms``."""
    if isinstance(value, dict):
        return {k: _untimed(v) for k, v in value.items() if k != "timing_ms"}
    return [_untimed(v) for v in value] if isinstance(value, list) else value


def _loaded_after(code: str) -> list[str]:
    """The :data:`HEAVY` modules a fresh interpreter has loaded after ``code``."""
    probe = (
        f"{code}\nimport sys, json\nprint(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    )
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True,
                         check=True, timeout=300)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_command_line_loads_nothing_heavy_for_a_run():
    code = (
        "import dcpp_sumo.cli\nfrom dcpp_sumo.run import paired, process\n"
        "from dcpp_sumo.study import scenario"
    )
    assert _loaded_after(code) == []


@pytest.mark.slow
def test_a_baseline_run_loads_nothing_heavy(tmp_path):
    """The run's own process, as run_strategy runs there: no planner, no pandas."""
    doc = json.dumps(_short(120.0).resolved())
    code = (
        "import json\nfrom pathlib import Path\nfrom dcpp_sumo.run import runner\n"
        "from dcpp_sumo.study.scenario import parse_scenario\n"
        f"doc = json.loads({doc!r})\n"
        f"runner.run_strategy(parse_scenario(doc, 'x'), 'baseline', Path({str(tmp_path)!r}))"
    )
    assert _loaded_after(code) == []
    assert runs.read_summary(tmp_path)["status"] == "no_assistance_needed"


@pytest.mark.slow
def test_the_console_script_ends_at_once_with_everything_written(tmp_path):
    """``run`` leaves through os._exit (no interpreter shutdown): its lines still reach a pipe
    and its folder is complete."""
    text = SCENARIO.read_text().replace('"../', f'"{ROOT}/')
    for old, new in (("end = 1200.0", "end = 120.0"), ("end = 1200 }", "end = 120 }")):
        assert old in text
        text = text.replace(old, new)
    scenario, out = tmp_path / "short.toml", tmp_path / "out"
    scenario.write_text(text)
    argv = [sys.executable, "-m", "dcpp_sumo.cli", "run", str(scenario), "--strategy",
            "baseline", "--out", str(out)]  # fmt: skip
    proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=300,
                          check=False)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines == ["run: baseline: no_assistance_needed", f"run: wrote {out}/"], proc.stdout
    assert runs.read_summary(out)["status"] == "no_assistance_needed"
    assert not list(tmp_path.glob(".out*"))  # no temporary folder or lock left
