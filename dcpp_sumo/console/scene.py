"""What the page draws: the static map (:func:`scene_message`, sent once per connection), the
road users a few times a second (:class:`Frames`) and a request's candidates
(:func:`offer_json`).

Coordinates are net XY; the map and the frames carry them in decimetres as integers (the
page divides by 10), candidate paths in metres with two decimals. Colours follow the
candidates picture (``report.plotting``): nominal ODD green, extended ODD (O+) in one tone per
parameter, beyond the ODD red.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from shapely.geometry import MultiPolygon, Polygon

from dcpp_sumo.console import protocol
from dcpp_sumo.dcpp import odd
from dcpp_sumo.network.segments import SegmentMap
from dcpp_sumo.report.plotting import COLOURS, EXTENDED, LABELS, NOMINAL, OUTSIDE

PARAMETER_COLOURS = {
    "opposite_lane": "#ffd21f",
    "sidewalk": "#ffd21f",
    "bus_lane": "#f5a623",
    "bus_stop": "#f0c05a",
    "parking": "#e8b84a",
    "bike_lane": "#ffe680",
    "shoulder": "#d9c38c",
    "restricted_road": "#f2994a",
    "off_road": "#e6d5a8",
}
"""O+ parameter → its tone of the extended ODD's yellow (the picture's is ``sidewalk``'s)."""
KINDS = ("car", "ego", "automated", "obstacle", "bus", "truck", "bicycle", "motorcycle")
"""Road-user kinds of the frames (``new``: an index into this)."""
HEAVY = {"bus": "bus", "coach": "bus", "tram": "bus", "truck": "truck", "trailer": "truck",
         "delivery": "truck", "bicycle": "bicycle", "motorcycle": "motorcycle",
         "moped": "motorcycle"}  # fmt: skip
SIMPLIFY_M = 0.05
"""Lane outlines are simplified to this tolerance [m] before they are sent."""


def _dm(value: float) -> int:
    return round(value * 10.0)


def _rings(polygon: Polygon | MultiPolygon) -> list[list[int]]:
    parts = polygon.geoms if isinstance(polygon, MultiPolygon) else [polygon]
    out = []
    for part in parts:
        if part.is_empty:
            continue
        coords = part.simplify(SIMPLIFY_M).exterior.coords[:-1]
        out.append([v for x, y, *_ in coords for v in (_dm(x), _dm(y))])
    return out


def _layer(seg, cls: str, parameters: frozenset[str]) -> str:
    """The colour key of a segment: ``nominal``, ``outside``, or its O+ parameter."""
    if cls != EXTENDED:
        return cls
    special = sorted((seg.attributes - {"driving", "junction"}) & parameters)
    return special[0] if special else EXTENDED


def legend(profile: odd.OddProfile) -> list[dict[str, str]]:
    """The map's colour keys, bottom to top: ``key``, ``colour``, ``label``."""
    rows = [{"key": OUTSIDE, "colour": COLOURS[OUTSIDE], "label": LABELS[OUTSIDE]}]
    for p in profile.parameters:
        if p in PARAMETER_COLOURS:
            rows.append({"key": p, "colour": PARAMETER_COLOURS[p],
                         "label": f"O+ {p.replace('_', ' ')}"})  # fmt: skip
    rows.append({"key": EXTENDED, "colour": COLOURS[EXTENDED], "label": "O+ (other)"})
    rows.append({"key": NOMINAL, "colour": COLOURS[NOMINAL], "label": LABELS[NOMINAL]})
    return rows


def scene_message(segment_map: SegmentMap, profile: odd.OddProfile) -> str:
    """The ``scene`` message: every segment's outline by colour key (``layers``: key → flat
    rings in dm), the solid lines, the map's bounds [m] and the legend."""
    classes = odd.classify(segment_map, profile)
    parameters = frozenset(profile.parameters)
    layers: dict[str, list[list[int]]] = {}
    for seg in segment_map:
        key = _layer(seg, classes.get(seg.id, OUTSIDE), parameters)
        layers.setdefault(key, []).extend(_rings(seg.polygon))
    solid = [
        [v for x, y, *_ in segment_map[a].left.coords for v in (_dm(x), _dm(y))]
        for a, nb in segment_map.left.items()
        if not nb.can_change
    ]
    x0, y0, x1, y1 = _bounds(segment_map)
    keys = legend(profile)
    order = [row["key"] for row in keys]
    return protocol.encode(
        "scene", bounds=[round(v, 1) for v in (x0, y0, x1, y1)], legend=keys,
        layers=[[k, layers[k]] for k in order if k in layers], solid=solid,
    )  # fmt: skip


def _bounds(segment_map: SegmentMap) -> tuple[float, float, float, float]:
    boxes = [seg.polygon.bounds for seg in segment_map if not seg.polygon.is_empty]
    return (min(b[0] for b in boxes), min(b[1] for b in boxes),
            max(b[2] for b in boxes), max(b[3] for b in boxes))  # fmt: skip


class Frames:
    """The road users' positions as ``frame`` messages. Each vehicle gets a number the first
    time it is seen (:meth:`build` returns ``[number, id, length_dm, width_dm, kind]`` of the
    new ones: the ``vehicles`` message); ``v`` is ``number, x, y, angle`` per vehicle
    (x, y [dm] of the front bumper, angle [deg, SUMO's: clockwise from north]), ``p`` ``x, y``
    per person [dm]."""

    def __init__(self, session: Any, roles: Mapping[str, str], automated: Any = ()) -> None:
        self.session = session
        self.roles = roles  # vehicle id → kind (the ego, the obstacles)
        self.automated = automated  # a container of the fleet's automated vehicle ids
        self.numbers: dict[str, int] = {}
        self.last_bytes = 0

    def _kind(self, vid: str, vclass: str) -> int:
        if vid in self.roles:
            return KINDS.index(self.roles[vid])
        if vid in self.automated:
            return KINDS.index("automated")
        return KINDS.index(HEAVY.get(vclass, "car"))

    def build(self, now: float) -> tuple[str, list[list]]:
        """The frame of the last step and the vehicles first seen in it."""
        cars, people = self.session.snapshot()
        flat: list[int] = []
        new: list[list] = []
        for vid, x, y, angle in cars:
            number = self.numbers.get(vid)
            if number is None:
                number = self.numbers[vid] = len(self.numbers)
                length, width, vclass = self.session.shape_of(vid)
                new.append([number, vid, _dm(length), _dm(width), self._kind(vid, vclass)])
            flat += (number, _dm(x), _dm(y), round(angle))
        persons = [v for _, x, y, _ in people for v in (_dm(x), _dm(y))]
        text = protocol.encode("frame", t=round(now, 2), v=flat, p=persons)
        self.last_bytes = len(text)
        return text, new


def offer_json(offer: Any, candidate_json: Mapping[str, Any]) -> dict[str, Any]:
    """A request on a seat's screen: its number, vehicle, when the seat got it, and each
    candidate as the candidates JSON has it (rank, cost, length, clearance, modifications with
    their label) with its path as flat ``x, y`` [m] and the reversing stretches' pose
    indices."""
    from dcpp_sumo.terminal import modification_label

    cands = []
    for c in candidate_json["candidates"]:
        path = c["path"]
        cands.append({
            "rank": c["rank"], "recommended": c["recommended"], "cost": round(c["cost"], 2),
            "length_m": round(c["length_m"], 2), "min_clearance_m": c["min_clearance_m"],
            "modifications": [{**m, "label": modification_label(m)}
                              for m in c["odd_modifications"]],
            "path": [round(v, 2) for x, y, *_ in path for v in (x, y)],
            "reverse": [i for i, p in enumerate(path) if p[3] < 0],
        })  # fmt: skip
    return {
        "request": offer.request, "vehicle": offer.vehicle, "assigned_s": offer.assigned_s,
        "recommended_rank": offer.recommended_rank, "candidates": cands,
        "obstacles": [[round(v, 2) for xy in o["polygon"] for v in xy]
                      for o in candidate_json["obstacles"]],
        "vehicle_size": [candidate_json["vehicle"]["length"], candidate_json["vehicle"]["width"]],
    }  # fmt: skip
