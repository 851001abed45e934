"""``dcpp-sumo demo``: the bundled two_way_single scenario from its net to its traffic-impact
report: the segment map (GeoJSON, Lanelet2, a picture of the nominal ODD), every strategy in
SUMO (paired runs), the operator's candidates where the simulated ego stopped, and the report
of the runs, with a short story on stdout (:func:`run_demo`)."""

from __future__ import annotations

import os
from pathlib import Path

from dcpp_sumo import __version__
from dcpp_sumo.errors import DcppError, InputError
from dcpp_sumo.events import EventKind
from dcpp_sumo.fileio import MARKER, Kind, write_marker
from dcpp_sumo.network.export import convert, network_info
from dcpp_sumo.terminal import modifications_text, paired_table

DEMO_SCENARIO = "two_way_single"
"""The bundled scenario of ``demo`` (:func:`dcpp_sumo.resources.scenario`): a car parked in the
only eastbound lane of a two-way street, where the drivers behind a waiting ego cannot pass."""
DEMO = Kind("demo", legacy=(("demo.json",),))
"""The demo's folder (each demo replaces the last one)."""

DEMO_STANDSTILL_GAP = 2.5
"""[m] between the ego's front and the obstacle in the demo's candidates picture when the
simulated ego never asked for assistance (SUMO's default minGap)."""


def _start(dcpp_run: Path):
    """Where the simulated ego stood when it asked for candidates (the first round): its
    front on its lane and its centre pose; None when it never asked."""
    from dcpp_sumo.dcpp import routing
    from dcpp_sumo.dcpp.planning import Pose
    from dcpp_sumo.run import folder as runs

    events = runs.read_event_timeline(dcpp_run)
    asked = next((e.time for e in events if e.kind == EventKind.CANDIDATES_READY), None)
    if asked is None:
        return None
    track = runs.read_trajectory(dcpp_run)
    row = track.iloc[(track["time"] - asked).abs().argmin()]
    return routing.Location(row["lane"], float(row["pos"])), Pose(row["x"], row["y"], row["yaw"])


def _candidates(segment_map, scenario, dcpp_run: Path):
    """FindPathCandidates for the demo scenario's own scene: its obstacles, its ego's vehicle
    type and ODD profile, the ego where the dcpp run stopped it; without the traffic around."""
    from dcpp_sumo.dcpp import candidates, drivable, routing

    profile = scenario.odd
    obstacles = [
        drivable.lane_obstacle(segment_map, o.lane, o.pos, o.length, o.width, o.kind)
        for o in scenario.obstacles
    ]
    first = scenario.obstacles[0]
    start = _start(dcpp_run)
    ego, pose = start or (
        routing.Location(first.lane, first.pos - first.length - DEMO_STANDSTILL_GAP),
        None,
    )
    lanes = routing.straight_ahead(segment_map, first.lane, first.pos + profile.target_distance)
    target = routing.target_past(segment_map, lanes, first.lane, first.pos, profile.target_distance)
    vehicle = scenario.ego.vtype.planning_vehicle()
    return candidates.find_path_candidates(
        segment_map, obstacles, profile, ego, target, vehicle=vehicle,
        seed=scenario.simulation.seed, start_pose=pose,
    )  # fmt: skip


def _report(out: Path) -> tuple[Path, str]:
    """The traffic-impact report of the demo's runs, its files in ``out`` beside the demo's
    own; (the path of report.html, the headline). Written once the runs are in place, so that
    the report names their folder as it stays."""
    from dcpp_sumo.report.document import build_report

    folder = build_report(out / "runs", out / "report", ("html", "md"))
    (folder / MARKER).unlink()  # the report's files become the demo's
    for item in sorted(folder.iterdir()):
        if (out / item.name).exists():
            raise DcppError(f"{out / item.name}: the report would replace a file of the demo")
        item.rename(out / item.name)
    folder.rmdir()
    write_marker(out, DEMO)  # it lists them too
    lines = (out / "report.md").read_text(encoding="utf-8").splitlines()
    headline = next(line for line in lines if line.strip() and not line.startswith("#"))
    return out / "report.html", headline


def run_demo(out: Path) -> int:
    """The demo into the folder ``out`` (replaced when it holds a demo; InputError when it
    holds anything else); the exit code: 0, or 3 when a run failed."""
    from dcpp_sumo import resources
    from dcpp_sumo.dcpp import candidates, odd
    from dcpp_sumo.fileio import atomic_dir, write_json
    from dcpp_sumo.network.segments import load_segment_map
    from dcpp_sumo.report.plotting import plot_candidates, plot_odd_map
    from dcpp_sumo.run.paired import run_paired
    from dcpp_sumo.study.scenario import load_scenario

    if out.exists() and not (out / "demo.json").exists():
        raise InputError(f"{out}: exists and is not a demo folder (choose another --out)")
    scenario = load_scenario(resources.scenario(DEMO_SCENARIO))
    network = scenario.network.net.parent.name
    segment_map = load_segment_map(scenario.network.net, scenario.network.additional)
    with atomic_dir(out, replace=True, kind=DEMO) as tmp:
        convert(segment_map, tmp, lanelet2=True, force=False)
        plot_odd_map(
            segment_map,
            odd.classify(segment_map, odd.NOMINAL),
            tmp / "nominal_odd.png",
            title=f"{network} — nominal ODD",
        )
        print(f"demo: simulating {DEMO_SCENARIO} with every strategy in SUMO ...", flush=True)
        paired = run_paired(
            scenario, tmp / "runs", ["dcpp-sumo", "demo"], workers=os.cpu_count() or 1
        )
        print("demo: the operator's candidates where the simulated ego stopped ...", flush=True)
        result = _candidates(segment_map, scenario, tmp / "runs" / "dcpp")
        write_json(tmp / "candidates.json", candidates.to_json(result))
        plot_candidates(
            segment_map,
            odd.classify(segment_map, scenario.odd),
            result,
            tmp / "candidates.png",
            title=f"{DEMO_SCENARIO} — the operator's candidates ({scenario.odd.name} ODD)",
        )
        write_json(
            tmp / "demo.json",
            {"command": "demo", "scenario": DEMO_SCENARIO, "network": network,
             "version": __version__},
        )  # fmt: skip
    print("demo: the traffic-impact report of the runs ...", flush=True)
    report, headline = _report(out)
    info = network_info(segment_map)
    print(
        f"demo: {network}: {info['segments']} segments "
        f"({info['by_attribute']['sidewalk']} sidewalk, "
        f"{info['by_attribute']['bus_stop']} bus stop, "
        f"{info['by_attribute']['parking']} parking), {info['opposite_lanes']} opposite lanes"
    )
    for c in result.candidates:
        mods = modifications_text(c.odd_modifications, "nominal ODD")
        star = " (recommended)" if c.recommended else ""
        length = c.cost_terms["length"]
        print(f"demo: candidate {c.rank}{star}: cost {c.cost:.1f}, {length:.1f} m, {mods}")
    print(f"demo: {scenario.description}")
    for line in paired_table(paired):
        print(f"demo: {line}")
    print(
        f"demo: wrote {out}/ (segments.geojson, lanelet2.osm, info.json, nominal_odd.png, "
        "candidates.json, candidates.png, runs/ with one run folder per strategy and "
        "paired.json, the report: report.html, report.md, PNGs, tables/)"
    )
    print(f"demo: report: {report}")
    print(f"demo: {headline}")
    failed = sum(1 for e in paired["strategies"].values() if e["status"] == "failed")
    return 3 if failed else 0
