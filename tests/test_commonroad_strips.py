"""Off-road strips exported to CommonRoad describe the area the planner allows: on a real
network (``../shared/networks``) the exported lanelet of a strip is its segment polygon, and the
drivability checker's road boundary has no rectangle where a strip meets its lane."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

warnings.filterwarnings("ignore", "Call to deprecated create function", DeprecationWarning)
pytest.importorskip("commonroad", reason="the commonroad extra is not installed")
pytest.importorskip("commonroad_dc", reason="the commonroad extra is not installed")

import commonroad_dc.pycrcc as pycrcc  # noqa: E402
from commonroad.scenario.scenario import Scenario  # noqa: E402
from commonroad_dc.boundary.boundary import create_road_boundary_obstacle  # noqa: E402

from dcpp_sumo.commonroad import check, lanelets  # noqa: E402
from dcpp_sumo.network.segments import load_segment_map  # noqa: E402
from tests.conftest import shared_network  # noqa: E402

STRIP = "off_road:647842954#2:right"
"""A strip the planner's cut (lanes, junctions) shapes: 153 m² beside lane 647842954#2_0."""


@pytest.fixture(scope="module")
def hamburg():
    return load_segment_map(shared_network("TAVF-Hamburg/network.net.xml.gz"))


def exported(segment_map, ids):
    net = lanelets.to_lanelet_network(segment_map, ids)
    return net, {net.segment_ids[ll.lanelet_id]: ll for ll in net.network.lanelets}


def test_the_strip_lanelet_is_the_planner_polygon(hamburg):
    strip = hamburg[STRIP]
    _, by_segment = exported(hamburg, [STRIP, strip.host_lane])
    outline = by_segment[STRIP].polygon.shapely_object
    assert strip.polygon.area > 100
    assert outline.symmetric_difference(strip.polygon).area < 1e-6


def test_every_single_part_strip_exports_as_its_polygon(hamburg):
    """Exactly, but where the lane's first point was snapped to its predecessor's end: the
    strip's corner follows, tilting at most one piece (≤ POINT_STEP) by < SNAP at either end."""
    strips = [s for s in hamburg if s.kind == "off_road" and s.polygon.geom_type == "Polygon"]
    _, by_segment = exported(hamburg, [s.id for s in strips] + [s.host_lane for s in strips])
    off = np.array(
        [by_segment[s.id].polygon.shapely_object.symmetric_difference(s.polygon).area
         for s in strips]
    )  # fmt: skip
    assert len(strips) > 500
    assert (off < 1e-6).mean() > 0.9
    assert off.max() < lanelets.SNAP * lanelets.POINT_STEP


def test_the_checker_sees_no_boundary_between_a_strip_and_its_lane(hamburg):
    """Small squares on the line the lane and the strip share, away from the ends: none touches
    the road boundary (a slit between the two lanelets would put rectangles there)."""
    strip = hamburg[STRIP]
    net, _ = exported(hamburg, [STRIP, strip.host_lane])
    scenario = Scenario(0.1)
    scenario.add_objects(net.network)
    _, boundary = create_road_boundary_obstacle(scenario, method=check.ROAD_BOUNDARY)
    shared = hamburg[strip.host_lane].right
    touching = []
    for t in np.linspace(0.1, 0.9, 41):
        p = shared.interpolate(t, normalized=True)
        if boundary.collide(pycrcc.RectOBB(0.2, 0.2, 0.0, p.x, p.y)):
            touching.append(round(float(t), 2))
    assert touching == []
