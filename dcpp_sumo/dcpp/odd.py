"""ODD profiles: the nominal ODD O_n and the extended ODD O+ (TOML, validated once).

A profile file (documented in ``docs/odd_profiles.md``)::

    name = "paper"
    extends = "nominal.toml"            # optional: layer on another profile
    remove = ["sidewalk"]               # optional: drop parameters of the base
    [nominal]
    vehicle_class = "passenger"
    attributes = ["driving", "junction"]
    preference = 10.0                   # p of a nominal segment
    [routing]
    w1 = 1.0                            # weight of distance [1/m]
    w2 = 100.0                          # weight of 1/preference
    k = 3
    target_distance = 30.0              # [m] past the obstacle
    distinct_share = 0.8                # routes with the same O+ parameters sharing more
                                        # than this share of segments are one option
    [parameters.bus_lane]
    category = "physical_infrastructure"
    preference = 5.0
    max_speed = 8.3                     # [m/s] while on it
    lateral_clearance = 0.5             # [m], optional
    [[zones]]
    name = "school"
    crs = "lonlat"                      # or "net_xy"
    polygon = [[11.0, 48.1], [11.1, 48.1], [11.1, 48.2]]
    forbidden = true                    # or preference = 0.5

Segment attributes map one to one onto the area parameters (:data:`AREA_PARAMETERS`);
``solid_line`` and ``opposite_lane`` are transitions between lanes, not areas.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from shapely.geometry import Polygon

from dcpp_sumo import validate
from dcpp_sumo.errors import InputError, located
from dcpp_sumo.network.segments import ATTRIBUTES, SegmentMap
from dcpp_sumo.network.sumo_reader import ALL_CLASSES

AREA_PARAMETERS = (
    "bus_lane",
    "bus_stop",
    "parking",
    "sidewalk",
    "bike_lane",
    "shoulder",
    "restricted_road",
    "off_road",
)
TRANSITION_PARAMETERS = ("solid_line", "opposite_lane")
PARAMETERS = AREA_PARAMETERS + TRANSITION_PARAMETERS
CATEGORIES = ("physical_infrastructure", "operational_constraints", "zones")
NOMINAL_CLASS, EXTENDED_CLASS, OUTSIDE_CLASS = "nominal", "extended", "outside"

_TOP_KEYS = {
    "name",
    "description",
    "extends",
    "remove",
    "nominal",
    "routing",
    "parameters",
    "zones",
}
_NOMINAL_KEYS = {"vehicle_class", "attributes", "preference"}
_ROUTING_KEYS = {"w1", "w2", "k", "target_distance", "distinct_share"}
_PARAM_KEYS = {"category", "preference", "max_speed", "lateral_clearance"}
_ZONE_KEYS = {"name", "crs", "polygon", "forbidden", "preference", "max_speed"}


@dataclass(frozen=True)
class OddParameter:
    """One O+ parameter: preference p > 0 (higher = preferred), speed cap [m/s]."""

    name: str
    category: str
    preference: float
    max_speed: float | None = None
    lateral_clearance: float | None = None  # [m]


@dataclass(frozen=True, eq=False)
class Zone:
    """A geo-fenced or traffic-management zone; polygon in ``crs`` (lonlat or net_xy)."""

    name: str
    crs: str
    polygon: Polygon
    forbidden: bool
    preference: float | None = None
    max_speed: float | None = None


@dataclass(frozen=True, eq=False)
class OddProfile:
    """An immutable, validated ODD profile."""

    name: str
    source: str = ""
    description: str = ""
    vehicle_class: str = "passenger"
    nominal_attributes: frozenset[str] = frozenset({"driving", "junction"})
    nominal_preference: float = 10.0
    w1: float = 1.0
    w2: float = 100.0
    k: int = 3
    target_distance: float = 30.0
    distinct_share: float = 0.8
    parameters: Mapping[str, OddParameter] = field(default_factory=lambda: MappingProxyType({}))
    zones: tuple[Zone, ...] = ()

    def allows(self, parameter: str) -> bool:
        """True when O+ contains ``parameter``."""
        return parameter in self.parameters

    def preference(self, parameter: str) -> float:
        """p_k of ``parameter`` (KeyError when O+ does not contain it)."""
        return self.parameters[parameter].preference

    def speed_cap(self, modification: str) -> float | None:
        """``max_speed`` [m/s] of an O+ parameter or of a zone (``zone:<name>``); None: none."""
        if modification.startswith("zone:"):
            zone = next((z for z in self.zones if z.name == modification[5:]), None)
            return zone.max_speed if zone is not None else None
        param = self.parameters.get(modification)
        return param.max_speed if param is not None else None

    def category(self, modification: str) -> str | None:
        """The ODD category an O+ parameter modifies (a zone: ``zones``); None: unknown."""
        if modification.startswith("zone:"):
            return "zones"
        param = self.parameters.get(modification)
        return param.category if param is not None else None


NOMINAL = OddProfile(name="nominal")
"""The nominal ODD alone: no O+ parameters."""


def classify(segment_map: SegmentMap, profile: OddProfile) -> dict[str, str]:
    """Segment id → ``nominal`` | ``extended`` | ``outside`` under ``profile``.

    Nominal: the vehicle class may use it and it carries a nominal attribute and no area
    parameter. Extended: not nominal, and every attribute but ``driving``/``junction`` is an
    O+ parameter of the profile.
    """
    usable = {p for p in profile.parameters if p in AREA_PARAMETERS}
    out = {}
    for seg in segment_map:
        special = seg.attributes - {"driving", "junction"}
        if (
            profile.vehicle_class in seg.allowed
            and seg.attributes & profile.nominal_attributes
            and not special & set(AREA_PARAMETERS)
        ):
            out[seg.id] = NOMINAL_CLASS
        elif special and special <= usable:
            out[seg.id] = EXTENDED_CLASS
        else:
            out[seg.id] = OUTSIDE_CLASS
    return out


def _parameter(name: str, table: Any, source: str) -> OddParameter:
    key = f"parameters.{name}"
    if name not in PARAMETERS:
        raise validate.fail(source, key, f"unknown parameter (valid: {', '.join(PARAMETERS)})")
    validate.check_keys(table, _PARAM_KEYS, source, key)
    category = validate.choice(table.get("category", "physical_infrastructure"), CATEGORIES,
                               source, f"{key}.category", "category")  # fmt: skip
    pref = validate.required(table, "preference", source, key, "a preference p > 0 is required")
    optional = {
        k: validate.number(table[k], source, f"{key}.{k}", positive=k == "max_speed")
        for k in ("max_speed", "lateral_clearance")
        if k in table
    }
    return OddParameter(
        name,
        category,
        validate.number(pref, source, f"{key}.preference", positive=True),
        **optional,
    )


def _zone(i: int, table: Any, source: str) -> Zone:
    key = f"zones[{i}]"
    validate.check_keys(table, _ZONE_KEYS, source, key)
    name = validate.string(table.get("name", f"zone{i}"), source, f"{key}.name")
    crs = validate.choice(table.get("crs", "net_xy"), ("lonlat", "net_xy"), source, f"{key}.crs",
                          "coordinate system")  # fmt: skip
    points = []
    for j, point in enumerate(validate.array(table.get("polygon", []), source, f"{key}.polygon")):
        where = f"{key}.polygon[{j}]"
        if not isinstance(point, list | tuple) or len(point) != 2:
            raise validate.fail(source, where, f"expected an [x, y] pair, got {point!r}")
        points.append(tuple(validate.number(c, source, where, signed=True) for c in point))
    polygon = Polygon(points) if len(points) >= 3 else Polygon()
    if polygon.is_empty or not polygon.is_valid or polygon.area <= 0:
        reason = "not a valid polygon (3+ points, no self-intersection)"
        raise validate.fail(source, f"{key}.polygon", reason)
    forbidden = validate.boolean(table.get("forbidden", False), source, f"{key}.forbidden")
    pref = table.get("preference")
    if forbidden == (pref is not None):
        raise validate.fail(source, key, "give either forbidden = true or a preference > 0")
    return Zone(
        name,
        crs,
        polygon,
        forbidden,
        None if pref is None else validate.number(pref, source, f"{key}.preference", positive=True),
        validate.number(table["max_speed"], source, f"{key}.max_speed", positive=True)
        if "max_speed" in table
        else None,
    )


def load_profile(path: str | Path, _seen: tuple[Path, ...] = ()) -> OddProfile:
    """Load and validate an ODD profile, following ``extends`` (relative to the file).

    Raises
    ------
    InputError
        Unknown keys or parameters (the message lists the valid ones), p <= 0, negative
        weights, k < 1, invalid zones, a missing base or an ``extends`` cycle.
    """
    path = Path(path).resolve()
    if path in _seen:
        raise InputError(located(path, "extends", "cycle of profiles extending each other"))
    data = validate.read_toml(path)
    source = str(path)
    validate.check_keys(data, _TOP_KEYS, source, "")
    base = (
        load_profile(
            path.parent / validate.string(data["extends"], source, "extends"), (*_seen, path)
        )
        if "extends" in data
        else NOMINAL
    )
    return _apply(base, data, source)


def _vehicle_class(value: Any, source: str) -> str:
    if not isinstance(value, str) or value not in ALL_CLASSES:
        close = difflib.get_close_matches(str(value), sorted(ALL_CLASSES), n=3)
        hint = f"did you mean {', '.join(close)}?" if close else "see SUMO's vehicle classes"
        reason = f"unknown SUMO class {value!r} ({hint})"
        raise validate.fail(source, "nominal.vehicle_class", reason)
    return value


def _apply(base: OddProfile, data: Mapping[str, Any], source: str) -> OddProfile:
    nominal = data.get("nominal", {})
    routing = data.get("routing", {})
    validate.check_keys(nominal, _NOMINAL_KEYS, source, "nominal")
    validate.check_keys(routing, _ROUTING_KEYS, source, "routing")
    params = dict(base.parameters)
    for key in ("remove", "parameters", "zones"):
        if key in data and not isinstance(data[key], list if key != "parameters" else Mapping):
            kind = "a table ([parameters.<name>])" if key == "parameters" else "a list"
            raise validate.fail(source, key, f"expected {kind}, got {data[key]!r}")
    for name in data.get("remove", []):
        if not isinstance(name, str) or name not in params:
            reason = f"{name!r} is not a parameter of the base profile"
            raise validate.fail(source, "remove", reason)
        del params[name]
    for name, table in data.get("parameters", {}).items():
        params[name] = _parameter(name, table, source)
    changes: dict[str, Any] = {
        "name": validate.string(data.get("name", Path(source).stem), source, "name"),
        "source": source,
        "description": validate.string(
            data.get("description", base.description), source, "description", empty=True
        ),
        "parameters": MappingProxyType(params),
    }
    if "vehicle_class" in nominal:
        changes["vehicle_class"] = _vehicle_class(nominal["vehicle_class"], source)
    if "attributes" in nominal:
        given = nominal["attributes"]
        if not isinstance(given, list) or not all(isinstance(a, str) for a in given):
            reason = f"expected a list of names, got {given!r}"
            raise validate.fail(source, "nominal.attributes", reason)
        attrs = frozenset(given)
        if not attrs <= set(ATTRIBUTES):
            reason = f"unknown attribute (valid: {', '.join(ATTRIBUTES)})"
            raise validate.fail(source, "nominal.attributes", reason)
        changes["nominal_attributes"] = attrs
    if "preference" in nominal:
        changes["nominal_preference"] = validate.number(
            nominal["preference"], source, "nominal.preference", positive=True
        )
    for key in ("w1", "w2", "target_distance"):
        if key in routing:
            changes[key] = validate.number(routing[key], source, f"routing.{key}")
    if "distinct_share" in routing:
        changes["distinct_share"] = validate.number(
            routing["distinct_share"], source, "routing.distinct_share", at_most=1.0
        )
    if "k" in routing:
        changes["k"] = validate.integer(routing["k"], source, "routing.k", minimum=1, maximum=100)
    if "zones" in data:
        changes["zones"] = base.zones + tuple(
            _zone(i, z, source) for i, z in enumerate(data["zones"])
        )
    return replace(base, **changes)
