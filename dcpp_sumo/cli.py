"""The ``dcpp-sumo`` command line: argv, logging set-up, errors → exit codes; nothing else.

Exit codes: 0 ok, 2 bad input (one line on stderr, no traceback), 1 internal error.
"""

from __future__ import annotations

import argparse
import contextlib
import errno
import functools
import json
import logging
import math
import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from dcpp_sumo import __version__
from dcpp_sumo.dcpp import vehicle_defaults as vd
from dcpp_sumo.errors import DcppError, InputError
from dcpp_sumo.study import strategies as registry
from dcpp_sumo.terminal import RunProgress, modifications_text, paired_table, rows_table

log = logging.getLogger("dcpp_sumo")

MIN_RESOLUTION, MAX_RESOLUTION = 0.05, 1.0
"""Occupancy grid cell sizes ``plan --resolution`` accepts [m]."""
MAX_SEED = 2**32 - 1


def _bbox(text: str) -> tuple[float, float, float, float]:
    try:
        x0, y0, x1, y1 = (float(v) for v in text.split(","))
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected x0,y0,x1,y1 in metres, got {text!r}") from exc
    if not all(math.isfinite(v) for v in (x0, y0, x1, y1)):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    if x1 <= x0 or y1 <= y0:
        raise argparse.ArgumentTypeError(f"empty box {text!r} (need x0 < x1 and y0 < y1)")
    return x0, y0, x1, y1


def _add_net_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("net", type=Path, help="SUMO network (.net.xml or .net.xml.gz)")
    p.add_argument(
        "--additional",
        "-a",
        type=Path,
        nargs="+",
        default=[],
        metavar="FILE",
        help="additional files with parkingArea, busStop and poly elements",
    )
    p.add_argument(
        "--off-road-width",
        type=float,
        default=2.0,
        metavar="M",
        help="width of the off-road strips along roads [m] (0: none; default 2)",
    )


def _add_scene_args(p: argparse.ArgumentParser, net_required: bool = True) -> None:
    """--net, --additional, --off-road-width and --odd of the planning commands."""
    p.add_argument("--net", type=Path, required=net_required, help="SUMO network")
    p.add_argument(
        "--additional",
        "-a",
        type=Path,
        nargs="+",
        default=[],
        metavar="FILE",
        help="additional files (parkingArea, busStop, poly)",
    )
    p.add_argument(
        "--off-road-width",
        type=float,
        default=2.0,
        metavar="M",
        help="width of the off-road strips [m] (default 2)",
    )
    p.add_argument("--odd", type=Path, required=True, metavar="PROFILE", help="ODD profile (TOML)")


def _load(args: argparse.Namespace):
    from dcpp_sumo.network.segments import load_segment_map

    if not 0 <= args.off_road_width < math.inf:  # also rejects nan
        raise InputError(f"--off-road-width: must be a number >= 0, got {args.off_road_width:g}")
    return load_segment_map(args.net, args.additional, off_road_width=args.off_road_width)


def cmd_info(args: argparse.Namespace) -> int:
    from dcpp_sumo.network.export import network_info

    info = network_info(_load(args))
    if args.json:
        print(json.dumps(info, indent=2))
    else:
        print(f"{info['net']}: {info['segments']} segments, {info['skipped']} skipped")
        for key in ("by_kind", "by_attribute"):
            print("  " + ", ".join(f"{k} {v}" for k, v in info[key].items() if v))
        print(
            f"  solid line sides {info['solid_line_sides']}, "
            f"opposite lanes {info['opposite_lanes']}, projected {info['projected']}"
        )
    return 0


def _inputs(args: argparse.Namespace) -> list[Path]:
    """The files a network or planning command reads (``--force`` never replaces them)."""
    given = [getattr(args, "net", None), getattr(args, "odd", None)]
    return [p for p in (*given, *getattr(args, "additional", [])) if p is not None]


def cmd_convert(args: argparse.Namespace) -> int:
    from dcpp_sumo.fileio import check_out_folder
    from dcpp_sumo.network.export import convert

    check_out_folder(args.output, "-o", whole=False)
    for path in convert(_load(args), args.output, args.lanelet2, args.force):
        print(path)
    return 0


def odd_classes(segment_map, profile_path: Path | None) -> dict[str, str]:
    """Segment id → nominal/extended/outside under a profile (the nominal ODD when None)."""
    from dcpp_sumo.dcpp import odd

    profile = odd.load_profile(profile_path) if profile_path else odd.NOMINAL
    return odd.classify(segment_map, profile)


def cmd_plot(args: argparse.Namespace) -> int:
    from dcpp_sumo.fileio import check_writable
    from dcpp_sumo.report.plotting import plot_odd_map

    check_writable(args.out, args.force, _inputs(args))
    segment_map = _load(args)
    classes = odd_classes(segment_map, args.odd)
    title = f"{args.net.name}" + (
        f" — ODD profile {args.odd.stem}" if args.odd else " — nominal ODD"
    )
    print(plot_odd_map(segment_map, classes, args.out, bbox=args.bbox, title=title))
    return 0


_NUMBER = re.compile(r"^-?\d+(\.\d*)?$")  # float() would take "12_0", a lane id


def _split_numbers(text: str, most: int) -> tuple[str, list[float]]:
    """Split up to ``most`` trailing ``:NUMBER`` parts off ``text`` (lane ids may hold ':')."""
    parts = text.split(":")
    numbers: list[float] = []
    while len(parts) > 1 and len(numbers) < most and _NUMBER.match(parts[-1]):
        numbers.insert(0, float(parts.pop()))
    return ":".join(parts), numbers


def _obstacle_box(text: str, with_width: bool = True) -> tuple[str, float, float, float | None]:
    """``LANE:POS[:LENGTH[:WIDTH]]`` → (lane, front position [m], length [m], width [m]).

    Length 5 m when omitted; width None (the lane's width less 0.4 m, at most 2 m). Without
    ``with_width`` only ``LANE:POS[:LENGTH]`` is accepted.
    """
    form = "LANE:POS[:LENGTH[:WIDTH]]" if with_width else "LANE:POS[:LENGTH]"
    lane, numbers = _split_numbers(text, 3 if with_width else 2)
    if not numbers or not lane:
        raise InputError(f"--obstacle {text!r}: expected {form}")
    length = numbers[1] if len(numbers) >= 2 else 5.0
    width = numbers[2] if len(numbers) == 3 else None
    if length <= 0 or (width is not None and width <= 0):
        raise InputError(f"--obstacle {text!r}: length and width must be > 0 m")
    return lane, numbers[0], length, width


def _obstacle_spec(text: str) -> tuple[str, float, float]:
    """``LANE:POS[:LENGTH]`` → (lane, front position [m], length [m], default 5)."""
    lane, pos, length, _ = _obstacle_box(text, with_width=False)
    return lane, pos, length


def _obstacles(segment_map, specs: Sequence[str], with_width: bool) -> list:
    from dcpp_sumo.dcpp import drivable

    obstacles = []
    for spec in specs:
        lane, pos, length, width = _obstacle_box(spec, with_width)
        obstacles.append(drivable.lane_obstacle(segment_map, lane, pos, length, width))
    return obstacles


def _target_past_obstacle(segment_map, spec: str, distance: float):
    """``distance`` [m] past the front of obstacle ``spec``, straight ahead from its lane."""
    from dcpp_sumo.dcpp import routing

    lane, pos, _, _ = _obstacle_box(spec)
    ahead = routing.straight_ahead(segment_map, lane, pos + distance + 1.0)
    return routing.target_past(segment_map, ahead, lane, pos, distance)


def cmd_routes(args: argparse.Namespace) -> int:
    import time

    from dcpp_sumo.dcpp import drivable, odd, routing

    t0 = time.perf_counter()
    segment_map = _load(args)
    profile = odd.load_profile(args.odd)
    timing: dict[str, float] = {}

    def lap(name: str, since: float) -> float:
        now = time.perf_counter()
        timing[name] = round((now - since) * 1000.0, 3)
        return now

    t1 = lap("load", t0)
    obstacles = _obstacles(segment_map, args.obstacle, with_width=False)
    overlay = drivable.update_map(segment_map, obstacles)
    t2 = lap("map_update", t1)
    area = drivable.calculate_drivable_area(segment_map, overlay, profile)
    t3 = lap("drivable_area", t2)
    start = _resolve(segment_map, args.from_, "--from", 0.0)
    if args.to:
        target = _resolve(segment_map, args.to, "--to", None)
    elif args.obstacle:
        target = _target_past_obstacle(segment_map, args.obstacle[0], profile.target_distance)
    else:
        raise InputError("--to: required without --obstacle")
    search = routing.route_search(area, start, target, k=args.k)
    routes = list(search.routes)
    lap("phase1", t3)
    timing["total"] = round((time.perf_counter() - t1) * 1000.0, 3)
    result = {
        "net": str(args.net),
        "profile": profile.name,
        "start": {"segment": start.segment, "pos": start.pos},
        "target": {"segment": target.segment, "pos": target.pos},
        "obstacles": [
            {"polygon": [[round(x, 3), round(y, 3)] for x, y in o.polygon.exterior.coords]}
            for o in obstacles
        ],
        "routes": routing.routes_to_json(routes),
        "search": {"nodes": len(search.graph)},
        "timing_ms": timing,
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for r in result["routes"]:
            mods = modifications_text(r["odd_modifications"], "")
            print(
                f"{r['rank']}. cost {r['cost']:.1f}  {r['distance_m']:.0f} m  "
                f"{' → '.join(r['segments'])}  [{mods or 'nominal'}]"
            )
    return 0


def _resolve(segment_map, text: str, option: str, default_pos: float | None):
    from dcpp_sumo.dcpp.routing import Location

    lane, numbers = _split_numbers(text, 1)
    pos = numbers[0] if numbers else None
    if lane not in segment_map.segments:
        raise InputError(f"{option} {text!r}: {lane!r} is not a segment of {segment_map.source}")
    length = segment_map[lane].length
    pos = (length if default_pos is None else default_pos) if pos is None else pos
    if not 0.0 <= pos <= length + 1e-6:
        raise InputError(f"{option} {text!r}: position {pos:g} m outside 0..{length:g} m")
    return Location(lane, pos)


def _positive(option: str, value: float) -> float:
    if not 0.0 < value < math.inf:  # also rejects nan
        raise InputError(f"{option}: must be a number > 0, got {value:g}")
    return value


def cmd_plan(args: argparse.Namespace) -> int:
    """FindPathCandidates on the static map: candidates JSON, a table, optionally a PNG."""
    import time

    from dcpp_sumo.dcpp import candidates, odd, planning
    from dcpp_sumo.fileio import check_writable, write_json
    from dcpp_sumo.report.plotting import plot_candidates

    vehicle = planning.Vehicle(
        _positive("--vehicle-length", args.vehicle_length),
        _positive("--vehicle-width", args.vehicle_width),
        _positive("--min-turning-radius", args.min_turning_radius),
    )
    if not MIN_RESOLUTION <= args.resolution <= MAX_RESOLUTION:
        raise InputError(
            f"--resolution: must be in {MIN_RESOLUTION:g}..{MAX_RESOLUTION:g} m, "
            f"got {args.resolution:g}"
        )
    if args.k is not None and args.k < 1:
        raise InputError(f"--k: must be >= 1, got {args.k}")
    if not 1 <= args.seed <= MAX_SEED:  # OMPL replaces 0 by 1 (with a warning)
        raise InputError(f"--seed: must be in 1..{MAX_SEED}, got {args.seed}")
    if args.target_distance is not None:
        _positive("--target-distance", args.target_distance)
    if args.png is not None and args.png.resolve() == args.out.resolve():
        raise InputError(f"--png {args.png}: the same file as --out")
    _check_plan_source(args)
    if args.commonroad is None and not _split_numbers(args.ego, 1)[1]:
        raise InputError(f"--ego {args.ego!r}: expected LANE:POS (the front bumper)")
    for spec in args.obstacle or ():  # malformed specs fail before the net is read
        _obstacle_box(spec)
    check_writable(args.out, args.force, _inputs(args))
    if args.png is not None:
        check_writable(args.png, args.force, _inputs(args))

    t0 = time.perf_counter()
    start = None
    if args.commonroad is not None:
        segment_map, obstacles, start, ego, target = _commonroad_request(args, vehicle)
    else:
        segment_map = _load(args)
    profile = odd.load_profile(args.odd)
    load_ms = (time.perf_counter() - t0) * 1000.0
    if args.commonroad is None:
        ego = _resolve(segment_map, args.ego, "--ego", None)
        obstacles = _obstacles(segment_map, args.obstacle, with_width=True)
        if args.target:
            target = _resolve(segment_map, args.target, "--target", None)
        else:
            distance = args.target_distance or profile.target_distance
            target = _target_past_obstacle(segment_map, args.obstacle[0], distance)
    result = candidates.find_path_candidates(
        segment_map,
        obstacles,
        profile,
        ego,
        target,
        vehicle=vehicle,
        k=args.k,
        seed=args.seed,
        resolution=args.resolution,
        start_pose=start,
    )
    write_json(args.out, candidates.to_json(result))
    t1 = time.perf_counter()
    if args.png is not None:
        scene_file = args.commonroad or args.net
        title = (
            f"{scene_file.parent.name}/{scene_file.name} — {profile.name}: "
            f"ego {ego.segment}:{ego.pos:g} → {target.segment}:{target.pos:g}"
        )
        plot_candidates(
            segment_map, odd.classify(segment_map, profile), result, args.png, title=title
        )
    plot_ms = (time.perf_counter() - t1) * 1000.0

    print(f"{'rank':>5}  {'cost':>7}  {'length':>8}  ODD modifications")
    for c in result.candidates:
        mods = modifications_text(c.odd_modifications, "nominal")
        mark = "*" if c.recommended else " "
        print(f"{mark}{c.rank:>4}  {c.cost:>7.1f}  {c.cost_terms['length']:>6.1f} m  {mods}")
    t = result.timing_ms
    print(
        f"* recommended. {len(result.candidates)} candidate(s) from {ego.segment}:{ego.pos:g} "
        f"to {target.segment}:{target.pos:g}, seed {args.seed}"
    )
    print(
        f"timing: load {load_ms:.0f} ms, map update {t['map_update']:.0f} ms, "
        f"phase I {t['phase1']:.0f} ms, phase II {t['phase2']:.0f} ms"
        + (f", picture {plot_ms:.0f} ms" if args.png is not None else "")
    )
    print(args.out)
    if args.png is not None:
        print(args.png)
    return 0


# --- CommonRoad (the optional extra): export commonroad, plan --commonroad ------------------


def _check_plan_source(args: argparse.Namespace) -> None:
    """``plan`` takes either --net, --ego and --obstacle, or --commonroad."""
    if args.commonroad is not None:
        given = {"--net": args.net, "--ego": args.ego, "--obstacle": args.obstacle,
                 "--target": args.target}  # fmt: skip
        for option, value in given.items():
            if value:
                raise InputError(f"{option}: not with --commonroad (the scenario gives it)")
        return
    missing = [o for o, v in (("--net", args.net), ("--ego", args.ego),
                              ("--obstacle", args.obstacle)) if not v]  # fmt: skip
    if missing:
        raise InputError(f"{', '.join(missing)}: required (or --commonroad SCENARIO)")


def _commonroad_request(args: argparse.Namespace, vehicle):
    from dcpp_sumo.commonroad.commands import plan_request

    r = plan_request(args.commonroad, vehicle.length)
    return r.segment_map, list(r.obstacles), r.start, r.ego, r.target


def cmd_export_commonroad(args: argparse.Namespace) -> int:
    from dcpp_sumo.commonroad.commands import export

    written = export(args.source, args.out, args.net, args.additional, args.force)
    for w in written:
        driven = w.meta["driven_rank"]
        print(f"{w.scenario}: {len(w.meta['candidates'])} candidate(s)"
              + (f", driven: {driven}" if driven else ""))  # fmt: skip
    print(f"{len(written)} scenario(s) in {args.out}")
    return 0


def _add_commonroad_parsers(sub) -> None:
    export = sub.add_parser("export", help="export scenes for other tools: commonroad")
    esub = export.add_subparsers(dest="export_command", required=True, metavar="FORMAT")
    cr = esub.add_parser(
        "commonroad", help="one CommonRoad scenario per assistance request (docs/commonroad.md)"
    )
    cr.add_argument("source", type=Path, metavar="RUN_OR_SWEEP_DIR",
                    help="a run, paired-runs or sweep folder, or a candidates JSON of "
                    "`plan` (with --net)")  # fmt: skip
    cr.add_argument("--out", type=Path, required=True, help="folder to write")
    cr.add_argument("--net", type=Path, help="the SUMO network of a candidates JSON")
    cr.add_argument("--additional", "-a", type=Path, nargs="+", default=[], metavar="FILE",
                    help="additional files of that network")  # fmt: skip
    cr.add_argument("--force", action="store_true", help="replace an existing --out")
    cr.set_defaults(func=cmd_export_commonroad)


def cmd_demo(args: argparse.Namespace) -> int:
    from dcpp_sumo.demo import run_demo
    from dcpp_sumo.fileio import check_out_folder

    check_out_folder(args.out, "--out")
    return run_demo(args.out)


def cmd_prepare(args: argparse.Namespace) -> int:
    from dcpp_sumo.fileio import check_writable
    from dcpp_sumo.network.prepare import prepare_net

    check_writable(args.output, args.force, _inputs(args))
    print(prepare_net(args.net, args.output))
    return 0


def _scenario_for_run(args: argparse.Namespace):
    from dcpp_sumo.study.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    strategies = args.strategy or None
    return scenario.with_overrides(seed=args.seed, strategies=strategies)


def cmd_run(args: argparse.Namespace) -> int:
    from dcpp_sumo.fileio import check_out_folder
    from dcpp_sumo.run.paired import run_paired
    from dcpp_sumo.run.process import clear_cancelled, run_isolated

    clear_cancelled()  # a new command: an earlier Ctrl-C is over

    scenario = _scenario_for_run(args)
    shown = RunProgress(scenario.simulation.end)
    out: Path = args.out
    check_out_folder(out, "--out")
    if out.exists() and not args.force:
        raise InputError(f"{out}: exists already (choose another --out or use --force)")
    command = ["dcpp-sumo", *sys.argv[1:]]
    strategies = scenario.simulation.strategies
    if len(strategies) == 1:
        watch = functools.partial(shown.watch, strategies[0])
        summary = run_isolated(scenario, strategies[0], out, command, replace=args.force,
                                      watch=watch)  # fmt: skip
        shown.done(strategies[0])
        print(f"run: {strategies[0]}: {summary['status']}" + (
            f" ({summary['error']})" if summary["status"] == "failed" else ""))  # fmt: skip
        if summary["status"] == "failed":
            return _report_failed(out, _kept(out))
        print(f"run: wrote {out}/")
        return 0

    def progress(strategy: str, summary: dict) -> None:
        shown.done(strategy)
        print(f"run: {strategy}: {summary['status']}", flush=True)

    paired = run_paired(scenario, out, command, workers=args.workers,
                               replace=args.force, progress=progress,
                               watch=shown.watch)  # fmt: skip
    for line in paired_table(paired):
        print(line)
    failed = sum(1 for e in paired["strategies"].values() if e["status"] == "failed")
    if failed:
        return _report_failed(out, _kept(out))
    print(f"run: wrote {out}/ ({', '.join(strategies)}, paired.json)")
    return 0


FAILED_RUN_EXIT = 3
"""``run`` exits with this when a run failed (its summary.json has status "failed")."""


def _kept(out: Path) -> bool:
    """True when ``out`` still holds a complete run (the failed one went beside it)."""
    from dcpp_sumo.run import folder as runs

    return runs.run_ok(out)


def _report_failed(out: Path, kept: bool) -> int:
    """One line on stderr on where a failed run went: ``out``, or ``<out>.failed`` beside the
    complete run ``out`` held (``kept``: --force never replaces a complete run with a failed
    one)."""
    if kept:
        print(f"dcpp-sumo: {out}: the run failed; the complete run there is kept, the failed "
              f"one is in {out.with_name(out.name + '.failed')}/", file=sys.stderr)  # fmt: skip
    else:
        print(f"dcpp-sumo: {out}: the run failed (status \"failed\" in its summary.json)",
              file=sys.stderr)  # fmt: skip
    return FAILED_RUN_EXIT


def cmd_console(args: argparse.Namespace) -> int:
    from dcpp_sumo.fileio import check_out_folder

    try:
        from dcpp_sumo.console import cli as console_cli
    except ImportError as exc:  # the web stack is an optional extra
        raise InputError(f"console: needs the console extra ({exc.name} is missing): "
                         'pip install "dcpp-sumo[console]"') from None  # fmt: skip
    if args.out is not None:  # (a study's default: the study file's out)
        check_out_folder(args.out, "--out")
    return console_cli.main(args, ["dcpp-sumo", *sys.argv[1:]])


FAILED_RUNS_EXIT = 100
"""``sweep`` exits with this plus the number of failed runs (capped at 255)."""
DRY_RUN_ROWS = 10


def cmd_sweep(args: argparse.Namespace) -> int:
    from dcpp_sumo.fileio import check_out_folder
    from dcpp_sumo.sweep import execute, spec

    sweep = spec.load_sweep(args.sweep, args.replicates)
    if args.dry_run:
        specs = spec.expand(sweep)
        unique = spec.unique_runs(specs)
        shared = len(specs) - len(unique)
        print(f"sweep: {sweep.name}: {len(specs)} runs ({len(unique)} to simulate, {shared} "
              f"shared), strategies {', '.join(sweep.strategies)}")  # fmt: skip
        for line in rows_table(list(spec.iter_rows(sweep, specs[:DRY_RUN_ROWS]))):
            print(line)
        if len(specs) > DRY_RUN_ROWS:
            print(f"... and {len(specs) - DRY_RUN_ROWS} more")
        return 0
    if args.out is None:
        raise InputError(f"{args.sweep}: --out is required unless --dry-run")
    check_out_folder(args.out, "--out", whole=False)
    outcome = execute.run_sweep(
        sweep, args.out, backend=args.backend, workers=args.workers,
        ray_address=args.ray_address, force=args.force, retry_failed=args.retry_failed,
        command=["dcpp-sumo", *sys.argv[1:]],
    )  # fmt: skip
    counts = dict(sorted(outcome.statuses.items()))
    print(f"sweep: {sweep.name}: {sum(counts.values())} run(s) simulated, {outcome.skipped} "
          "complete already")  # fmt: skip
    for status, count in counts.items():
        print(f"  {status:<22} {count}")
    if outcome.interrupted:
        print("sweep: interrupted: run the same command again to finish", file=sys.stderr)
        return 130
    print(f"sweep: wrote {outcome.table}")
    if outcome.failed:
        print(f"sweep: {outcome.failed} run(s) failed (status \"failed\" in their summary.json)",
              file=sys.stderr)  # fmt: skip
        return min(FAILED_RUNS_EXIT + outcome.failed, 255)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from dcpp_sumo.fileio import check_out_folder, recover, recover_within
    from dcpp_sumo.report.document import build_report
    from dcpp_sumo.sweep.execute import RUNS_DIR

    formats = [f.strip() for f in args.format.split(",") if f.strip()]
    check_out_folder(args.out, "--out")
    recover(args.runs)  # a writer of the runs killed while it swapped them in
    recover_within(args.runs / RUNS_DIR)
    out = build_report(args.runs, args.out, formats, args.baseline, args.force,
                       args.near_radius, args.ci_half_width)  # fmt: skip
    written = [name for name, f in (("report.html", "html"), ("report.md", "md")) if f in formats]
    print(f"report: wrote {out}/ ({', '.join(written)}, PNGs, tables/*.csv and .parquet)")
    return 0


def cmd_operator_fit(args: argparse.Namespace) -> int:
    from dcpp_sumo.report.operator_fit import fit_operator, output_names

    report = fit_operator(args.runs, args.out, force=args.force)
    rt, choice = report["response_time"], report["choice"]
    print(f"operator fit: {rt['n']} decisions in {len(report['runs'])} run(s) "
          f"({len(report['practice_runs_left_out'])} practice left out): lognormal median "
          f"{rt['median']:.2f} s, sigma {rt['sigma']:.3f}; policy {choice['policy']}")  # fmt: skip
    extra = ", ".join(output_names(args.out).values())
    print(f"operator fit: wrote {args.out} ({extra} beside it)")
    return 0


def version_text() -> str:
    """``--version``: ours, the libsumo of the co-simulation and the ``sumo`` binary whose
    installation runs netconvert, duarouter and randomTrips."""
    import subprocess
    from importlib import metadata

    from dcpp_sumo.errors import ToolError
    from dcpp_sumo.network.netconvert import sumo_binary

    lines = [f"dcpp-sumo {__version__}"]
    try:
        lines.append(f"libsumo {metadata.version('libsumo')} (the co-simulation)")
    except metadata.PackageNotFoundError:
        lines.append("libsumo: not installed")
    try:
        sumo = sumo_binary("sumo")
        proc = subprocess.run([sumo, "--version"], capture_output=True, text=True, timeout=60)
        first = (proc.stdout.splitlines() or ["?"])[0]
        lines.append(f"sumo {first.split()[-1]} ({sumo})")
    except (ToolError, OSError, subprocess.SubprocessError) as exc:
        lines.append(f"sumo: {exc}")
    return "\n".join(lines)


class _Version(argparse.Action):
    """``--version``, which runs ``sumo --version`` only when asked."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every sub-command."""
    parser = argparse.ArgumentParser(
        prog="dcpp-sumo",
        description="Dynamic Collaborative Path Planning for remote assistance, in SUMO.",
    )
    parser.add_argument(
        "--version", action=_Version, help="show our version and the SUMO in use, and exit"
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    parser.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    demo = sub.add_parser(
        "demo",
        help="the bundled two_way_single scenario: network, candidates, the strategies in "
        "SUMO and their traffic-impact report",
    )
    demo.add_argument(
        "--out", type=Path, default=Path("runs/demo"), help="output folder (default runs/demo)"
    )
    demo.set_defaults(func=cmd_demo)

    run = sub.add_parser(
        "run", help="simulate a scenario in SUMO: one strategy, or all of them paired"
    )
    run.add_argument("scenario", type=Path, help="scenario file (TOML, docs/scenario.md)")
    run.add_argument("--out", type=Path, required=True, help="run folder to write (runs/NAME)")
    run.add_argument(
        "--strategy",
        action="append",
        metavar="S",
        help=f"{', '.join(registry.names())}; repeatable (default: the scenario's "
        "simulation.strategies). Several strategies: one subfolder each and paired.json",
    )
    run.add_argument("--seed", type=int, help="override simulation.seed")
    run.add_argument(
        "--workers",
        type=int,
        default=os.cpu_count() or 1,
        help="strategies simulated at once (default: the CPU count)",
    )
    run.add_argument("--force", action="store_true", help="replace an existing run folder")
    run.set_defaults(func=cmd_run)

    console = sub.add_parser(
        "console", help="people in the loop: a live run answered in the browser (docs/console.md)"
    )
    console.add_argument("scenario", type=Path, nargs="?",
                         help="scenario file (TOML; default: the bundled demo scene)")  # fmt: skip
    console.add_argument("--out", type=Path, help="run folder to write (runs/NAME); with "
                         "--study the study's folder (default: the study file's out)")  # fmt: skip
    console.add_argument("--strategy", default="dcpp", help="the strategy (default dcpp)")
    console.add_argument("--host", default="127.0.0.1",
                         help="address to serve on (default 127.0.0.1: this machine)")  # fmt: skip
    console.add_argument("--port", type=int, default=0, help="port (default: a free one)")
    console.add_argument("--speed", type=float, default=1.0, metavar="F",
                         help="simulated seconds per wall-clock second while a request is "
                         "pending or executed (default 1: real time)")  # fmt: skip
    console.add_argument("--no-fast-forward", action="store_true",
                         help="keep the pace also while nobody needs help")  # fmt: skip
    console.add_argument("--seat", default="operator",
                         help="the seat's name when the scenario names none "
                         "(default operator)")  # fmt: skip
    console.add_argument("--study", type=Path, metavar="STUDY.toml",
                         help="play a study's scenarios for one participant "
                         "(docs/console.md)")  # fmt: skip
    console.add_argument("--participant", metavar="ID", help="the participant (with --study)")
    console.set_defaults(func=cmd_console)

    sweep = sub.add_parser("sweep", help="run a sweep of scenarios: parallel, resumable, Ray")
    sweep.add_argument("sweep", type=Path, help="sweep file (TOML, docs/sweep.md)")
    sweep.add_argument("--out", type=Path, help="sweep folder to write (runs/NAME)")
    sweep.add_argument(
        "--workers", type=int, default=os.cpu_count() or 1, help="runs at once (default: CPUs)"
    )
    sweep.add_argument("--backend", default="local", help="local (default) or ray")
    sweep.add_argument("--ray-address", metavar="ADDR", help="a Ray cluster (HOST:PORT)")
    sweep.add_argument(
        "--dry-run", action="store_true", help="print the expanded run list and exit"
    )
    sweep.add_argument(
        "--force", action="store_true", help="take over a folder holding a different sweep"
    )
    sweep.add_argument(
        "--retry-failed", action="store_true", help="run failed runs again (else they count)"
    )
    sweep.add_argument("--replicates", type=int, metavar="N",
                       help="seeds per case (replaces the sweep file's replicates)")  # fmt: skip
    sweep.set_defaults(func=cmd_sweep)

    report = sub.add_parser("report", help="traffic-impact report of a run, paired or sweep folder")
    report.add_argument(
        "runs", type=Path, help="a run folder, a paired-run folder or a sweep folder"
    )
    report.add_argument("--out", type=Path, required=True, help="report folder (analysis/NAME)")
    report.add_argument("--format", default="html,md", help="html, md or both (default html,md)")
    report.add_argument("--baseline", default="baseline", help="the strategy compared with")
    report.add_argument("--force", action="store_true", help="replace an existing report folder")
    report.add_argument("--near-radius", type=float, default=100.0, metavar="M",
                        help="a vehicle is near when its route passes this close to the "
                        "obstacle [m] (default 100)")  # fmt: skip
    report.add_argument("--ci-half-width", type=float, default=100.0, metavar="S",
                        help="runs needed for a 95 %% CI this wide either side [s] "
                        "(default 100)")  # fmt: skip
    report.set_defaults(func=cmd_report)

    operator = sub.add_parser("operator", help="operator models: fit one to people's decisions")
    osub = operator.add_subparsers(dest="operator_command", required=True, metavar="ACTION")
    fit = osub.add_parser("fit", help="an [operator] table fitted to the human decisions of runs")
    fit.add_argument("runs", type=Path, nargs="+", metavar="RUN_DIR",
                     help="run folders, or folders of runs (a study's output)")  # fmt: skip
    fit.add_argument("--out", type=Path, required=True, help="the operator table to write (TOML)")
    fit.add_argument("--force", action="store_true", help="replace existing output files")
    fit.set_defaults(func=cmd_operator_fit)

    network = sub.add_parser(
        "network", help="SUMO network → segment map: info, convert, plot, prepare"
    )
    nsub = network.add_subparsers(dest="network_command", required=True, metavar="ACTION")

    info = nsub.add_parser("info", help="count segments by kind and attribute")
    _add_net_args(info)
    info.add_argument("--json", action="store_true", help="print a JSON object")
    info.set_defaults(func=cmd_info)

    conv = nsub.add_parser("convert", help="write segments.geojson (and a Lanelet2 .osm map)")
    _add_net_args(conv)
    conv.add_argument(
        "-o", "--output", type=Path, required=True, metavar="DIR", help="output folder"
    )
    conv.add_argument("--lanelet2", action="store_true", help="also write lanelet2.osm")
    conv.add_argument("--force", action="store_true", help="replace existing output files")
    conv.set_defaults(func=cmd_convert)

    plot = nsub.add_parser("plot", help="picture of the nominal (and extended) ODD")
    _add_net_args(plot)
    plot.add_argument(
        "--odd", type=Path, metavar="PROFILE", help="ODD profile (TOML): show O+ in yellow"
    )
    plot.add_argument("--out", type=Path, required=True, help="PNG file to write")
    plot.add_argument("--bbox", type=_bbox, metavar="x0,y0,x1,y1", help="view in net XY [m]")
    plot.add_argument("--force", action="store_true", help="replace an existing file")
    plot.set_defaults(func=cmd_plot)

    routes = sub.add_parser("routes", help="Phase I: the k best routes through the extended ODD")
    _add_scene_args(routes)
    routes.add_argument(
        "--from",
        dest="from_",
        required=True,
        metavar="LANE[:POS]",
        help="start lane and position [m] (default 0)",
    )
    routes.add_argument(
        "--to",
        metavar="LANE[:POS]",
        help="target (default: the profile's "
        "target distance past the first obstacle, straight ahead)",
    )
    routes.add_argument(
        "--obstacle",
        action="append",
        default=[],
        metavar="LANE:POS[:LENGTH]",
        help="a box whose front is at POS [m] on LANE, LENGTH m long (default 5)",
    )
    routes.add_argument("--k", type=int, help="number of routes (default: the profile's k)")
    routes.add_argument("--json", action="store_true", help="print a JSON object")
    routes.set_defaults(func=cmd_routes)

    plan = sub.add_parser(
        "plan", help="FindPathCandidates on a static map: candidate paths around obstacles"
    )
    _add_scene_args(plan, net_required=False)
    plan.add_argument(
        "--commonroad",
        type=Path,
        metavar="SCENARIO",
        help="plan for a CommonRoad scenario's planning problem instead of --net, --ego, "
        "--obstacle (needs the commonroad extra)",
    )
    plan.add_argument(
        "--ego",
        metavar="LANE:POS",
        help="the ego's lane and front bumper position [m] (SUMO's convention)",
    )
    plan.add_argument(
        "--obstacle",
        action="append",
        metavar="LANE:POS[:LENGTH[:WIDTH]]",
        help="a box whose front is at POS [m] on LANE, LENGTH m long (default 5), WIDTH m "
        "wide (default: the lane's width less 0.4 m, at most 2); repeatable",
    )
    plan.add_argument(
        "--target",
        metavar="LANE[:POS]",
        help="where the ego's front should end (default: --target-distance past the first "
        "obstacle's front, straight ahead)",
    )
    plan.add_argument(
        "--target-distance",
        type=float,
        metavar="M",
        help="default target distance past the first obstacle [m] (default: the profile's)",
    )
    plan.add_argument("--k", type=int, help="number of routes (default: the profile's k)")
    plan.add_argument("--seed", type=int, default=1, help="OMPL random seed, 1..2^32-1 (default 1)")
    plan.add_argument(
        "--vehicle-length",
        type=float,
        default=vd.LENGTH,
        metavar="M",
        help=f"ego length [m] (default {vd.LENGTH:g})",
    )
    plan.add_argument(
        "--vehicle-width",
        type=float,
        default=vd.WIDTH,
        metavar="M",
        help=f"ego width [m] (default {vd.WIDTH:g})",
    )
    plan.add_argument(
        "--min-turning-radius",
        type=float,
        default=vd.MIN_TURNING_RADIUS,
        metavar="M",
        help=f"ego minimum turning radius [m] (default {vd.MIN_TURNING_RADIUS:g})",
    )
    plan.add_argument(
        "--resolution",
        type=float,
        default=0.2,
        metavar="M",
        help="occupancy grid cell size [m] (default 0.2)",
    )
    plan.add_argument("--out", type=Path, required=True, help="candidates JSON to write")
    plan.add_argument("--png", type=Path, help="also draw the candidates into this PNG")
    plan.add_argument("--force", action="store_true", help="replace existing output files")
    plan.set_defaults(func=cmd_plan)
    _add_commonroad_parsers(sub)

    prep = nsub.add_parser(
        "prepare", help="add opposite-lane relations (netconvert --opposites.guess)"
    )
    prep.add_argument("net", type=Path, help="SUMO network")
    prep.add_argument("-o", "--output", type=Path, required=True, help="prepared .net.xml to write")
    prep.add_argument("--force", action="store_true", help="replace an existing file")
    prep.set_defaults(func=cmd_prepare)
    return parser


QUICK_EXIT_COMMANDS = frozenset({"run"})
"""Commands after which the console script ends at once (:func:`main`)."""


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dcpp-sumo`` console script; returns the exit code.

    Called without ``argv`` (the console script, ``python -m dcpp_sumo.cli``), the process
    ends here through :func:`os._exit` after a command that imported OMPL (OMPL's nanobind
    bindings report every OMPL object still alive at interpreter shutdown as a reference leak
    on stderr, and nanobind offers no Python switch to silence that) and after
    :data:`QUICK_EXIT_COMMANDS` (their run processes joined and their folders renamed:
    interpreter shutdown with numpy, shapely, pyproj and the validated net loaded added ~0.08 s
    to a run, issue 12). Every output file is written and closed by then; stdout, stderr and
    the log handlers are flushed first.
    """
    args = build_parser().parse_args(argv)
    code = _run(args)
    if argv is None and ("ompl" in sys.modules or args.command in QUICK_EXIT_COMMANDS):
        _exit_now(code)
    return code


def _exit_now(code: int) -> None:
    """Flush the output streams and the log handlers, then leave without interpreter shutdown."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(OSError, ValueError):  # a closed pipe or stream
            stream.flush()
    logging.shutdown()
    os._exit(code)


PLACE_ERRORS = (PermissionError, NotADirectoryError, IsADirectoryError)
PLACE_ERRNOS = frozenset({errno.EROFS, errno.ENAMETOOLONG, errno.ENOSPC, errno.EDQUOT, errno.ELOOP})
"""Errors of the place a command writes (or reads): one line and exit 2, not an internal error."""


def _run(args: argparse.Namespace) -> int:
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    logging.captureWarnings(True)  # library warnings (shapely, matplotlib) only with -v
    logging.getLogger("py.warnings").setLevel(logging.WARNING if args.verbose else logging.ERROR)
    try:
        return args.func(args)
    except InputError as exc:
        print(f"dcpp-sumo: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        if not isinstance(exc, PLACE_ERRORS) and exc.errno not in PLACE_ERRNOS:
            return _internal(args, exc)
        where = exc.filename if exc.filename is not None else "a file"
        print(f"dcpp-sumo: error: {where}: {(exc.strerror or str(exc)).lower()}", file=sys.stderr)
        return 2
    except DcppError as exc:
        print(f"dcpp-sumo: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("dcpp-sumo: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        return _internal(args, exc)


def _internal(args: argparse.Namespace, exc: Exception) -> int:
    if args.debug:
        raise exc
    print(
        f"dcpp-sumo: internal error: {type(exc).__name__}: {exc} (run with --debug for "
        "the traceback)",
        file=sys.stderr,
    )
    return 1


if __name__ == "__main__":
    sys.exit(main())
