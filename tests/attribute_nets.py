"""Nets for the lane-attribute tests, and an independent reading of the attribute rules.

- :func:`build_plain_net`: a hand-made plain-XML net (one edge per permission pattern)
  built with netconvert;
- :func:`build_osm_net`: ``tests/data/permissions.osm`` imported with netconvert's built-in
  OSM types, so the permissions are the ones SUMO gives service roads, tracks and bus lanes;
- :func:`reference_attributes`: the rules of ``docs/network.md`` written again on sumolib's
  lanes (``getPermissions``, ``allows``) and the XML lane ``type``, sharing no code with
  ``dcpp_sumo.network.segments``, for the counts on the shared real networks.
"""

from __future__ import annotations

import gzip
import os
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path

import sumolib

from dcpp_sumo.network.netconvert import run_tool, sumo_binary

DATA = Path(__file__).resolve().parent / "data"

# --- the hand-made plain-XML net ------------------------------------------------------------

NODES = {"a": (0, 0), "b": (200, 0), "c": (400, 0), "d": (200, 200), "e": (400, 200)}
PLAIN_EDGES = """<edges>
  <edge id="road" from="a" to="b" numLanes="3" speed="13.89">
    <lane index="0" disallow="all"/>
    <lane index="2" allow="bus taxi bicycle"/>
  </edge>
  <edge id="verge" from="b" to="c" numLanes="3" speed="13.89">
    <lane index="0" allow="emergency authority"/>
    <lane index="2" allow="pedestrian"/>
  </edge>
  <edge id="service" from="b" to="d" numLanes="1" speed="5.56" allow="delivery bicycle pedestrian"/>
  <edge id="psv_service" from="d" to="b" numLanes="1" speed="5.56"
        allow="bus delivery bicycle pedestrian"/>
  <edge id="track" from="c" to="e" numLanes="1" speed="5.56"
        allow="motorcycle moped bicycle pedestrian"/>
  <edge id="closed" from="e" to="c" numLanes="1" speed="13.89" disallow="all"/>
  <edge id="rescue" from="d" to="e" numLanes="1" speed="13.89" allow="emergency authority"/>
  <edge id="tramway" from="e" to="d" numLanes="1" speed="13.89" allow="tram emergency"/>
  <edge id="busway" from="a" to="d" numLanes="1" speed="13.89" allow="bus coach"/>
  <edge id="trucks" from="d" to="a" numLanes="2" speed="13.89">
    <lane index="1" allow="truck delivery trailer"/>
  </edge>
</edges>
"""
PLAIN_EXPECTED = {
    "road_0": {"shoulder"},
    "road_1": {"driving"},
    "road_2": {"bus_lane"},
    "verge_0": {"shoulder"},
    "verge_1": {"driving"},
    "verge_2": {"sidewalk"},
    "service_0": {"restricted_road"},
    "psv_service_0": {"restricted_road"},
    "track_0": {"restricted_road"},
    "closed_0": set(),
    "rescue_0": {"restricted_road"},
    "tramway_0": {"rail"},
    "busway_0": {"bus_lane"},
    "trucks_0": {"driving"},
    "trucks_1": {"restricted_road"},
}
"""Attributes of every normal lane of the plain net."""


def build_plain_net(directory: Path) -> Path:
    """The hand-made net in ``directory`` (``p.net.xml``)."""
    directory.mkdir(parents=True, exist_ok=True)
    rows = "".join(f'  <node id="{n}" x="{x}" y="{y}"/>\n' for n, (x, y) in NODES.items())
    (directory / "p.nod.xml").write_text(f"<nodes>\n{rows}</nodes>\n")
    (directory / "p.edg.xml").write_text(PLAIN_EDGES)
    args = ["--node-files", "p.nod.xml", "--edge-files", "p.edg.xml", "-o", "p.net.xml",
            "--no-turnarounds", "true", "--offset.disable-normalization", "true"]  # fmt: skip
    _netconvert(args, directory)
    return directory / "p.net.xml"


# --- the OSM import -------------------------------------------------------------------------

OSM_EXPECTED = {
    # edge: attributes of its lanes by index (both directions where the way is two-way)
    "10#0": [{"sidewalk"}, {"driving"}],  # residential with sidewalks
    "11": [{"restricted_road"}],  # highway=service: bicycle delivery pedestrian
    "12": [{"restricted_road"}],  # highway=track: bicycle moped motorcycle pedestrian
    "14": [{"bus_lane"}, {"driving"}, {"driving"}],  # busway:right=lane: bicycle bus
    "15": [{"restricted_road"}],  # service + psv=yes: bicycle bus delivery pedestrian
    "16": [{"bus_lane"}],  # access=no + bus=yes: authority bus emergency
    "17": [{"bike_lane"}, {"bus_lane"}, {"driving"}, {"driving"}],  # bus:lanes, cycleway
    "19": [{"bus_lane"}],  # highway=busway: bicycle bus
    "20": [{"restricted_road"}],  # service + access=delivery
}
OSM_PERMISSIONS = {
    "11_0": "bicycle delivery pedestrian",
    "12_0": "bicycle moped motorcycle pedestrian",
    "15_0": "bicycle bus delivery pedestrian",
    "16_0": "authority bus emergency",
    "19_0": "bicycle bus",
}
"""What netconvert's built-in OSM types give (checked, so a SUMO update that changes them
shows up as such)."""


def build_osm_net(directory: Path) -> Path:
    """``tests/data/permissions.osm`` converted in ``directory`` (``osm.net.xml``)."""
    directory.mkdir(parents=True, exist_ok=True)
    args = ["--osm-files", str(DATA / "permissions.osm"), "-o", "osm.net.xml",
            "--osm.lane-access", "true", "--osm.sidewalks", "true",
            "--osm.bike-access", "true"]  # fmt: skip
    _netconvert(args, directory)
    return directory / "osm.net.xml"


def _netconvert(args: list[str], directory: Path) -> None:
    """netconvert without ``SUMO_HOME``: its built-in OSM types, whatever the machine has."""
    env = {k: v for k, v in os.environ.items() if k != "SUMO_HOME"}
    run_tool([str(sumo_binary("netconvert")), *args], "netconvert", directory, env)


# --- the independent reading of the rules ---------------------------------------------------

EGO = "passenger"
SERVICES = frozenset({"emergency", "authority", "army", "vip"})
BUSES = frozenset({"bus", "coach"})
ROAD_MOTOR = frozenset(
    {"passenger", "private", "taxi", "bus", "coach", "delivery", "truck", "trailer",
     "motorcycle", "moped", "evehicle", "hov", "custom1", "custom2"}
)  # fmt: skip
"""Ordinary road motor vehicles (SUMO's classes that are not rail, non-motor or services)."""
TRACKS = frozenset(
    {"tram", "rail_urban", "rail", "rail_electric", "rail_fast", "rail_slow", "cityrail",
     "lightrail", "subway"}
)  # fmt: skip
LANE_TYPES = {
    "sidewalk": "sidewalk", "walking": "sidewalk", "parking": "parking", "biking": "bike_lane",
    "rail": "rail", "tram": "rail",
    **dict.fromkeys(("shoulder", "border", "stop", "curb", "restricted", "median"), "shoulder"),
}  # fmt: skip


def reference_attributes(lane, lane_type: str | None, beside_ego_lane: bool) -> set[str]:
    """The documented attribute rules for one sumolib lane."""
    allowed = set(lane.getPermissions())
    others = allowed & ROAD_MOTOR - {EGO}
    out = set() if lane.getEdge().getFunction() in ("", "normal") else {"junction"}
    typed = LANE_TYPES.get((lane_type or "").lower())
    if typed:
        out.add(typed)
    if lane.allows(EGO):
        return out | ({"driving"} if typed is None else set())
    kinds = {
        "rail": bool(allowed & TRACKS),
        "sidewalk": lane.allows("pedestrian"),
        "bike_lane": lane.allows("bicycle"),
    }
    out |= {k for k, v in kinds.items() if v and not others}
    if others & BUSES and others <= BUSES | {"taxi"}:
        return out | {"bus_lane"}
    if typed is not None:
        return out
    only_services = not (out - {"junction"}) and bool(allowed & SERVICES)
    if others or (only_services and not beside_ego_lane):
        return out | {"restricted_road"}
    if not (out - {"junction"}) and beside_ego_lane:
        out.add("shoulder")
    return out


def xml_lane_types(path: Path) -> dict[str, str | None]:
    """Lane id → its ``type`` (or the edge ``type`` split by ``|``, as OpenDRIVE imports have)."""
    raw = path.read_bytes()
    if raw[:2] == b"\x1f\x8b":
        raw = gzip.decompress(raw)
    out = {}
    for edge in ET.fromstring(raw).iter("edge"):
        edge_type = edge.get("type") or ""
        per_lane = edge_type.split("|") if edge_type and "." not in edge_type else []
        for lane in edge.iter("lane"):
            index = int(lane.get("index", "0"))
            lane_type = lane.get("type")
            if lane_type is None and index < len(per_lane):
                lane_type = per_lane[index] or None
            out[lane.get("id")] = lane_type
    return out


def reference_net(path: Path) -> dict[str, set[str]]:
    """Lane id → reference attributes, for every lane of the net (internal ones included)."""
    net = sumolib.net.readNet(str(path), withInternal=True, withPedestrianConnections=True)
    types = xml_lane_types(path)
    out = {}
    for edge in net.getEdges(withInternal=True):
        lanes = sorted(edge.getLanes(), key=lambda lane: lane.getIndex())
        for i, lane in enumerate(lanes):
            near = lanes[max(i - 1, 0) : i] + lanes[i + 1 : i + 2]
            beside = edge.getFunction() != "walkingarea" and any(n.allows(EGO) for n in near)
            out[lane.getID()] = reference_attributes(lane, types.get(lane.getID()), beside)
    return out


def count(attributes) -> Counter:
    """Lanes per attribute, and ``none`` for lanes with no attribute but ``junction``."""
    counts: Counter = Counter()
    for attrs in attributes:
        counts.update(attrs)
        if not set(attrs) - {"junction"}:
            counts["none"] += 1
    return counts
