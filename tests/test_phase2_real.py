"""Phase II on real streets (integration, slow): parked-car scenes on one-lane streets of three
real networks, both standing gaps, through FindPathCandidates; every candidate judged by
``tests/real_streets.py`` (shapely and sumolib only, not the planner's own checks). The same
scenes and check as ``benchmarks/bench_phase2_real.py``, on fewer streets."""

from __future__ import annotations

import pytest

from dcpp_sumo.dcpp import candidates, odd
from dcpp_sumo.errors import NoCandidates
from dcpp_sumo.network.segments import load_segment_map
from tests import real_streets
from tests.conftest import ROOT, SHARED_NETWORKS

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        not SHARED_NETWORKS.is_dir(),
        reason=f"real networks not available: {SHARED_NETWORKS} is absent on this checkout",
    ),
]
NETWORKS = ("TAVF-Hamburg", "Doerpfeldstr", "bologna-pasubio")
"""Three cities; Doerpfeldstr's street has a sidewalk beside the lane."""
SEED = 1


@pytest.fixture(scope="module")
def outcomes():
    """(scene, candidates JSON or None, valid candidates, problems) for one street of each
    network × both gaps: 6 scenes."""
    profile = odd.load_profile(ROOT / "odd_profiles" / "urban.toml")
    out = []
    for name in NETWORKS:
        if not (SHARED_NETWORKS / real_streets.NETS[name]).exists():
            pytest.skip(f"real network {real_streets.NETS[name]} not found in {SHARED_NETWORKS}")
        scenes = real_streets.all_scenes(SHARED_NETWORKS, 1, [name])
        segment_map = load_segment_map(scenes[0].net)
        for scene in scenes:
            try:
                doc = candidates.to_json(real_streets.plan(scene, segment_map, profile, SEED))
            except NoCandidates as exc:
                out.append((scene, None, [], [f"zero candidates: {exc}"]))
                continue
            out.append((scene, doc, *real_streets.check(scene, doc)))
    return out


def test_the_scenes_cover_both_gaps_and_three_networks(outcomes):
    assert {s.network for s, *_ in outcomes} == set(NETWORKS)
    assert sorted({s.gap for s, *_ in outcomes}) == list(real_streets.GAPS)
    assert len(outcomes) == 2 * len(NETWORKS)


def test_every_scene_gets_an_independently_valid_candidate(outcomes):
    failing = [f"{s.label}: {'; '.join(p)}" for s, _, valid, p in outcomes if not valid]
    assert not failing, "\n".join(failing)


def test_a_side_area_is_offered_beside_the_oncoming_lane(outcomes):
    """Where a sidewalk or parking lane runs beside the street, at least one scene offers a
    valid candidate through it as well as one through the oncoming lane."""
    beside = [o for o in outcomes if {"sidewalk", "parking"} & set(o[0].beside)]
    assert beside, "no scene with a sidewalk or parking lane beside the street"
    offered = []
    for scene, doc, valid, _ in beside:
        side = any({"sidewalk", "parking"} & real_streets.parameters(c) for c in valid)
        oncoming = doc is not None and any(
            "opposite_lane" in real_streets.parameters(c) for c in doc["candidates"]
        )
        if side and oncoming:
            offered.append(scene.label)
    where = ", ".join(s.label for s, *_ in beside)
    assert offered, f"no valid sidewalk or parking candidate beside the oncoming one in: {where}"
