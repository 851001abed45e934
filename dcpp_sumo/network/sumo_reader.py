"""Reading SUMO ``.net.xml[.gz]`` and additional files into plain records.

The only module that parses network XML. It resolves lane permissions with sumolib's
vehicle-class table and reads what sumolib does not (``changeLeft``/``changeRight``,
``<neigh>``, lane ``type``). Everything it returns is a frozen record; building segments
from them is pure (``segments.build_segment_map``).
"""

from __future__ import annotations

import functools
import gzip
import io
import logging
import math
import sys
import xml.etree.ElementTree as ET
import zlib
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
from sumolib.net.lane import SUMO_VEHICLE_CLASSES, get_allowed

from dcpp_sumo import cache as cache_mod
from dcpp_sumo import fileio
from dcpp_sumo.errors import InputError, NetworkFileError, located

log = logging.getLogger(__name__)

ALL_CLASSES = frozenset(SUMO_VEHICLE_CLASSES)
DEFAULT_LANE_WIDTH = 3.2
"""SUMO's default lane width [m] (netconvert omits ``width`` when it is the default)."""
DEFAULT_PARKING_WIDTH = 3.2
"""SUMO's default ``parkingArea`` width [m]."""


@dataclass(frozen=True, eq=False)
class LaneRecord:
    """One ``<lane>`` as written in the net; ``shape`` is an (N, 2) array [m]."""

    id: str
    edge: str
    index: int
    function: str  # normal | internal | crossing | walkingarea
    shape: np.ndarray
    length: float  # [m], SUMO's length (may differ from the shape's)
    width: float  # [m]
    speed: float  # [m/s]
    allowed: frozenset[str]
    change_left: frozenset[str] | None  # classes that may change left; None = all
    change_right: frozenset[str] | None
    lane_type: str | None  # OpenDRIVE-style type (lane ``type`` or edge ``type`` split by '|')
    opposite: str | None  # lane id from <neigh>
    outline: np.ndarray | None  # crossing/walkingarea outline [m]


@dataclass(frozen=True)
class EdgeRecord:
    """One ``<edge>``: its junctions, function and lane ids (index order)."""

    id: str
    from_node: str | None
    to_node: str | None
    function: str
    type: str | None
    lanes: tuple[str, ...]


@dataclass(frozen=True)
class ConnectionRecord:
    """One ``<connection>`` between lanes (``via`` the internal lane, if any)."""

    from_lane: str
    to_lane: str
    via: str | None
    direction: str = ""  # SUMO's dir: s(traight), l, r, t(urn), L, R (partial)


@dataclass(frozen=True)
class GeoReference:
    """The net's ``<location>``: offset added to projected coordinates, and the projection."""

    net_offset: tuple[float, float] = (0.0, 0.0)
    conv_boundary: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    proj: str | None = None  # PROJ string; None when the net is not projected


@dataclass(frozen=True, eq=False)
class JunctionRecord:
    """One ``<junction>`` with its outline [m] (may be empty)."""

    id: str
    type: str
    shape: np.ndarray


@dataclass(frozen=True, eq=False)
class NetRecord:
    """Everything read from one ``.net.xml``."""

    path: str
    location: GeoReference
    edges: dict[str, EdgeRecord]
    lanes: dict[str, LaneRecord]
    connections: tuple[ConnectionRecord, ...]
    junctions: dict[str, JunctionRecord]


@dataclass(frozen=True, eq=False)
class ParkingSpace:
    """An explicit ``<space>`` of a parkingArea: centre of its front [m], size [m], angle [deg]."""

    x: float
    y: float
    width: float
    length: float
    angle: float


@dataclass(frozen=True, eq=False)
class StoppingPlaceRecord:
    """A ``parkingArea`` or ``busStop`` on a lane, from ``start`` to ``end`` [m along the lane]."""

    kind: str  # parkingArea | busStop
    id: str
    lane: str
    start: float
    end: float
    width: float | None  # [m]; None = SUMO default
    on_road: bool
    spaces: tuple[ParkingSpace, ...] = ()
    file: str = ""


@dataclass(frozen=True, eq=False)
class PolygonRecord:
    """A ``<poly>`` from an additional file; ``shape`` in net XY [m] or lon/lat if ``geo``."""

    id: str
    type: str
    shape: np.ndarray
    geo: bool
    file: str = ""


@dataclass(frozen=True, eq=False)
class AdditionalRecord:
    """The parts of additional files that matter for the segment map."""

    stopping_places: tuple[StoppingPlaceRecord, ...] = ()
    polygons: tuple[PolygonRecord, ...] = field(default_factory=tuple)


MAX_XML_BYTES = 2 * 1024 * 1024 * 1024
"""Network and additional files larger than this (after gzip decompression too) are refused:
an untrusted file (or ``/dev/zero``, or a gzip bomb) must not fill the memory."""


def _open_xml(path: Path, limit: int | None = None) -> bytes:
    """Read an XML file (plain or gzip, a regular file of at most ``limit`` bytes, decompressed
    as well; default :data:`MAX_XML_BYTES`) into bytes, raising NetworkFileError."""
    limit = MAX_XML_BYTES if limit is None else limit
    try:
        raw = fileio.read_input_bytes(path, limit)
    except InputError as exc:
        raise NetworkFileError(str(exc)) from exc
    if raw[:2] != b"\x1f\x8b":
        return raw
    try:
        with gzip.GzipFile(fileobj=io.BytesIO(raw)) as fh:
            data = fh.read(limit + 1)
    except (OSError, EOFError, zlib.error) as exc:
        raise NetworkFileError(located(path, None, f"cannot read: {exc}")) from exc
    if len(data) > limit:
        raise NetworkFileError(
            located(path, None, f"larger than {limit / (1024 * 1024):g} MiB decompressed")
        )
    return data


def _parse(path: Path, root_tag: str, aliases: tuple[str, ...] = ()) -> ET.Element:
    raw = _open_xml(path)
    try:
        root = ET.parse(io.BytesIO(raw)).getroot()
    except (ET.ParseError, LookupError) as exc:  # LookupError: an unknown encoding
        raise NetworkFileError(located(path, None, f"malformed XML ({exc})")) from exc
    if root.tag != root_tag and root.tag not in aliases:
        raise NetworkFileError(
            located(path, None, f"not a SUMO {root_tag} file (root element <{root.tag}>)")
        )
    return root


def parse_shape(text: str | None) -> np.ndarray:
    """SUMO shape ``"x,y x,y ..."`` (z ignored) to an (N, 2) float array [m]."""
    if not text:
        return np.empty((0, 2))
    points = text.split()
    dims = points[0].count(",") + 1
    values = np.array(text.replace(",", " ").split(), dtype=float)
    if values.size == dims * len(points):
        return values.reshape(-1, dims)[:, :2]
    # points with and without z mixed
    return np.array([[float(v) for v in p.split(",")[:2]] for p in points], dtype=float)


def _classes(text: str | None) -> frozenset[str] | None:
    """Lane-change permission attribute (vehicle classes) to a set; None when absent."""
    if text is None:
        return None
    tokens = text.split()
    if tokens == ["all"]:
        return ALL_CLASSES
    return frozenset(tokens)


@functools.lru_cache(maxsize=1024)
def _allowed(allow: str | None, disallow: str | None) -> frozenset[str]:
    """The classes a lane's ``allow``/``disallow`` let on it (sumolib's table), once per pair
    of attribute values: a city's lanes share a few dozen (and so share the sets)."""
    return frozenset(get_allowed(allow, disallow))


def _where(elem: ET.Element, key: str = "") -> str:
    """``"<tag> <id> <attribute>"`` of an element for error messages."""
    return " ".join(v for v in (elem.tag, elem.get("id", ""), key) if v)


def _float(elem: ET.Element, key: str, default: float | None, path: Path) -> float:
    value = elem.get(key)
    if value is None:
        if default is None:
            raise NetworkFileError(located(path, _where(elem), f"missing '{key}'"))
        return default
    try:
        number = float(value)
    except ValueError as exc:
        raise NetworkFileError(
            located(path, _where(elem, key), f"not a number: {value!r}")
        ) from exc
    if not math.isfinite(number):
        raise NetworkFileError(located(path, _where(elem, key), f"not a finite number: {value!r}"))
    return number


def _int(elem: ET.Element, key: str, default: int, path: Path) -> int:
    value = elem.get(key)
    if value is None:
        return default
    try:
        number = int(value)
    except ValueError as exc:
        reason = f"not an integer: {value!r}"
        raise NetworkFileError(located(path, _where(elem, key), reason)) from exc
    if number < 0:
        raise NetworkFileError(located(path, _where(elem, key), f"must be >= 0, got {number}"))
    return number


def _shape(elem: ET.Element, key: str, path: Path) -> np.ndarray:
    """:func:`parse_shape` of an attribute; NetworkFileError naming it when not numbers."""
    text = elem.get(key)
    try:
        shape = parse_shape(text)
    except ValueError as exc:
        reason = f"not a list of x,y points: {text!r}"
        raise NetworkFileError(located(path, _where(elem, key), reason)) from exc
    if not np.isfinite(shape).all():
        reason = f"not finite x,y points: {text!r}"
        raise NetworkFileError(located(path, _where(elem, key), reason))
    return shape


def _numbers(elem: ET.Element, key: str, default: str, count: int, path: Path) -> tuple:
    """A comma-separated attribute of ``count`` finite numbers (netOffset, convBoundary)."""
    text = elem.get(key, default)
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != count or not all(math.isfinite(v) for v in values):
        reason = f"expected {count} comma-separated numbers, got {text!r}"
        raise NetworkFileError(located(path, _where(elem, key), reason))
    return values


def _lane(elem: ET.Element, edge: ET.Element, edge_types: list[str], path: Path) -> LaneRecord:
    index = _int(elem, "index", 0, path)
    neigh = elem.find("neigh")
    lane_type = elem.get("type")
    if lane_type is None and len(edge_types) > index:
        lane_type = edge_types[index] or None
    outline = elem.get("outlineShape")
    return LaneRecord(
        id=elem.get("id", ""),
        edge=edge.get("id", ""),
        index=index,
        function=edge.get("function", "normal"),
        shape=_shape(elem, "shape", path),
        length=_float(elem, "length", None, path),
        width=_float(elem, "width", DEFAULT_LANE_WIDTH, path),
        speed=_float(elem, "speed", 13.89, path),
        allowed=_allowed(elem.get("allow"), elem.get("disallow")),
        change_left=_classes(elem.get("changeLeft")),
        change_right=_classes(elem.get("changeRight")),
        lane_type=lane_type,
        opposite=neigh.get("lane") if neigh is not None else None,
        outline=_shape(elem, "outlineShape", path) if outline else None,
    )


def _location(root: ET.Element, path: Path) -> GeoReference:
    loc = root.find("location")
    if loc is None:
        return GeoReference()
    off = _numbers(loc, "netOffset", "0,0", 2, path)
    conv = _numbers(loc, "convBoundary", "0,0,0,0", 4, path)
    proj = loc.get("projParameter", "!")
    return GeoReference(net_offset=off, conv_boundary=conv, proj=None if proj == "!" else proj)  # type: ignore[arg-type]


def _lane_types(edge_type: str | None) -> list[str]:
    """Per-lane OpenDRIVE types from an edge ``type`` like ``sidewalk|shoulder|driving``.

    OSM types (``highway.primary``, joined with ``|`` when netconvert merges edges) are not
    lane types and give an empty list.
    """
    if not edge_type or "." in edge_type:
        return []
    return edge_type.split("|")


def read_net(path: str | Path, cache: str | Path | None = None) -> NetRecord:
    """Read a SUMO network (``.net.xml`` or ``.net.xml.gz``) into a :class:`NetRecord`.

    ``cache``: a folder where the record is kept under the hash of the net's content and of
    this module's code (:mod:`dcpp_sumo.cache`: sealed, verified, bounded), and read from
    while they are unchanged (the 2,750 lanes of Doerpfeldstr: ~15 ms instead of ~100 ms;
    scenario validation reads the net of every scenario it checks).

    Raises
    ------
    NetworkFileError
        Missing, unreadable, malformed or not a SUMO net.
    """
    path = Path(path)
    if cache is not None:
        try:
            key = cache_mod.content_key((path,), code_digest(), f"{NET_CACHE_FORMAT}",
                                        MAX_XML_BYTES)  # fmt: skip
        except InputError:
            return read_net(path)  # raises, naming the file and the problem
        return cache_mod.Cache(cache, "net-record", MAX_CACHED_BYTES, log).cached(
            cache_mod.entry_name(path.name.split(".")[0], key, ".net"), key,
            lambda: read_net(path),
            lambda net: cache_mod.encode(NET_CACHE_MAGIC, key, _net_state(net)),
            lambda data: _net_of(cache_mod.decode(NET_CACHE_MAGIC, data, key), str(path)),
        )  # fmt: skip
    root = _parse(path, "net")
    edges: dict[str, EdgeRecord] = {}
    lanes: dict[str, LaneRecord] = {}
    for edge in root.iter("edge"):
        types = _lane_types(edge.get("type"))
        records = [_lane(lane, edge, types, path) for lane in edge.iter("lane")]
        lanes.update((r.id, r) for r in records)
        edges[edge.get("id", "")] = EdgeRecord(
            id=edge.get("id", ""),
            from_node=edge.get("from"),
            to_node=edge.get("to"),
            function=edge.get("function", "normal"),
            type=edge.get("type"),
            lanes=tuple(r.id for r in sorted(records, key=lambda r: r.index)),
        )
    if not lanes:
        raise NetworkFileError(located(path, None, "the net has no lanes"))
    connections = tuple(_connections(root.iter("connection")))
    junctions = {
        j.get("id", ""): JunctionRecord(
            j.get("id", ""), j.get("type", ""), _shape(j, "shape", path)
        )
        for j in root.iter("junction")
    }
    return NetRecord(str(path), _location(root, path), edges, lanes, connections, junctions)


# --- the cache of net records ----------------------------------------------------------------

NET_CACHE_FORMAT = 1
"""Version of the cached records' layout (part of the key)."""
NET_CACHE_MAGIC = b"dcpp_sumo net record\n"
MAX_CACHED_BYTES = 256 * 1024 * 1024
"""A cached record larger than this [bytes] is neither written nor read (docs/guarantees.md)."""
_LANE_FIELDS = tuple(f.name for f in fields(LaneRecord))
_LANE_ARRAYS = ("shape", "outline")


@functools.cache
def code_digest() -> bytes:
    """Hash of what a record is made by (part of its cache key): this module's source and the
    vehicle classes."""
    return cache_mod.code_digest((sys.modules[__name__], cache_mod), " ".join(sorted(ALL_CLASSES)))


def _net_state(net: NetRecord) -> dict:
    """``net`` as plain data: records as tuples, every point array into one float64 buffer
    (``points``: the point count of each array in order, -1 for a missing outline)."""
    arrays: list[np.ndarray] = []
    counts: list[int] = []

    def put(array: np.ndarray | None) -> None:
        counts.append(-1 if array is None else len(array))
        if array is not None:
            arrays.append(np.asarray(array, dtype=np.float64).reshape(-1, 2))

    lanes = []
    for lane in net.lanes.values():
        row = []
        for name in _LANE_FIELDS:
            if name in _LANE_ARRAYS:
                put(getattr(lane, name))
                row.append(None)
            else:
                row.append(getattr(lane, name))
        lanes.append(tuple(row))
    junctions = []
    for j in net.junctions.values():
        put(j.shape)
        junctions.append((j.id, j.type))
    buffer = np.concatenate(arrays).tobytes() if arrays else b""
    loc = net.location
    edges = [(e.id, e.from_node, e.to_node, e.function, e.type, e.lanes)
             for e in net.edges.values()]  # fmt: skip
    return {
        "lane_fields": _LANE_FIELDS,
        "location": (loc.net_offset, loc.conv_boundary, loc.proj),
        "edges": edges,
        "lanes": lanes,
        "connections": [(c.from_lane, c.to_lane, c.via, c.direction) for c in net.connections],
        "junctions": junctions,
        "points": counts,
        "buffer": buffer,
    }


def _net_of(state: dict, path: str) -> NetRecord:
    """The record of :func:`_net_state`'s data (read from ``path``)."""
    if tuple(state["lane_fields"]) != _LANE_FIELDS:
        raise ValueError("another layout")
    points = np.frombuffer(state["buffer"], dtype=np.float64).reshape(-1, 2).copy()
    counts = iter(state["points"])
    start = 0

    def take() -> np.ndarray | None:
        nonlocal start
        n = next(counts)
        if n < 0:
            return None
        start += n
        return points[start - n : start]

    at = {name: i for i, name in enumerate(_LANE_FIELDS)}
    lanes: dict[str, LaneRecord] = {}
    for row in state["lanes"]:
        values = dict(zip(_LANE_FIELDS, row, strict=True))
        for name in _LANE_ARRAYS:
            values[name] = take()
        lanes[row[at["id"]]] = LaneRecord(**values)
    junctions = {}
    for jid, jtype in state["junctions"]:
        junctions[jid] = JunctionRecord(jid, jtype, take())  # type: ignore[arg-type]
    if start != len(points) or next(counts, None) is not None:
        raise ValueError("the point arrays do not add up")
    offset, boundary, proj = state["location"]
    return NetRecord(
        path=path,
        location=GeoReference(tuple(offset), tuple(boundary), proj),
        edges={e[0]: EdgeRecord(*e) for e in state["edges"]},
        lanes=lanes,
        connections=tuple(ConnectionRecord(*c) for c in state["connections"]),
        junctions=junctions,
    )


def _connections(elems: Iterable[ET.Element]) -> Iterator[ConnectionRecord]:
    for c in elems:
        src = f"{c.get('from')}_{c.get('fromLane')}"
        dst = f"{c.get('to')}_{c.get('toLane')}"
        yield ConnectionRecord(src, dst, c.get("via"), c.get("dir", ""))


def read_additional(paths: Iterable[str | Path], net: NetRecord) -> AdditionalRecord:
    """Read parkingAreas, busStops and polygons from additional files.

    Raises
    ------
    NetworkFileError
        A missing or malformed file, or an element on a lane the net does not have.
    """
    places: list[StoppingPlaceRecord] = []
    polygons: list[PolygonRecord] = []
    for p in paths:
        path = Path(p)
        root = _parse(path, "additional", aliases=("add",))  # <add>: older SUMO files
        for elem in root:
            if elem.tag in ("parkingArea", "busStop"):
                places.append(_stopping_place(elem, net, path))
            elif elem.tag == "poly":
                polygons.append(_polygon(elem, path))
    return AdditionalRecord(tuple(places), tuple(polygons))


def _stopping_place(elem: ET.Element, net: NetRecord, path: Path) -> StoppingPlaceRecord:
    key = f"{elem.tag} {elem.get('id', '?')}"
    lane_id = elem.get("lane")
    if lane_id is None or lane_id not in net.lanes:
        raise NetworkFileError(located(path, key, f"lane {lane_id!r} is not in {net.path}"))
    lane = net.lanes[lane_id]
    start = _float(elem, "startPos", 0.0, path)
    end = _float(elem, "endPos", lane.length, path)
    start, end = (lane.length + v if v < 0 else v for v in (start, end))
    if not (0.0 <= start < end <= lane.length + 0.1):
        raise NetworkFileError(
            located(
                path,
                key,
                f"positions {start:g}..{end:g} m are outside lane {lane_id} "
                f"(length {lane.length:g} m)",
            )
        )
    width = elem.get("width")
    spaces = tuple(
        ParkingSpace(
            _float(s, "x", None, path),
            _float(s, "y", None, path),
            _float(s, "width", DEFAULT_PARKING_WIDTH, path),
            _float(s, "length", 5.0, path),
            _float(s, "angle", 0.0, path),
        )
        for s in elem.iter("space")
    )
    return StoppingPlaceRecord(
        kind=elem.tag,
        id=elem.get("id", ""),
        lane=lane_id,
        start=start,
        end=min(end, lane.length),
        width=_float(elem, "width", None, path) if width else None,
        on_road=elem.get("onRoad", "false").lower() in ("1", "true", "yes"),
        spaces=spaces,
        file=str(path),
    )


def _polygon(elem: ET.Element, path: Path) -> PolygonRecord:
    shape = _shape(elem, "shape", path)
    if len(shape) < 3:
        raise NetworkFileError(
            located(path, f"poly {elem.get('id', '?')}", "needs 3 or more points")
        )
    geo = elem.get("geo", "false").lower() in ("1", "true", "yes")
    return PolygonRecord(elem.get("id", ""), elem.get("type", ""), shape, geo, str(path))
