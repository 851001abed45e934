"""The assistance requests of a run folder (or one candidates JSON) as plain scenes.

A :class:`RequestScene` holds what a CommonRoad scenario of one request needs, in net XY [m]
and seconds: the candidates document of the round (``candidates/round-N.json``), the time of
the request, the road users around the ego over the horizon (from ``fcd.parquet``, every
0.5 s), the ego's recorded trajectory while it drove the chosen candidate (``ego.parquet``)
and which rank that was. Nothing here imports CommonRoad.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from dcpp_sumo.errors import InputError, located
from dcpp_sumo.run import folder as runs

HORIZON = 40.0
"""Seconds of traffic after the request written as dynamic obstacles (less when the recorded
window ends earlier; more when the driven execution lasts longer, up to :data:`MAX_HORIZON`)."""
MAX_HORIZON = 120.0
STATIC_HORIZON = 60.0
"""The goal's time window [s] of a static scene (no recorded traffic)."""
AFTER_EXECUTION = 3.0
"""Seconds kept after the driven execution ended [s]."""
_ROUND = re.compile(r"round (\d+)")
_CANDIDATE = re.compile(r"candidate (\d+)")
EXECUTION_END = ("resumed", "mrm", "deadlock", "handback_failed")


@dataclass(frozen=True)
class RequestScene:
    """One assistance request: where, when, what was offered and what was driven."""

    name: str
    net: Path
    additional: tuple[Path, ...]
    doc: dict  # the candidates JSON of the round
    time: float = 0.0  # [s] simulation time of the request
    horizon: float = 0.0  # [s] recorded traffic after it
    traffic: pd.DataFrame | None = None  # fcd rows: time, vehicle, x, y, yaw, speed, length, width
    ego: pd.DataFrame | None = None  # ego rows from the request to the end of the execution
    driven_rank: int | None = None
    execution: tuple[float, float] | None = None  # [s] executing → its end
    ego_speed: float = 0.0  # [m/s] at the request
    source: dict = field(default_factory=dict)  # where it comes from (run folder, round)


def _net_files(folder: Path) -> tuple[Path, tuple[Path, ...]]:
    """The net the run simulated (``sumo.sumocfg``) and the scenario's additional files."""
    config = folder / runs.SUMO_CONFIG
    try:
        root = ET.parse(config).getroot()
    except (OSError, ET.ParseError) as exc:
        raise InputError(located(config, None, f"unreadable: {exc}")) from exc
    net = root.find("./input/net-file")
    if net is None or not net.get("value"):
        raise InputError(located(config, "net-file", "missing"))
    scenario = runs.read_json(folder / runs.MANIFEST).get("scenario", {})
    extra = tuple(Path(p) for p in scenario.get("network", {}).get("additional", []))
    return (folder / net.get("value")).resolve(), extra


def _rounds(events: pd.DataFrame) -> list[dict]:
    """Per candidates round: request time, round number, driven rank and execution window."""
    out: list[dict] = []
    asked = None
    rows = list(events.itertuples(index=False))
    for i, ev in enumerate(rows):
        if ev.kind == "assistance_requested":
            asked = float(ev.time)
        elif ev.kind == "candidates_ready":
            m = _ROUND.search(str(ev.details))
            if m is None:
                continue
            entry = {"round": int(m.group(1)), "time": asked if asked is not None else ev.time}
            entry.update(_driven(rows[i + 1 :]))
            out.append(entry)
    return out


def _driven(rest: list) -> dict:
    """The rank executed after a round (before the next request), and its window."""
    rank, start = None, None
    for ev in rest:
        if ev.kind in ("assistance_requested", "candidates_ready", "invalid"):
            break
        if ev.kind == "executing":
            m = _CANDIDATE.search(str(ev.details))
            rank, start = (int(m.group(1)) if m else None), float(ev.time)
        elif start is not None and ev.kind in EXECUTION_END:
            return {"driven_rank": rank, "execution": (start, float(ev.time))}
    return {"driven_rank": rank, "execution": (start, start) if start is not None else None}


def run_scenes(folder: Path) -> list[RequestScene]:
    """Every candidates round of a finished run folder (empty when it never asked)."""
    folder = Path(folder)
    if not runs.is_complete(folder):
        raise InputError(located(folder, None, "not a complete run folder (no summary.json)"))
    rounds = _rounds(runs.read_events(folder))
    if not rounds:
        return []
    net, additional = _net_files(folder)
    fcd_path = folder / runs.FCD
    fcd = pd.read_parquet(fcd_path) if fcd_path.is_file() else None
    ego = runs.read_trajectory(folder)
    ego_id = runs.ego_id(folder)
    out = []
    for r in rounds:
        doc = runs.read_json(runs.candidates_path(folder, r["round"]))
        t0 = float(r["time"])
        end = t0 + HORIZON
        if r.get("execution"):
            end = max(end, r["execution"][1] + AFTER_EXECUTION)
        end = min(end, t0 + MAX_HORIZON)
        traffic = None
        if fcd is not None:
            traffic = fcd[(fcd.time >= t0) & (fcd.time <= end) & (fcd.vehicle != ego_id)]
            end = min(end, float(fcd.time.max())) if len(fcd) else end
        mine = ego[(ego.time >= t0) & (ego.time <= end)]
        speed = float(mine.speed.iloc[0]) if len(mine) else 0.0
        out.append(
            RequestScene(
                name=f"{folder.name}-round-{r['round']}",
                net=net,
                additional=additional,
                doc=doc,
                time=t0,
                horizon=max(end - t0, 0.0),
                traffic=traffic,
                ego=mine,
                driven_rank=r.get("driven_rank"),
                execution=r.get("execution"),
                ego_speed=speed,
                source={"run": str(folder), "round": r["round"]},
            )
        )
    return out


def folder_scenes(path: Path) -> list[RequestScene]:
    """The scenes of a run folder, a paired-runs folder or a sweep folder (``runs/*``)."""
    path = Path(path)
    if not path.is_dir():
        raise InputError(located(path, None, "not a folder"))
    if (path / runs.SUMMARY).is_file():
        return run_scenes(path)
    children = sorted(p for p in path.iterdir() if p.is_dir())
    if (path / "runs").is_dir():
        children = sorted(p for p in (path / "runs").iterdir() if p.is_dir())
    found = [p for p in children if (p / runs.SUMMARY).is_file()]
    if not found:
        raise InputError(located(path, None, "neither a run, paired-runs nor sweep folder"))
    return [scene for p in found for scene in run_scenes(p)]


def plan_scene(candidates_json: Path, net: Path, additional=()) -> RequestScene:
    """A static scene: the candidates JSON of ``dcpp-sumo plan`` on ``net``."""
    doc = runs.read_json(Path(candidates_json))
    if not doc.get("candidates"):
        raise InputError(located(candidates_json, "candidates", "none"))
    return RequestScene(
        name=Path(candidates_json).stem,
        net=Path(net),
        additional=tuple(Path(a) for a in additional),
        doc=doc,
        horizon=STATIC_HORIZON,
        source={"candidates": str(candidates_json)},
    )
