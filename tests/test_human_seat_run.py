"""A person's answers in real SUMO runs: two_way_single with ``[operator] policy = "human"``
gets a control centre with seats; a scripted answerer answers through
``ControlCentre.answer`` from the run's step hook (the console's path)."""

from __future__ import annotations

import json
import multiprocessing
import time

import pytest

from dcpp_sumo.operators import fit
from dcpp_sumo.run import folder as runs
from dcpp_sumo.study.scenario import load_scenario
from tests.conftest import ROOT

TWO_WAY = ROOT / "scenarios" / "two_way_single.toml"
END = 360.0
THINK_WALL_S = 0.2  # the scripted person's wall-clock time from "shown" to the click


def _scripted_run(doc: dict, source: str, folder: str, script: str) -> None:
    """In a fresh interpreter (libsumo: one simulation per process): the run, with a seat
    named "tester". ``script`` "rank2": approve rank 2 of every request 3 simulated s after
    it got it; "timeout-replan-opposite": let the first request time out, ask for a re-plan
    of the second, approve the candidate over the oncoming lane of the third."""
    from pathlib import Path

    from dcpp_sumo.run.hooks import RunHooks
    from dcpp_sumo.run.runner import run_strategy
    from dcpp_sumo.study.scenario import parse_scenario

    shown: dict[int, float] = {}

    def opposite(offer) -> int:
        return next(c.rank for c in offer.candidate_set.candidates
                    if {m.parameter for m in c.odd_modifications} == {"opposite_lane"})  # fmt: skip

    def step(ctx, now: float) -> bool:
        for offer in ctx.centre.offers("tester", now):
            first = shown.setdefault(offer.request, time.monotonic())
            if now - offer.assigned_s < 3.0:
                continue
            time.sleep(max(first + THINK_WALL_S - time.monotonic(), 0.0))  # (holds the run)
            answer = ("approve", 2)
            if script != "rank2":
                answer = {1: None, 2: ("replan", None)}.get(offer.request, ("approve", None))
                if answer is None:
                    continue  # the first one times out
                if answer[0] == "approve":
                    answer = ("approve", opposite(offer))
            ctx.centre.answer("tester", offer.request, *answer, first, time.monotonic(), now)
        return False

    hooks = RunHooks("tester", on_step=step)
    run_strategy(parse_scenario(doc, source), "dcpp", Path(folder), hooks=hooks)


def _run(tmp_path, script: str, operators: dict | None = None):
    base = load_scenario(TWO_WAY)
    doc = base.resolved()
    doc["simulation"]["end"] = END
    doc["demand"]["random_trips"]["end"] = END
    doc["operator"] = {"policy": "human", "response_time": {"dist": "fixed", "value": 1.0},
                       "latency": 0.1}  # fmt: skip
    if operators is not None:
        doc["operators"] = operators
    folder = tmp_path / "run"
    proc = multiprocessing.get_context("spawn").Process(
        target=_scripted_run, args=(doc, str(base.source), str(folder), script)
    )
    proc.start()
    proc.join(600)
    assert proc.exitcode == 0
    return folder


def _assisted_parameters(folder) -> set[str]:
    trajectory = runs.read_trajectory(folder)
    return set(trajectory.loc[trajectory["assisted"], "odd_parameter"]) - {""}


@pytest.mark.slow
def test_a_seat_approving_rank_2_sends_the_ego_over_the_sidewalk(tmp_path):
    folder = _run(tmp_path, "rank2")
    assert runs.read_summary(folder)["status"] == "resolved"
    requests = runs.read_requests(folder)
    first = requests.iloc[0]
    assert first["operator"] == "human:tester" and first["action"] == "approve"
    assert first["chosen_rank"] == 2 and first["recommended_rank"] == 1
    assert first["decision_sim_s"] >= 3.0 - 1e-6
    assert first["decision_wall_s"] >= THINK_WALL_S
    # what rank 2 is comes from the candidates file the ego sent, not from the answer's row
    sent = json.loads(runs.candidates_path(folder, 1).read_text())
    rank2 = next(c for c in sent["candidates"] if c["rank"] == 2)
    assert "sidewalk" in {m["parameter"] for m in rank2["odd_modifications"]}
    used = _assisted_parameters(folder)
    assert "sidewalk" in used and "opposite_lane" not in used
    events = runs.read_events(folder)
    decisions = events[events["kind"] == "operator_decision"]["details"]
    assert decisions.str.contains("human:tester: approved rank 2").any()
    # operator fit reads the run: the ego's request 1 is its round 1
    decided = fit.human_decisions([folder])
    assert len(decided.rows) == len(requests) and decided.sets[0] == sent["candidates"]


@pytest.mark.slow
def test_a_timeout_and_a_replan_then_the_oncoming_lane(tmp_path):
    """The first request times out (a rejection: Algorithm 1 retries), the second is sent
    back for a re-plan (a new request, no rejection), the third is approved on the oncoming
    lane: the rows, the events and the trajectory say so."""
    folder = _run(tmp_path, "timeout-replan-opposite",
                  {"seats": ["tester"], "human_timeout_s": 8.0})  # fmt: skip
    summary = runs.read_summary(folder)
    assert summary["status"] == "resolved" and summary["ego"]["rejections"] == 1
    requests = runs.read_requests(folder)
    assert list(requests["outcome"][:3]) == ["timeout", "replan", "approved"]
    assert requests["decision_sim_s"].iloc[0] == pytest.approx(8.0)
    assert requests["decision_wall_s"].isna().iloc[0]
    events = runs.read_events(folder)
    details = list(events["details"])
    assert any(d.startswith("reject: timeout: human:tester did not answer in 8 s") for d in details)
    assert any("re-plan asked by the operator" in d for d in details)
    assert _assisted_parameters(folder) == {"opposite_lane"}
