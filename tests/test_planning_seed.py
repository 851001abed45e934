"""OMPL's seed: a path depends on the seed and the problem only, never on what the process
planned before (issue 15: "the first OMPL seed in a process wins and tests depend on test
order")."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.ndimage import distance_transform_edt

from dcpp_sumo.dcpp import planning
from dcpp_sumo.dcpp.occupancy import GridFrame
from dcpp_sumo.dcpp.planning import PlannerSettings, Pose, Vehicle
from tests.conftest import ROOT

RRT = PlannerSettings(analytic=False)
"""Sampling only: every path below is RRT*'s."""


def _scene():
    """A 40 m × 16 m open area with a 6 m × 8 m block in the middle of the straight line."""
    frame = GridFrame.around((-20.0, -8.0, 20.0, 8.0), 0.2)
    rows, cols = frame.shape
    free = np.ones((rows, cols), dtype=bool)
    free[[0, -1], :] = free[:, [0, -1]] = False
    r, c = frame.cells(np.array([-3.0, 3.0]), np.array([-6.0, 2.0]))
    free[r[0] : r[1], c[0] : c[1]] = False
    return distance_transform_edt(free) * frame.resolution, frame


def plan(seed: int) -> list[list[float]]:
    """The RRT* path around the block with ``seed`` (poses rounded to the micrometre)."""
    clearance, frame = _scene()
    planning.seed(seed)
    path = planning.plan_path(clearance, frame, Pose(-14.0, 0.0, 0.0), Pose(14.0, 0.0, 0.0),
                              Vehicle(), RRT)  # fmt: skip
    assert path.planner == "rrt_star" and path.iterations > 0
    return np.round(path.poses, 6).tolist()


def _fresh(seed: int) -> list[list[float]]:
    """:func:`plan` in a new interpreter (nothing planned before)."""
    code = (
        f"import json; from tests.test_planning_seed import plan; print(json.dumps(plan({seed})))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True, timeout=120)  # fmt: skip
    assert "Error" not in out.stderr, out.stderr  # OMPL's "already started" is not shown
    return json.loads(out.stdout)


def test_a_seed_gives_the_path_of_a_fresh_process_whatever_was_planned_before():
    first = plan(3)
    assert plan(3) == first  # the second solve does not go on with the first one's samples
    later = plan(7)  # another seed takes effect in the same process
    assert later != first
    assert later == _fresh(7)
    assert plan(3) == first


def test_the_seed_must_be_positive():
    with pytest.raises(ValueError, match="seed"):
        planning.seed(0)


@pytest.mark.slow
def test_a_request_plans_in_a_busy_process_what_it_plans_in_a_fresh_one(tmp_path):
    """``dcpp-sumo plan`` of a scene RRT* samples, seed 7, after other requests (seeds 8 and 7)
    in this process: the JSON of a fresh process."""
    from tests.test_plan_cli import SLALOM, plan_json, run

    for seed, name in ((8, "other"), (7, "busy")):
        code, _, err = run(*SLALOM, "--seed", seed, "--out", tmp_path / f"{name}.json")
        assert code == 0, err
    busy = json.loads((tmp_path / "busy.json").read_text())
    busy.pop("timing_ms")
    fresh = plan_json(tmp_path, SLALOM, 7, "fresh")
    assert any(c["planner"] == "rrt_star" for c in fresh["candidates"])

    def paths(data):
        return [(c["planner"], c["path"]) for c in data["candidates"]]

    assert paths(busy) == paths(fresh)
