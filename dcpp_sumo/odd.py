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
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

from shapely.geometry import Polygon

from dcpp_sumo import fileio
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


def _fail(source: str, key: str, reason: str) -> InputError:
    return InputError(located(source, key, reason))


def _check_keys(table: Mapping[str, Any], valid: set[str], source: str, where: str) -> None:
    if not isinstance(table, Mapping):
        raise _fail(source, where or "(top level)", f"expected a table, got {table!r}")
    unknown = sorted(set(table) - valid)
    if unknown:
        prefix = f"{where}." if where else ""
        raise _fail(
            source, f"{prefix}{unknown[0]}", f"unknown key (valid: {', '.join(sorted(valid))})"
        )


MAX_NUMBER = 1e15
"""Numbers in profiles, scenarios and sweeps are at most this large in magnitude (SUMO keeps
times as 64-bit milliseconds; an integer beyond a float's range must not crash the reader)."""


def _number(value: Any, source: str, key: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(source, key, f"expected a number, got {value!r}")
    if isinstance(value, int) and abs(value) > MAX_NUMBER:
        raise _fail(source, key, f"too large (at most {MAX_NUMBER:g})")
    if not math.isfinite(value):
        raise _fail(source, key, f"expected a number, got {value!r}")
    if abs(value) > MAX_NUMBER:
        raise _fail(source, key, f"too large (at most {MAX_NUMBER:g}), got {value:g}")
    if positive and value <= 0:
        raise _fail(source, key, f"must be > 0, got {value:g}")
    if not positive and value < 0:
        raise _fail(source, key, f"must be >= 0, got {value:g}")
    return float(value)


def _parameter(name: str, table: Any, source: str) -> OddParameter:
    key = f"parameters.{name}"
    if name not in PARAMETERS:
        raise _fail(source, key, f"unknown parameter (valid: {', '.join(PARAMETERS)})")
    if not isinstance(table, Mapping):
        raise _fail(source, key, "expected a table")
    _check_keys(table, _PARAM_KEYS, source, key)
    category = table.get("category", "physical_infrastructure")
    if category not in CATEGORIES:
        raise _fail(source, f"{key}.category", f"unknown category (valid: {', '.join(CATEGORIES)})")
    if "preference" not in table:
        raise _fail(source, f"{key}.preference", "missing (a preference p > 0 is required)")
    optional = {
        k: _number(table[k], source, f"{key}.{k}", positive=k == "max_speed")
        for k in ("max_speed", "lateral_clearance")
        if k in table
    }
    return OddParameter(
        name,
        category,
        _number(table["preference"], source, f"{key}.preference", positive=True),
        **optional,
    )


def _zone(i: int, table: Any, source: str) -> Zone:
    key = f"zones[{i}]"
    if not isinstance(table, Mapping):
        raise _fail(source, key, "expected a table")
    _check_keys(table, _ZONE_KEYS, source, key)
    name = str(table.get("name", f"zone{i}"))
    crs = table.get("crs", "net_xy")
    if crs not in ("lonlat", "net_xy"):
        raise _fail(source, f"{key}.crs", f"expected 'lonlat' or 'net_xy', got {crs!r}")
    try:
        points = [(float(x), float(y)) for x, y in table.get("polygon", [])]
    except (TypeError, ValueError) as exc:
        raise _fail(source, f"{key}.polygon", "expected a list of [x, y] pairs") from exc
    polygon = Polygon(points) if len(points) >= 3 else Polygon()
    if polygon.is_empty or not polygon.is_valid or polygon.area <= 0:
        raise _fail(
            source, f"{key}.polygon", "not a valid polygon (3+ points, no self-intersection)"
        )
    forbidden = bool(table.get("forbidden", False))
    pref = table.get("preference")
    if forbidden == (pref is not None):
        raise _fail(source, key, "give either forbidden = true or a preference > 0")
    return Zone(
        name,
        crs,
        polygon,
        forbidden,
        None if pref is None else _number(pref, source, f"{key}.preference", positive=True),
        _number(table["max_speed"], source, f"{key}.max_speed", positive=True)
        if "max_speed" in table
        else None,
    )


def _read_toml(path: Path) -> dict[str, Any]:
    text = fileio.read_input_text(path)  # a regular file of bounded size (untrusted input)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(located(path, None, f"not valid TOML ({exc})")) from exc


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
    data = _read_toml(path)
    source = str(path)
    _check_keys(data, _TOP_KEYS, source, "")
    base = (
        load_profile(path.parent / data["extends"], (*_seen, path))
        if "extends" in data
        else NOMINAL
    )
    return _apply(base, data, source)


def _vehicle_class(value: Any, source: str) -> str:
    if not isinstance(value, str) or value not in ALL_CLASSES:
        close = difflib.get_close_matches(str(value), sorted(ALL_CLASSES), n=3)
        hint = f"did you mean {', '.join(close)}?" if close else "see SUMO's vehicle classes"
        raise _fail(source, "nominal.vehicle_class", f"unknown SUMO class {value!r} ({hint})")
    return value


def _apply(base: OddProfile, data: Mapping[str, Any], source: str) -> OddProfile:
    nominal = data.get("nominal", {})
    routing = data.get("routing", {})
    _check_keys(nominal, _NOMINAL_KEYS, source, "nominal")
    _check_keys(routing, _ROUTING_KEYS, source, "routing")
    params = dict(base.parameters)
    for key in ("remove", "parameters", "zones"):
        if key in data and not isinstance(data[key], list if key != "parameters" else Mapping):
            kind = "a table ([parameters.<name>])" if key == "parameters" else "a list"
            raise _fail(source, key, f"expected {kind}, got {data[key]!r}")
    for name in data.get("remove", []):
        if not isinstance(name, str) or name not in params:
            raise _fail(source, "remove", f"{name!r} is not a parameter of the base profile")
        del params[name]
    for name, table in data.get("parameters", {}).items():
        params[name] = _parameter(name, table, source)
    changes: dict[str, Any] = {
        "name": str(data.get("name", Path(source).stem)),
        "source": source,
        "description": str(data.get("description", base.description)),
        "parameters": MappingProxyType(params),
    }
    if "vehicle_class" in nominal:
        changes["vehicle_class"] = _vehicle_class(nominal["vehicle_class"], source)
    if "attributes" in nominal:
        given = nominal["attributes"]
        if not isinstance(given, list) or not all(isinstance(a, str) for a in given):
            raise _fail(source, "nominal.attributes", f"expected a list of names, got {given!r}")
        attrs = frozenset(given)
        if not attrs <= set(ATTRIBUTES):
            raise _fail(
                source, "nominal.attributes", f"unknown attribute (valid: {', '.join(ATTRIBUTES)})"
            )
        changes["nominal_attributes"] = attrs
    if "preference" in nominal:
        changes["nominal_preference"] = _number(
            nominal["preference"], source, "nominal.preference", positive=True
        )
    for key in ("w1", "w2", "target_distance"):
        if key in routing:
            changes[key] = _number(routing[key], source, f"routing.{key}")
    if "distinct_share" in routing:
        share = _number(routing["distinct_share"], source, "routing.distinct_share")
        if share > 1.0:
            raise _fail(source, "routing.distinct_share", f"must be within 0..1, got {share:g}")
        changes["distinct_share"] = share
    if "k" in routing:
        k = routing["k"]
        if isinstance(k, bool) or not isinstance(k, int) or k < 1:
            raise _fail(source, "routing.k", f"must be an integer >= 1, got {k!r}")
        changes["k"] = k
    if "zones" in data:
        changes["zones"] = base.zones + tuple(
            _zone(i, z, source) for i, z in enumerate(data["zones"])
        )
    return replace(base, **changes)
