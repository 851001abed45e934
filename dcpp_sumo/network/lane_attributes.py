"""The attributes of a SUMO lane (of :data:`~dcpp_sumo.network.segment_map.ATTRIBUTES`).

Attributes of a lane (several may hold; "the ego" is :data:`EGO_CLASS`, the passenger car;
"ordinary motor traffic" is every motor-vehicle class but the privileged services
:data:`SERVICE_CLASSES` — emergency, authority, army, vip):

- ``junction``: the lane is on an internal, crossing or walking-area edge.
- OpenDRIVE-style lane ``type`` (lane attribute, or the edge ``type`` split by ``|``):
  sidewalk/walking → ``sidewalk``, parking → ``parking``, biking → ``bike_lane``,
  shoulder/border/stop/curb/restricted/median → ``shoulder``, rail/tram → ``rail``.
- permissions: rail classes and no ordinary motor traffic (a track of its own) → ``rail``;
  pedestrians and no ordinary motor traffic → ``sidewalk``; bicycles and no ordinary motor
  traffic → ``bike_lane``; the ego may use it and it is not typed as another kind →
  ``driving``.
- ``bus_lane``: reserved for public transport: the ego may not use it, bus or coach may, and
  no ordinary motor traffic besides bus, coach and taxi (services, bicycles, trams may).
- ``restricted_road`` (untyped lanes only): the ego may not use it but other motor traffic
  may and it is not a bus lane — OSM service roads and driveways (``delivery``), tracks
  (``motorcycle moped``), private or truck-only access; and lanes only the services may use
  that lie beside no lane of the ego (an emergency access road).
- ``shoulder`` from permissions (untyped lanes only): nobody but the services may use it and
  it lies beside (index ± 1 on its edge) a lane the ego may use — ``disallow="all"`` and
  emergency lanes along a road.
- anything else (``disallow="all"`` away from every road, exotic classes) has no attribute
  but ``junction``: it is outside every ODD.
"""

from __future__ import annotations

import itertools

from dcpp_sumo.network.sumo_reader import LaneRecord, NetRecord

EGO_CLASS = "passenger"
"""The ego's vehicle class, the passenger car."""

RAIL_CLASSES = frozenset(
    {
        "tram",
        "rail_urban",
        "rail",
        "rail_electric",
        "rail_fast",
        "rail_slow",
        "cityrail",
        "lightrail",
        "subway",
    }
)
SERVICE_CLASSES = frozenset(
    {
        "emergency",
        "authority",
        "army",
        "vip",
        "public_emergency",  # SUMO's deprecated aliases
        "public_authority",
        "public_army",
    }
)
"""Privileged motor vehicles that may use lanes closed to everybody else (not "ordinary")."""
BUS_CLASSES = frozenset({"bus", "coach", "public_transport"})
PUBLIC_TRANSPORT_CLASSES = BUS_CLASSES | {"taxi"}
"""The ordinary motor traffic a bus lane may allow (a bus class among it)."""
MOTOR_CLASSES = frozenset(
    {
        "passenger",
        "private",
        "taxi",
        "bus",
        "coach",
        "delivery",
        "truck",
        "trailer",
        "motorcycle",
        "moped",
        "evehicle",
        "hov",
        "custom1",
        "custom2",
        "transport",  # deprecated alias of truck
        "public_transport",  # deprecated alias of bus
    }
    | SERVICE_CLASSES
)
TYPE_ATTRIBUTE = {
    "sidewalk": "sidewalk",
    "walking": "sidewalk",
    "parking": "parking",
    "biking": "bike_lane",
    "shoulder": "shoulder",
    "border": "shoulder",
    "stop": "shoulder",
    "curb": "shoulder",
    "restricted": "shoulder",
    "median": "shoulder",
    "rail": "rail",
    "tram": "rail",
}


def lane_attributes(lane: LaneRecord, beside_driving: bool = False) -> frozenset[str]:
    """The attributes of a SUMO lane (rules in the module docstring).

    ``beside_driving``: a lane next to it on its edge (index ± 1) allows :data:`EGO_CLASS`.
    """
    attrs: set[str] = set()
    if lane.function != "normal":
        attrs.add("junction")
    typed = TYPE_ATTRIBUTE.get((lane.lane_type or "").lower())
    if typed:
        attrs.add(typed)
    allowed = lane.allowed
    ordinary = allowed & MOTOR_CLASSES - SERVICE_CLASSES
    if allowed & RAIL_CLASSES and not ordinary:
        attrs.add("rail")
    if "pedestrian" in allowed and not ordinary:
        attrs.add("sidewalk")
    if "bicycle" in allowed and not ordinary:
        attrs.add("bike_lane")
    if EGO_CLASS in allowed:
        if typed is None:
            attrs.add("driving")
        return frozenset(attrs)
    if ordinary & BUS_CLASSES and ordinary <= PUBLIC_TRANSPORT_CLASSES:
        attrs.add("bus_lane")
    elif typed is None:
        unused = not attrs - {"junction"}  # no pedestrian, bicycle or rail use either
        if ordinary or (unused and allowed & SERVICE_CLASSES and not beside_driving):
            attrs.add("restricted_road")
        elif unused and beside_driving:
            attrs.add("shoulder")
    return frozenset(attrs)


def beside_driving(net: NetRecord) -> frozenset[str]:
    """Lanes with a neighbour on their edge (index ± 1) that :data:`EGO_CLASS` may use."""
    out = set()
    for edge in net.edges.values():
        for lo, hi in itertools.pairwise(edge.lanes):
            if EGO_CLASS in net.lanes[hi].allowed:
                out.add(lo)
            if EGO_CLASS in net.lanes[lo].allowed:
                out.add(hi)
    return frozenset(out)
