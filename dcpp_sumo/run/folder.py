"""Run folders: their layout, the writers of dcpp_sumo's files, readers into pandas.

A run folder (``docs/runs.md``) holds ``manifest.json``, ``summary.json``, ``events.csv``,
``candidates/round-N.json``, ``ego.parquet`` and SUMO's own outputs. ``summary.json`` is
written last and the folder is renamed into place when complete, so a folder with a summary is
a finished run (:func:`is_complete`). Everything downstream (paired differences, sweeps,
reports) reads runs through the functions here.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import xml.etree.ElementTree as ET
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dcpp_sumo import events as typed
from dcpp_sumo.errors import InputError, located
from dcpp_sumo.fileio import Kind, atomic_path, write_json
from dcpp_sumo.ids import DEFAULT_EGO_ID

if TYPE_CHECKING:  # pandas is imported where a frame is made (a run's process starts faster)
    import pandas as pd

MANIFEST = "manifest.json"
SUMMARY = "summary.json"
EVENTS = "events.csv"
TRAJECTORY = "ego.parquet"
EDGE_SAMPLES = "blocked_edge.parquet"
FCD = "fcd.parquet"
"""The vehicles around the obstacles every 0.5 s (``cosim.scene``)."""
CANDIDATES = "candidates"
PAIRED = "paired.json"
TRIPINFO = "tripinfo.xml"
STATISTICS = "statistics.xml"
COLLISIONS = "collisions.xml"
EDGEDATA = "edgedata.xml"
SSM = "ssm.xml"
SUMO_LOG = "sumo.log"
RUN_LOG = "run.log"
SUMO_CONFIG = "sumo.sumocfg"
REPLAY_ROUTES = "replay.rou.xml"
DEMAND_ROUTES = "demand.rou.xml"
DEMAND_TRIPS = "demand.trips.xml"
EDGEDATA_ADDITIONAL = "edgedata.add.xml"
INPUTS = "inputs"
REPLAY_INPUTS = (SUMO_CONFIG, REPLAY_ROUTES, DEMAND_ROUTES, DEMAND_TRIPS, EDGEDATA_ADDITIONAL,
                 INPUTS)  # fmt: skip
"""What ``sumo -c sumo.sumocfg`` reads from a run folder (``inputs/``: copies of the files
from outside, made when a run fails: :func:`bundle_inputs`)."""
CONFIG_INPUTS = ("net-file", "route-files", "additional-files")
"""The options of ``sumo.sumocfg`` that name input files."""
EVENT_COLUMNS = ("time", "kind", "details")
REQUESTS = "requests.csv"
FLEET_EVENTS = "fleet_events.csv"
FLEET_EVENT_COLUMNS = ("time", "vehicle", "kind", "details")
TIMING_KEYS = frozenset({"timing", "planning_ms"})
"""Summary keys that hold wall-clock measurements (they differ between identical runs)."""
AFFECTED_DELAY = 5.0
"""A vehicle whose time loss grew by more than this [s] is affected (reports)."""


RUN = Kind("run", legacy=((SUMMARY, MANIFEST), (PAIRED,)))
"""A run folder, one strategy's or paired runs' (``--force`` replaces one with the other)."""


def is_complete(folder: Path) -> bool:
    """True when ``folder`` is a finished run (or a finished set of paired runs)."""
    return (Path(folder) / SUMMARY).is_file()


def run_ok(folder: Path) -> bool:
    """True when ``folder`` holds a complete run none of whose strategies failed: a paired
    folder judged by ``paired.json``, a run of one strategy by ``summary.json``."""
    folder = Path(folder)
    try:
        if (folder / PAIRED).is_file():
            entries = read_json(folder / PAIRED)["strategies"].values()
            return all(e["status"] != "failed" for e in entries)
        return read_summary(folder).get("status") != "failed"
    except (ValueError, KeyError, TypeError, AttributeError):
        return False  # unreadable: no complete run


def candidates_path(folder: Path, round_no: int) -> Path:
    """``candidates/round-N.json`` of a run (rounds count from 1)."""
    return Path(folder) / CANDIDATES / f"round-{round_no}.json"


# --- writers ---------------------------------------------------------------------------------


def write_events(path: Path, events: Iterable[Any]) -> None:
    """``events.csv``: one row per event (objects with ``time`` [s, a float], ``kind``,
    ``details``), a header first; the bytes ``DataFrame.to_csv(index=False)`` writes (pandas
    writes through the csv module too: minimal quoting, ``\\n`` line ends), without loading
    pandas in a run's process."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(EVENT_COLUMNS)
        writer.writerows((e.time, e.kind, e.details) for e in events)


def write_rows(path: Path, columns: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    """A CSV table (``requests.csv``, ``fleet_events.csv``): a header, then ``rows`` (None
    written as an empty field), as :func:`write_events` writes."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as f:
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(columns)
        writer.writerows(["" if v is None else v for v in row] for row in rows)


def write_trajectory(path: Path, rows: Sequence[Sequence[Any]], columns: Sequence[str]) -> None:
    """``ego.parquet`` (or another table of a run): ``rows`` of values in ``columns`` order,
    written as pandas writes the frame of those rows (``to_parquet(index=False)``, but for the
    pandas metadata), so that :func:`read_trajectory` gives the same frame: text columns
    ``large_string``, booleans ``bool``, integers ``int64``, other numbers ``double`` (NaN as
    null); no rows: every column of type null. Built from buffers: pyarrow's converters load
    pandas, which a run's process does without."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    values = list(zip(*rows, strict=True)) if rows else [() for _ in columns]
    arrays = [_arrow_column(list(column)) for column in values]
    table = pa.Table.from_arrays(arrays, names=list(columns))
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp)


def _bits(flags: np.ndarray):
    import pyarrow as pa

    return pa.py_buffer(np.packbits(flags, bitorder="little"))


def _arrow_column(values: list[Any]):
    """One column as pandas hands it to pyarrow (see :func:`write_trajectory`)."""
    import pyarrow as pa

    n = len(values)
    if n == 0:
        return pa.nulls(0)
    if all(isinstance(v, str) or v is None for v in values) and any(v is not None for v in values):
        data = [v.encode("utf-8") if v is not None else b"" for v in values]
        offsets = np.zeros(n + 1, dtype=np.int64)
        np.cumsum([len(d) for d in data], out=offsets[1:])
        valid = np.array([v is not None for v in values])
        buffers = [None if valid.all() else _bits(valid), pa.py_buffer(offsets),
                   pa.py_buffer(b"".join(data))]  # fmt: skip
        return pa.Array.from_buffers(pa.large_string(), n, buffers)
    if all(isinstance(v, bool | np.bool_) for v in values):
        return pa.Array.from_buffers(pa.bool_(), n, [None, _bits(np.asarray(values, dtype=bool))])
    if all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in values):
        column = np.asarray(values, dtype=np.int64)
        return pa.Array.from_buffers(pa.int64(), n, [None, pa.py_buffer(column)])
    column = np.asarray([math.nan if v is None else v for v in values], dtype=np.float64)
    valid = ~np.isnan(column)
    validity = None if valid.all() else _bits(valid)
    return pa.Array.from_buffers(pa.float64(), n, [validity, pa.py_buffer(column)])


def write_summary(folder: Path, summary: Mapping[str, Any]) -> Path:
    """``summary.json`` (written last: its presence marks the run complete)."""
    return write_json(Path(folder) / SUMMARY, summary)


def bundle_inputs(folder: Path) -> list[Path]:
    """Make a run folder replayable on its own: copy the input files ``sumo.sumocfg`` names
    from outside the folder (the net, which may be a prepared net in the cache, the scenario's
    route and additional files) into ``inputs/`` and point the configuration at the copies.
    Returns the copies. (Files that those files name in turn are not followed.)"""
    folder = Path(folder).resolve()
    config = folder / SUMO_CONFIG
    tree = ET.parse(config)
    copies: list[Path] = []
    taken: set[str] = set()
    for element in tree.getroot().iter():
        if element.tag not in CONFIG_INPUTS or not element.get("value"):
            continue
        values = []
        for value in element.get("value").split(","):
            source = (folder / value).resolve()
            if source.is_relative_to(folder) or not source.is_file():
                values.append(value)
                continue
            name = source.name
            while name in taken:
                name = f"_{name}"
            taken.add(name)
            target = folder / INPUTS / name
            target.parent.mkdir(exist_ok=True)
            with atomic_path(target) as tmp:
                shutil.copyfile(source, tmp)
            copies.append(target)
            values.append(f"{INPUTS}/{name}")
        element.set("value", ",".join(values))
    with atomic_path(config) as tmp:
        tree.write(tmp, encoding="UTF-8", xml_declaration=True)
    return copies


# --- readers of dcpp_sumo's files ------------------------------------------------------------


def read_json(path: Path) -> dict[str, Any]:
    """A JSON file of a run folder; InputError naming the file when missing or malformed."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise InputError(located(path, None, "not found (not a complete run folder)")) from exc
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(located(path, None, f"cannot read: {exc}")) from exc


def read_summary(folder: Path) -> dict[str, Any]:
    return read_json(Path(folder) / SUMMARY)


def read_events(folder: Path) -> pd.DataFrame:
    import pandas as pd

    return pd.read_csv(Path(folder) / EVENTS, keep_default_na=False)


def read_event_timeline(folder: Path) -> list[typed.Event]:
    """``events.csv`` as typed events (:func:`dcpp_sumo.events.parse`), in file order."""
    return [e for _, e in _typed_rows(Path(folder) / EVENTS, EVENT_COLUMNS)]


def read_fleet_event_timeline(folder: Path) -> dict[str, list[typed.Event]]:
    """``fleet_events.csv`` as vehicle id → its typed events, in file order (by time)."""
    out: dict[str, list[typed.Event]] = {}
    for vehicle, event in _typed_rows(Path(folder) / FLEET_EVENTS, FLEET_EVENT_COLUMNS):
        out.setdefault(vehicle, []).append(event)
    return out


def _typed_rows(path: Path, columns: Sequence[str]) -> list[tuple[str, typed.Event]]:
    """(vehicle or "", event) of each row of an events table; InputError naming the row."""
    out = []
    try:
        with open(path, encoding="utf-8", newline="") as f:
            reader = csv.reader(f)
            if tuple(next(reader, ())) != tuple(columns):
                raise InputError(located(path, None, f"the header is not {','.join(columns)}"))
            for n, row in enumerate(reader, start=1):
                if len(row) != len(columns):
                    raise InputError(located(path, f"row {n}", f"{len(row)} fields"))
                values = dict(zip(columns, row, strict=True))
                try:
                    event = typed.parse(float(values["time"]), values["kind"], values["details"])
                except (InputError, ValueError) as exc:
                    raise InputError(located(path, f"row {n}", str(exc))) from None
                out.append((values.get("vehicle", ""), event))
    except OSError as exc:
        raise InputError(located(path, None, f"cannot read: {exc}")) from exc
    return out


def read_requests(folder: Path) -> pd.DataFrame:
    """``requests.csv`` (a run with a control centre): one row per request; times [s] NaN
    where they did not happen."""
    import pandas as pd

    return pd.read_csv(Path(folder) / REQUESTS, keep_default_na=False, na_values=[""],
                       dtype={"vehicle": str, "outcome": str, "odd_modifications": str,
                              "reason": str})  # fmt: skip


def read_fleet_events(folder: Path) -> pd.DataFrame:
    """``fleet_events.csv``: every automated vehicle's events (column ``vehicle``)."""
    import pandas as pd

    return pd.read_csv(Path(folder) / FLEET_EVENTS, keep_default_na=False,
                       dtype={"vehicle": str})  # fmt: skip


def read_trajectory(folder: Path) -> pd.DataFrame:
    import pandas as pd

    return pd.read_parquet(Path(folder) / TRAJECTORY)


def without_timings(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The summary with the wall-clock measurements removed (for reproducibility checks)."""
    out = {}
    for key, value in summary.items():
        if key in TIMING_KEYS:
            continue
        out[key] = without_timings(value) if isinstance(value, Mapping) else value
    return out


# --- readers of SUMO's outputs ---------------------------------------------------------------


def _root(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except FileNotFoundError as exc:
        raise InputError(located(path, None, "not found")) from exc
    except ET.ParseError as exc:
        raise InputError(located(path, None, f"malformed SUMO output: {exc}")) from exc


TRIPINFO_COLUMNS = {
    "depart": float,
    "arrival": float,
    "duration": float,
    "routeLength": float,
    "waitingTime": float,
    "timeLoss": float,
    "departDelay": float,
    "vType": str,
}


def read_tripinfo(path: Path) -> pd.DataFrame:
    """SUMO's tripinfo output, one row per vehicle (index ``id``).

    Columns as SUMO names them (``depart``, ``arrival``, ``duration``, ``routeLength``,
    ``waitingTime``, ``timeLoss``, ``departDelay`` [s or m], ``vType``) and ``arrived``
    (False for vehicles still running at the end: written by ``--tripinfo-output.write-unfinished``
    with ``arrival`` -1, their time loss counted up to the end).
    """
    import pandas as pd

    frame = pd.DataFrame(tripinfo_records(path), columns=["id", *TRIPINFO_COLUMNS])
    frame["arrived"] = frame["arrival"] >= 0
    return frame.set_index("id")


def tripinfo_records(path: Path) -> list[dict[str, Any]]:
    """The rows of :func:`read_tripinfo` as dicts (``id``, the columns, ``arrived``), in the
    file's order: for what needs no frame (a run's summary, without loading pandas)."""
    rows = []
    for trip in _root(Path(path)).iter("tripinfo"):
        row: dict[str, Any] = {"id": trip.get("id")}
        for key, kind in TRIPINFO_COLUMNS.items():
            value = trip.get(key)
            try:
                row[key] = kind(value) if value is not None else (math.nan if kind is float else "")
            except ValueError as exc:
                where = f"tripinfo {row['id']} {key}"
                raise InputError(located(path, where, f"not a number: {value!r}")) from exc
        row["arrived"] = row["arrival"] >= 0  # NaN: False
        rows.append(row)
    return rows


def read_statistics(path: Path) -> dict[str, float]:
    """The counters of SUMO's ``--statistic-output``: ``vehicles.loaded``, ``teleports.total``,
    ``safety.collisions``, ``safety.emergencyBraking``, ... (element.attribute → number)."""
    out: dict[str, float] = {}
    for element in _root(Path(path)):
        for key, value in element.attrib.items():
            try:
                out[f"{element.tag}.{key}"] = float(value)
            except ValueError:
                continue
    return out


def read_collisions(path: Path) -> pd.DataFrame:
    """SUMO's ``--collision-output``: one row per collision (time, type, collider, victim, lane)."""
    import pandas as pd

    frame = pd.DataFrame(collision_records(path), columns=COLLISION_COLUMNS)
    frame["time"] = pd.to_numeric(frame["time"])
    return frame


COLLISION_COLUMNS = ["time", "type", "lane", "pos", "collider", "victim"]


def collision_records(path: Path) -> list[dict[str, str | None]]:
    """The records of SUMO's ``--collision-output`` as dicts of its attributes
    (:data:`COLLISION_COLUMNS`, text as written; None where missing), in the file's order."""
    return [
        {key: c.get(key) for key in COLLISION_COLUMNS} for c in _root(Path(path)).iter("collision")
    ]


def time_loss_deltas(run: pd.DataFrame, base: pd.DataFrame, exclude: Iterable[str] = ()):
    """Per-vehicle time-loss difference [s] of ``run`` against ``base``, matched by id
    (SUMO's tripinfoDiff way), ``exclude`` (the ego, the obstacles) left out; and the ids
    found in only one of the two runs (run-only, baseline-only)."""
    import pandas as pd

    skip = pd.Index(sorted(set(exclude)))
    a, b = run.index.difference(skip), base.index.difference(skip)
    common = a.intersection(b)
    deltas = run.loc[common, "timeLoss"] - base.loc[common, "timeLoss"]
    return deltas, sorted(a.difference(common)), sorted(b.difference(common))


def time_loss_difference(
    run: pd.DataFrame, base: pd.DataFrame, exclude: Iterable[str] = ()
) -> dict[str, Any]:
    """:func:`time_loss_deltas` summed up: the matched count, the summed and mean difference
    [s], the affected vehicles (difference > :data:`AFFECTED_DELAY`) and the ids found in only
    one of the two runs."""
    diff, only_run, only_base = time_loss_deltas(run, base, exclude)
    return {
        "matched": len(diff),
        "time_loss_diff_s": round(float(diff.sum()), 3),
        "mean_time_loss_diff_s": round(float(diff.mean()), 3) if len(diff) else 0.0,
        "affected": int((diff > AFFECTED_DELAY).sum()),
        "only_in_run": only_run,
        "only_in_baseline": only_base,
    }


def ego_id(folder: Path) -> str:
    """The ego's SUMO vehicle id in the run of ``folder``: the scenario's ``ego.id`` recorded
    in its manifest (:data:`DEFAULT_EGO_ID` for a folder without one)."""
    manifest = Path(folder) / MANIFEST
    if not manifest.is_file():
        return DEFAULT_EGO_ID
    ego = read_json(manifest).get("scenario", {}).get("ego", {})
    return str(ego.get("id", DEFAULT_EGO_ID)) if isinstance(ego, dict) else DEFAULT_EGO_ID


def excluded_ids(folder: Path, ego: str | None = None) -> set[str]:
    """The ids traffic figures leave out: the ego (``ego``, default: :func:`ego_id`) and the
    run's obstacles (from its manifest)."""
    manifest = Path(folder) / MANIFEST
    ego = ego_id(folder) if ego is None else ego
    if not manifest.is_file():
        return {ego}
    return {ego, *(o["id"] for o in read_json(manifest)["scenario"].get("obstacle", []))}


def read_ssm_conflicts(path: Path) -> pd.DataFrame:
    """SUMO's SSM output: one row per conflict (``begin``, ``end`` [s], ``ego``, ``foe``, and
    the minimum TTC: ``min_ttc`` [s], ``min_ttc_time`` [s], ``x``, ``y`` [m]; NaN where SUMO
    wrote NA). ``ego`` is the vehicle carrying the SSM device."""
    import pandas as pd

    columns = ["begin", "end", "ego", "foe", "min_ttc", "min_ttc_time", "x", "y"]
    rows = []
    for c in _root(Path(path)).iter("conflict"):
        ttc = c.find("minTTC")
        value = ttc.get("value", "NA") if ttc is not None else "NA"
        at = ttc.get("time", "NA") if ttc is not None else "NA"
        pos = (ttc.get("position", "NA") if ttc is not None else "NA").split(",")
        rows.append({
            "begin": float(c.get("begin", "nan")), "end": float(c.get("end", "nan")),
            "ego": c.get("ego"), "foe": c.get("foe"), "min_ttc": _na(value),
            "min_ttc_time": _na(at), "x": _na(pos[0]), "y": _na(pos[1] if len(pos) > 1 else "NA"),
        })  # fmt: skip
    return pd.DataFrame(rows, columns=columns)


def _na(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return float("nan")


HEADER_BYTES = 64 * 1024
"""SUMO writes the options of the run into the comment at the top of each output file."""


def relative_headers(folder: Path) -> int:
    """Make the paths into ``folder`` in the option comments of SUMO's outputs relative to it
    (SUMO wrote them while the folder had its temporary name). Returns the files changed."""
    forms = {str(Path(folder).resolve()), str(folder)}  # as given, and absolute
    prefixes = sorted(((f + os.sep).encode() for f in forms), key=len, reverse=True)
    changed = 0
    for path in sorted(Path(folder).glob("*.xml")):
        data = path.read_bytes()
        head = data[:HEADER_BYTES]
        if not any(p in head for p in prefixes):
            continue
        for p in prefixes:
            head = head.replace(p, b"")
        with atomic_path(path) as tmp:
            tmp.write_bytes(head + data[HEADER_BYTES:])
        changed += 1
    return changed
