"""A person's answer in a real SUMO run: two_way_single with ``[operator] policy = "human"``
gets a control centre with one seat; a scripted answerer approves rank 2 through
``ControlCentre.answer`` from the run's step hook, and the ego drives the sidewalk."""

from __future__ import annotations

import json
import multiprocessing
import time

import pytest

from dcpp_sumo.run import folder as runs
from dcpp_sumo.study.scenario import load_scenario, parse_scenario
from tests.conftest import ROOT

TWO_WAY = ROOT / "scenarios" / "two_way_single.toml"
END = 360.0
THINK_WALL_S = 0.2  # the scripted person's wall-clock time from "shown" to the click


def _scripted_run(doc: dict, source: str, folder: str) -> None:
    """In a fresh interpreter (libsumo: one simulation per process): the run, with a seat
    named "tester" that approves rank 2 of every request 3 simulated s after it got it."""
    from pathlib import Path

    from dcpp_sumo.run.hooks import RunHooks
    from dcpp_sumo.run.runner import run_strategy

    shown: dict[int, float] = {}

    def step(ctx, now: float) -> bool:
        for offer in ctx.centre.offers("tester", now):
            shown.setdefault(offer.request, time.monotonic())
            if now - offer.assigned_s >= 3.0 and time.monotonic() - shown[offer.request] >= (
                THINK_WALL_S
            ):
                ctx.centre.answer("tester", offer.request, "approve", 2, shown[offer.request],
                                  time.monotonic(), now)  # fmt: skip
        return False

    run_strategy(parse_scenario(doc, source), "dcpp", Path(folder), hooks=RunHooks("tester",
                 on_step=step))  # fmt: skip


@pytest.mark.slow
def test_a_seat_approving_rank_2_sends_the_ego_over_the_sidewalk(tmp_path):
    base = load_scenario(TWO_WAY)
    doc = base.resolved()
    doc["simulation"]["end"] = END
    doc["demand"]["random_trips"]["end"] = END
    doc["operator"] = {"policy": "human", "response_time": {"dist": "fixed", "value": 1.0},
                       "latency": 0.1}  # fmt: skip
    folder = tmp_path / "run"
    proc = multiprocessing.get_context("spawn").Process(
        target=_scripted_run, args=(doc, str(base.source), str(folder))
    )
    proc.start()
    proc.join(600)
    assert proc.exitcode == 0
    summary = runs.read_summary(folder)
    assert summary["status"] == "resolved"
    requests = runs.read_requests(folder)
    first = requests.iloc[0]
    assert first["operator"] == "human:tester" and first["action"] == "approve"
    assert first["chosen_rank"] == 2 and first["recommended_rank"] == 1
    assert first["decision_sim_s"] >= 3.0 - 1e-6
    assert first["decision_wall_s"] >= THINK_WALL_S
    # what rank 2 is comes from the candidates file the ego sent, not from the answer's row
    sent = json.loads(runs.candidates_path(folder, 1).read_text())
    rank2 = next(c for c in sent["candidates"] if c["rank"] == 2)
    wanted = {m["parameter"] for m in rank2["odd_modifications"]}
    assert "sidewalk" in wanted
    trajectory = runs.read_trajectory(folder)
    used = set(trajectory.loc[trajectory["assisted"], "odd_parameter"]) - {""}
    assert "sidewalk" in used and "opposite_lane" not in used
    events = runs.read_events(folder)
    decisions = events[events["kind"] == "operator_decision"]["details"]
    assert decisions.str.contains("human:tester: approved rank 2").any()
