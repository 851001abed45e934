"""``dcpp-sumo plan``: FindPathCandidates on the bundled networks, end to end, no mocks."""

from __future__ import annotations

import contextlib
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dcpp_sumo.cli import main
from dcpp_sumo.dcpp.candidates import pose_at
from dcpp_sumo.dcpp.planning import Vehicle
from dcpp_sumo.dcpp.routing import Location
from dcpp_sumo.network.segments import load_segment_map
from tests.conftest import NETWORKS, ROOT

PROFILES = ROOT / "odd_profiles"
URBAN = NETWORKS / "urban_street"
URBAN_NET = ["--net", URBAN / "net.net.xml", "--additional", URBAN / "urban_street.add.xml"]
NET_ODD = [*URBAN_NET, "--odd", PROFILES / "urban.toml"]
EGO = ["--ego", "E2_1:52.5"]
OBSTACLE = ["--obstacle", "E2_1:60:5"]
SCENE = [*NET_ODD, *EGO]
SPACING = 0.5 + 1e-3  # poses every ≤ 0.5 m; the JSON rounds to mm


def run(*argv) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["plan", *(str(a) for a in argv)])
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    folder = tmp_path_factory.mktemp("plan")
    out, png = folder / "candidates.json", folder / "candidates.png"
    code, stdout, stderr = run(*SCENE, *OBSTACLE, "--out", out, "--png", png)
    assert code == 0, stderr
    return out, png, stdout


def test_candidates_json(planned):
    out, _, _ = planned
    data = json.loads(out.read_text())
    assert data["schema"] == 1
    assert data["seed"] == 1  # the plan command's default
    assert data["vehicle"] == {"length": 4.6, "width": 1.9, "min_turning_radius": 5.0}
    assert len(data["obstacles"]) == 1 and len(data["obstacles"][0]["polygon"]) == 5
    t = data["timing_ms"]
    assert set(t) == {"load", "prepare", "map_update", "phase1", "phase2", "total"}
    assert t["total"] >= t["prepare"] + t["map_update"] + t["phase1"] + t["phase2"] - 0.01
    found = data["candidates"]
    assert len(found) >= 1
    recommended = [c for c in found if c["recommended"]]
    assert len(recommended) == 1
    assert recommended[0]["rank"] == 1
    assert recommended[0]["cost"] == min(c["cost"] for c in found)
    assert [c["rank"] for c in found] == list(range(1, len(found) + 1))
    costs = [c["cost"] for c in found]
    assert costs == sorted(costs)
    for c in found:
        assert c["length_m"] == c["cost_terms"]["length"] > 0
        assert c["route_segments"][0] == "E2_1"
        path = np.array(c["path"], dtype=float)
        assert all(len(row) == 4 for row in c["path"])
        assert np.isfinite(path).all()
        assert set(np.abs(path[:, 3])) == {1.0}
        steps = np.linalg.norm(np.diff(path[:, :2], axis=0), axis=1)
        assert steps.max() <= SPACING
        assert abs(steps.sum() - c["length_m"]) < 0.05


def test_path_starts_at_the_ego_centre(planned):
    """--ego is the front bumper (SUMO): the path of the centre starts half a length behind."""
    out, _, _ = planned
    m = load_segment_map(URBAN / "net.net.xml", [URBAN / "urban_street.add.xml"])
    start = pose_at(m, Location("E2_1", 52.5), Vehicle())
    assert start.x == pytest.approx(pose_at(m, Location("E2_1", 50.2), Vehicle(length=0.0)).x)
    for c in json.loads(out.read_text())["candidates"]:
        x, y, yaw, _ = c["path"][0]
        assert math.hypot(x - start.x, y - start.y) < 0.01
        assert abs(math.remainder(yaw - start.yaw, 2 * math.pi)) < 0.01


def test_table_on_stdout(planned):
    out, png, stdout = planned
    lines = stdout.splitlines()
    assert lines[0].split()[:3] == ["rank", "cost", "length"]
    first = lines[1].split()
    assert first[0] == "*" and first[1] == "1"
    best = json.loads(out.read_text())["candidates"][0]
    assert float(first[2]) == pytest.approx(best["cost"], abs=0.05)
    assert lines[-2:] == [str(out), str(png)]


def test_png_decodes(planned):
    import matplotlib.image

    _, png, _ = planned
    image = matplotlib.image.imread(png)
    height, width = image.shape[:2]
    assert 500 <= width <= 4000 and 300 <= height <= 3000
    assert width > height  # the map and the side panel side by side
    assert image.shape[2] in (3, 4) and image[..., :3].std() > 0.05  # not blank


def test_no_overwrite_without_force(planned):
    out, png, _ = planned
    before = out.read_bytes(), png.read_bytes()
    code, stdout, stderr = run(*SCENE, *OBSTACLE, "--out", out, "--png", png)
    assert code == 2 and stdout == ""
    assert len(stderr.splitlines()) == 1 and "exists already (use --force" in stderr
    assert (out.read_bytes(), png.read_bytes()) == before


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--ego", "NOPE_1:52.5", *OBSTACLE], "--ego 'NOPE_1:52.5': 'NOPE_1' is not a segment"),
        (["--ego", "E2_1:500", *OBSTACLE], "position 500 m outside 0..118.8 m"),
        (["--ego", "E2_1", *OBSTACLE], "--ego 'E2_1': expected LANE:POS"),
        (["--ego", "E2_1:54", *OBSTACLE], "inside the blocked part"),
        ([*EGO, "--obstacle", "E2_1"], "--obstacle 'E2_1': expected LANE:POS"),
        ([*EGO, "--obstacle", "E2_1:60:0"], "length and width must be > 0"),
        ([*EGO, "--obstacle", "E2_1:600"], "pos 600 m outside the lane"),
        ([*EGO, "--obstacle", "NOPE_1:60"], "obstacle lane 'NOPE_1'"),
        ([*EGO, *OBSTACLE, "--target", "NOPE_1:3"], "--target 'NOPE_1:3'"),
        ([*EGO, *OBSTACLE, "--target-distance", "-1"], "--target-distance"),
        ([*EGO, *OBSTACLE, "--k", "0"], "--k: must be >= 1"),
        ([*EGO, *OBSTACLE, "--seed", "0"], "--seed: must be in 1.."),
        ([*EGO, *OBSTACLE, "--vehicle-width", "0"], "--vehicle-width"),
        ([*EGO, *OBSTACLE, "--min-turning-radius", "nan"], "--min-turning-radius"),
        ([*EGO, *OBSTACLE, "--resolution", "5"], "--resolution"),
        ([*EGO, *OBSTACLE, "--odd", PROFILES / "none.toml"], "none.toml: file not found"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, argv, message):
    out = tmp_path / "c.json"
    code, stdout, stderr = run(*NET_ODD, *argv, "--out", out)
    assert code == 2, stderr
    assert stdout == ""
    assert len(stderr.strip().splitlines()) == 1, stderr
    assert stderr.startswith("dcpp-sumo: error: ") and message in stderr
    assert "Traceback" not in stderr
    assert not out.exists()


def test_blocked_one_lane_street_has_zero_candidates(tmp_path):
    out = tmp_path / "c.json"
    code, stdout, stderr = run(
        "--net",
        NETWORKS / "two_way_single" / "net.net.xml",
        "--odd",
        PROFILES / "nominal.toml",
        "--ego",
        "E0_1:92.5",
        "--obstacle",
        "E0_1:100",
        "--out",
        out,
    )
    assert code == 1
    assert stdout == ""
    assert len(stderr.strip().splitlines()) == 1 and "Zero candidates found" in stderr
    assert not out.exists()


SLALOM = [*NET_ODD, "--ego", "E1_3:40", "--obstacle", "E1_3:50", "--obstacle", "E1_2:80",
          "--target", "E1_2:110"]  # fmt: skip
"""One lane-aligned shift cannot pass both cars: RRT* samples a path (it depends on the seed)."""


def plan_json(tmp_path: Path, scene: list, seed: int, name: str) -> dict:
    out = tmp_path / f"{name}.json"
    argv = [str(a) for a in (*scene, "--seed", str(seed), "--out", out)]
    proc = subprocess.run(
        [sys.executable, "-m", "dcpp_sumo.cli", "plan", *argv],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "leaked" not in proc.stderr and "nanobind" not in proc.stderr
    data = json.loads(out.read_text())
    data.pop("timing_ms")
    return data


@pytest.mark.slow
@pytest.mark.parametrize(
    "scene", [[*SCENE, *OBSTACLE], SLALOM], ids=["bypass", "rrt"]
)  # fmt: skip
def test_same_seed_same_json_in_two_processes(tmp_path, scene):
    first, second = (plan_json(tmp_path, scene, 7, f"c{i}") for i in range(2))
    assert first["seed"] == 7
    assert json.dumps(first, sort_keys=True) == json.dumps(second, sort_keys=True)


@pytest.mark.slow
def test_the_seed_reaches_rrt_star(tmp_path):
    """Another seed samples other RRT* paths: --seed is not ignored."""
    runs = {seed: plan_json(tmp_path, SLALOM, seed, f"s{seed}") for seed in (7, 8, 9)}
    assert any(c["planner"] == "rrt_star" for d in runs.values() for c in d["candidates"])
    assert [d["seed"] for d in runs.values()] == [7, 8, 9]
    paths = {json.dumps([c["path"] for c in d["candidates"]]) for d in runs.values()}
    assert len(paths) > 1
