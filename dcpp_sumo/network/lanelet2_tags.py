"""The tags of the Lanelet2 export: a lanelet's subtype and participants, an area's subtype,
the markings of shared and outer bounds (rules in :mod:`dcpp_sumo.network.lanelet2_export`)."""

from __future__ import annotations

import re

from dcpp_sumo.network.segments import Segment

WALKING_AREA_EDGE = re.compile(r"^:.+_w\d+$")
CROSSING_EDGE = re.compile(r"^:.+_c\d+$")
PEDESTRIAN_SUBTYPES = frozenset({"walkway", "shared_walkway", "crosswalk"})
AREA_SUBTYPE = {
    "lane": "walkway",  # walking areas
    "parking_area": "parking",
    "parking_poly": "parking",
    "bus_stop": "bus_stop",  # lanelet2 has no value for a bus stop
    "off_road": "freespace",
}
CHANGE_SUBTYPE = {
    (False, False): "solid",
    (True, True): "dashed",
    (True, False): "solid_dashed",  # right lane → left lane only
    (False, True): "dashed_solid",  # left lane → right lane only
}
"""Line subtype by (lower lane may change left, upper lane may change right)."""
PARTICIPANTS = {
    "bus": "vehicle:bus",
    "coach": "vehicle:bus",
    "public_transport": "vehicle:bus",
    "taxi": "vehicle:taxi",
    "delivery": "vehicle:truck",
    "truck": "vehicle:truck",
    "trailer": "vehicle:truck",
    "transport": "vehicle:truck",
    "motorcycle": "vehicle:motorcycle",
    "moped": "vehicle:motorcycle",
    "emergency": "vehicle:emergency",
    "public_emergency": "vehicle:emergency",
    "bicycle": "bicycle",
    "pedestrian": "pedestrian",
}
"""SUMO vehicle class → lanelet2 participant, for the participant tags of restricted roads."""


def is_walking_area(segment: Segment) -> bool:
    """True for a SUMO walking area (exported as an area, not a lanelet)."""
    return (
        segment.kind == "lane"
        and segment.has("junction")
        and bool(WALKING_AREA_EDGE.match(segment.edge or ""))
    )


def lanelet_subtype(segment: Segment) -> str:
    """The lanelet2 ``subtype`` of a lane segment.

    ``road`` (driving; also restricted roads and closed lanes, whose participant tags say who
    may pass: :func:`participant_tags`), ``crosswalk`` (sidewalk on a crossing edge),
    ``shared_walkway`` (sidewalk + bike lane), ``walkway``, ``bus_lane``, ``bicycle_lane``,
    ``rail`` (not a lanelet2 value; no vehicle may pass), ``parking``, ``emergency_lane``
    (shoulder open to emergency vehicles) and ``road_shoulder`` (Autoware's value; other
    shoulders).
    """
    attrs = segment.attributes
    if "driving" in attrs:
        return "road"
    if "sidewalk" in attrs:
        if CROSSING_EDGE.match(segment.edge or ""):
            return "crosswalk"
        return "shared_walkway" if "bike_lane" in attrs else "walkway"
    for attribute, subtype in (
        ("bus_lane", "bus_lane"),
        ("bike_lane", "bicycle_lane"),
        ("rail", "rail"),
        ("parking", "parking"),
        ("restricted_road", "road"),
    ):
        if attribute in attrs:
            return subtype
    if "shoulder" in attrs:
        return "emergency_lane" if "emergency" in segment.allowed else "road_shoulder"
    return "road"  # a closed lane: participant:vehicle=no


def participant_tags(segment: Segment) -> dict[str, str]:
    """lanelet2 participant overrides of a restricted road or closed lane (else none).

    lanelet2 reads any ``participant:*`` tag as a whitelist: only the participants tagged
    ``yes`` may pass. A restricted road lists the lanelet2 participants of its SUMO classes
    (:data:`PARTICIPANTS`; never ``vehicle:car``, since the passenger car may not use it) and
    keeps every class in ``sumo:allow``; a closed lane (no attribute), or a restricted road
    whose classes lanelet2 does not know, gets ``participant:vehicle=no``: nobody passes.
    """
    attrs = segment.attributes - {"junction"}
    if attrs and "restricted_road" not in attrs:
        return {}
    known = sorted(c for c in segment.allowed if c in PARTICIPANTS)
    tags = {f"participant:{PARTICIPANTS[c]}": "yes" for c in known}
    if not tags:
        tags = {"participant:vehicle": "no"}
    if segment.allowed:
        tags["sumo:allow"] = " ".join(sorted(segment.allowed))
    return tags


def _speed_tag(speed: float) -> str:
    """SUMO speed [m/s] as a lanelet2 velocity string [km/h]."""
    return f"{round(speed * 3.6, 1):g} km/h"


def lanelet_tags(segment: Segment, subtype: str) -> dict[str, str]:
    tags = {
        "type": "lanelet",
        "subtype": subtype,
        "location": "urban",
        "one_way": "no" if subtype in PEDESTRIAN_SUBTYPES else "yes",
        "speed_limit": _speed_tag(segment.speed),
        "sumo:id": segment.id,
    }
    if segment.edge:
        tags["sumo:edge"] = segment.edge
    tags.update(participant_tags(segment))
    return tags


def area_tags(segment: Segment) -> dict[str, str]:
    tags = {
        "type": "multipolygon",
        "subtype": AREA_SUBTYPE[segment.kind],
        "location": "urban",
        "sumo:id": segment.id,
        "sumo:kind": "walking_area" if segment.kind == "lane" else segment.kind,
    }
    if segment.edge:
        tags["sumo:edge"] = segment.edge
    return tags


def shared_tags(sub_lo: str, sub_hi: str, to_left: bool, to_right: bool) -> dict[str, str]:
    """Tags of the line between a lane (``lo``) and its left neighbour (``hi``)."""
    if (sub_lo in PEDESTRIAN_SUBTYPES) != (sub_hi in PEDESTRIAN_SUBTYPES):
        return {"type": "curbstone", "subtype": "high"}
    return {"type": "line_thin", "subtype": CHANGE_SUBTYPE[(to_left, to_right)]}


def outer_tags(segment: Segment) -> dict[str, str]:
    if segment.has("junction"):
        return {"type": "virtual"}
    return {"type": "line_thin", "subtype": "solid"}
