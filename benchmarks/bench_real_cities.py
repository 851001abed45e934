"""DCPP across real cities: the bundled real-city placement sweeps, summed up per city and
overall as JSON lines.

Each sweep (``sweeps/hamburg_tavf_city.toml``, ``sweeps/doerpfeldstr_city.toml``,
``sweeps/bologna_pasubio_city.toml``) puts a double-parked car on 12 single-lane streets of a
real network in ``../shared/networks`` and runs baseline, wait and dcpp for each. The benchmark
runs them (resumable: finished runs in ``--out`` are kept) or reads finished sweep folders
(``--from``), and prints one ``real_cities`` line per city and one for all of them.

    python benchmarks/bench_real_cities.py [--out runs/real_cities] [--workers 2]
    python benchmarks/bench_real_cities.py --from runs/real_cities
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from dcpp_sumo.events import EventKind  # noqa: E402
from dcpp_sumo.run import folder as runs  # noqa: E402

CITIES = {
    "hamburg_tavf": "sweeps/hamburg_tavf_city.toml",
    "doerpfeldstr": "sweeps/doerpfeldstr_city.toml",
    "bologna_pasubio": "sweeps/bologna_pasubio_city.toml",
}
"""City → its sweep file (the sweep folder is named after the sweep: ``<city>_city``)."""
STANDING = 0.1
"""Speed [m/s] below which the ego stands."""


@dataclass
class CityRuns:
    """What the lines are made of, per city (and summed for all)."""

    runs: int = 0
    failed: int = 0
    asked: int = 0
    resolved: int = 0
    ego_collisions: int = 0
    stuck: int = 0
    statuses: Counter = field(default_factory=Counter)
    planning_ms: list[float] = field(default_factory=list)
    wait_diff: list[float] = field(default_factory=list)
    dcpp_diff: list[float] = field(default_factory=list)

    def add(self, other: CityRuns) -> None:
        for key in ("runs", "failed", "asked", "resolved", "ego_collisions", "stuck"):
            setattr(self, key, getattr(self, key) + getattr(other, key))
        self.statuses.update(other.statuses)
        for key in ("planning_ms", "wait_diff", "dcpp_diff"):
            getattr(self, key).extend(getattr(other, key))


def _p95(values: list[float]) -> float | None:
    if not values:
        return None
    return round(sorted(values)[min(len(values) - 1, int(0.95 * len(values)))], 1)


def _median(values: list[float]) -> float | None:
    return round(statistics.median(values), 2) if values else None


def _note(city: str, row, reason: str) -> None:
    lane = row.get("placement.lane", "")
    print(f"NOTE {city} {lane} {row['strategy']} {row['run_id']}: {reason}", file=sys.stderr)


def stuck_reason(folder: Path) -> str | None:
    """Why the ego of a dcpp run ended mid-manoeuvre: its last phase ``executing``, or it
    stands in an O+ area at the end (None when neither, or when it arrived)."""
    trajectory = runs.read_trajectory(folder)
    events = runs.read_event_timeline(folder)
    if trajectory.empty or any(e.kind == EventKind.ARRIVED for e in events):
        return None
    last = trajectory.iloc[-1]
    if last["phase"] == "executing":
        return f"last phase 'executing' at {last['time']:g} s on {last['lane']}"
    area = last["odd_parameter"] if isinstance(last["odd_parameter"], str) else ""
    if area and last["speed"] < STANDING:
        return f"stands on {area} ({last['lane']}) at {last['time']:g} s"
    return None


def planning_rounds(folder: Path, summary: dict) -> list[float]:
    """FindPathCandidates times [ms] of a run: each candidate round's ``timing_ms.total``; a
    run that planned without sending candidates (zero found) gives its ``ego.planning_ms``."""
    files = sorted((folder / runs.CANDIDATES).glob("round-*.json"))
    times = [runs.read_json(f)["timing_ms"]["total"] for f in files]
    planned = (summary.get("ego") or {}).get("planning_ms") or 0.0
    return times or ([planned] if planned > 0 else [])


def read_city(city: str, folder: Path) -> CityRuns:
    """The figures of one finished sweep folder (``runs.parquet`` and the run folders)."""
    import pandas as pd

    table = pd.read_parquet(folder / "runs.parquet")
    out = CityRuns()
    unique = table.drop_duplicates("run_id")
    out.runs = len(unique)
    for _, row in unique.iterrows():
        run = folder / "runs" / row["run_id"]
        if row["status"] == "failed":
            out.failed += 1
            _note(city, row, f"failed: {row['error']}")
            continue
        if row["strategy"] != "dcpp":
            continue
        summary = runs.read_summary(run)
        out.statuses[row["status"]] += 1
        events = runs.read_event_timeline(run)
        out.asked += any(e.kind == EventKind.ASSISTANCE_REQUESTED for e in events)
        out.resolved += row["status"] == "resolved"
        collisions = int(summary["traffic"].get("ego_collisions", 0))
        out.ego_collisions += collisions
        if collisions:
            _note(city, row, f"{collisions} ego collision(s)")
        why = stuck_reason(run)
        if why:
            out.stuck += 1
            _note(city, row, f"stuck mid-manoeuvre: {why}")
        out.planning_ms += planning_rounds(run, summary)
    column = "vs_baseline.time_loss_diff_s"
    if column in table:
        for strategy, values in (("wait", out.wait_diff), ("dcpp", out.dcpp_diff)):
            values += table.loc[table["strategy"] == strategy, column].dropna().tolist()
    return out


def line(city: str, c: CityRuns) -> dict:
    return {
        "bench": "real_cities",
        "city": city,
        "runs": c.runs,
        "failed_runs": c.failed,
        "blockages_asked": c.asked,
        "resolved": c.resolved,
        "resolved_share": round(c.resolved / c.asked, 3) if c.asked else None,
        "dcpp_statuses": dict(sorted(c.statuses.items())),
        "ego_collisions": c.ego_collisions,
        "stuck_mid_manoeuvre": c.stuck,
        "planning_rounds": len(c.planning_ms),
        "planning_ms_p95": _p95(c.planning_ms),
        "wait_vs_baseline_s": _median(c.wait_diff),
        "dcpp_vs_baseline_s": _median(c.dcpp_diff),
    }


def run_city(city: str, out: Path, workers: int) -> Path:
    """Run (or resume) the city's sweep into ``out/<sweep name>``; its folder."""
    from dcpp_sumo.sweep import execute, spec

    sweep = spec.load_sweep(ROOT / CITIES[city])
    folder = out / sweep.name
    print(f"{city}: sweep {sweep.name} into {folder}", file=sys.stderr, flush=True)
    outcome = execute.run_sweep(sweep, folder, workers=workers)
    if outcome.interrupted:
        raise KeyboardInterrupt
    return folder


def sweep_folder(base: Path, city: str) -> Path | None:
    """A finished sweep folder of ``city`` under ``base`` (``base`` itself, or its
    ``<city>_city`` child), or None."""
    for folder in (base / f"{city}_city", base):
        marker = folder / "sweep.json"
        if marker.is_file() and runs.read_json(marker).get("name") == f"{city}_city":
            return folder if (folder / "runs.parquet").is_file() else None
    return None


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--out",
        type=Path,
        default=ROOT / "runs" / "real_cities",
        help="folder for the sweep folders (default runs/real_cities; resumable)",
    )
    ap.add_argument(
        "--from",
        dest="from_",
        type=Path,
        metavar="DIR",
        help="read finished sweep folders from DIR instead of running the sweeps",
    )
    ap.add_argument("--workers", type=int, default=2, help="runs at the same time (default 2)")
    ap.add_argument(
        "--only", nargs="+", choices=list(CITIES), metavar="CITY", help="only these cities"
    )
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    cities = args.only or list(CITIES)
    total, code = CityRuns(), 0
    for city in cities:
        if args.from_ is not None:
            folder = sweep_folder(args.from_, city)
            if folder is None:
                print(f"{city}: no finished sweep folder in {args.from_}", file=sys.stderr)
                code = 2
                continue
        else:
            folder = run_city(city, args.out, args.workers)
        figures = read_city(city, folder)
        code = code or int(figures.failed > 0)
        total.add(figures)
        print(json.dumps(line(city, figures)), flush=True)
    if len(cities) > 1:
        print(json.dumps(line("all", total)), flush=True)
    return code


if __name__ == "__main__":
    from dcpp_sumo.errors import DcppError

    try:
        sys.exit(main())
    except DcppError as exc:  # a missing network or sweep file, a malformed folder
        print(f"bench_real_cities: {exc}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        sys.exit(130)
