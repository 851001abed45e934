"""The commands of the static map: ``network info|convert|plot|prepare``, ``routes`` (Phase I)
and ``plan`` (FindPathCandidates, also for a CommonRoad scenario)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dcpp_sumo.cli.scene import (
    inputs,
    lane_obstacles,
    load_map,
    obstacle_box,
    positive,
    prepare_profile,
    resolve,
    split_numbers,
    target_past_obstacle,
)
from dcpp_sumo.errors import InputError
from dcpp_sumo.terminal import modifications_text

MIN_RESOLUTION, MAX_RESOLUTION = 0.05, 1.0
"""Occupancy grid cell sizes ``plan --resolution`` accepts [m]."""
MAX_SEED = 2**32 - 1


def cmd_info(args: argparse.Namespace) -> int:
    from dcpp_sumo.network.export import network_info

    info = network_info(load_map(args))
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


def cmd_convert(args: argparse.Namespace) -> int:
    from dcpp_sumo.fileio import check_out_folder
    from dcpp_sumo.network.export import convert

    check_out_folder(args.output, "-o", whole=False)
    for path in convert(load_map(args), args.output, args.lanelet2, args.force):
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

    check_writable(args.out, args.force, inputs(args))
    segment_map = load_map(args)
    classes = odd_classes(segment_map, args.odd)
    title = f"{args.net.name}" + (
        f" — ODD profile {args.odd.stem}" if args.odd else " — nominal ODD"
    )
    print(plot_odd_map(segment_map, classes, args.out, bbox=args.bbox, title=title))
    return 0


def cmd_prepare(args: argparse.Namespace) -> int:
    from dcpp_sumo.fileio import check_writable
    from dcpp_sumo.network.prepare import prepare_net

    check_writable(args.output, args.force, inputs(args))
    print(prepare_net(args.net, args.output))
    return 0


def cmd_routes(args: argparse.Namespace) -> int:
    import time

    from dcpp_sumo.dcpp import drivable, odd, routing

    t0 = time.perf_counter()
    segment_map = load_map(args)
    profile = odd.load_profile(args.odd)
    timing: dict[str, float] = {}

    def lap(name: str, since: float) -> float:
        now = time.perf_counter()
        timing[name] = round((now - since) * 1000.0, 3)
        return now

    t1 = lap("load", t0)
    prepare_profile(segment_map, profile)
    tp = lap("prepare", t1)
    obstacles = lane_obstacles(segment_map, args.obstacle, with_width=False)
    overlay = drivable.update_map(segment_map, obstacles)
    t2 = lap("map_update", tp)
    area = drivable.calculate_drivable_area(segment_map, overlay, profile)
    t3 = lap("drivable_area", t2)
    start = resolve(segment_map, args.from_, "--from", 0.0)
    if args.to:
        target = resolve(segment_map, args.to, "--to", None)
    elif args.obstacle:
        target = target_past_obstacle(segment_map, args.obstacle[0], profile.target_distance)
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


def cmd_plan(args: argparse.Namespace) -> int:
    """FindPathCandidates on the static map: candidates JSON, a table, optionally a PNG."""
    import time

    from dcpp_sumo.dcpp import candidates, odd
    from dcpp_sumo.fileio import write_json

    vehicle = _plan_vehicle(args)
    _check_plan_args(args)
    t0 = time.perf_counter()
    start, users = None, ()
    if args.commonroad is not None:
        segment_map, obstacles, users, start, ego, target = _commonroad_request(args, vehicle)
    else:
        segment_map = load_map(args)
    profile = odd.load_profile(args.odd)
    t1 = time.perf_counter()
    prepare_profile(segment_map, profile)
    prepare_ms = (time.perf_counter() - t1) * 1000.0
    load_ms = (t1 - t0) * 1000.0
    if args.commonroad is None:
        ego, obstacles, target = _plan_request(args, segment_map, profile)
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
        road_users=users,
    )
    result = candidates.with_preparation(result, load_ms, prepare_ms)
    write_json(args.out, candidates.to_json(result))
    plot_ms = _plot_plan(args, segment_map, profile, result, ego, target)
    _print_plan(args, result, ego, target, load_ms, plot_ms)
    return 0


def _plan_vehicle(args: argparse.Namespace):
    """The ego of ``plan``: --vehicle-length, --vehicle-width, --min-turning-radius [m]."""
    from dcpp_sumo.dcpp import planning

    return planning.Vehicle(
        positive("--vehicle-length", args.vehicle_length),
        positive("--vehicle-width", args.vehicle_width),
        positive("--min-turning-radius", args.min_turning_radius),
    )


def _check_plan_args(args: argparse.Namespace) -> None:
    """The options of ``plan`` checked before any file is read; the outputs writable."""
    from dcpp_sumo.fileio import check_writable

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
        positive("--target-distance", args.target_distance)
    if args.png is not None and args.png.resolve() == args.out.resolve():
        raise InputError(f"--png {args.png}: the same file as --out")
    _check_plan_source(args)
    if args.commonroad is None and not split_numbers(args.ego, 1)[1]:
        raise InputError(f"--ego {args.ego!r}: expected LANE:POS (the front bumper)")
    for spec in args.obstacle or ():  # malformed specs fail before the net is read
        obstacle_box(spec)
    check_writable(args.out, args.force, inputs(args))
    if args.png is not None:
        check_writable(args.png, args.force, inputs(args))


def _plan_request(args: argparse.Namespace, segment_map, profile):
    """(ego, obstacles, target) of --ego, --obstacle and --target (or --target-distance)."""
    ego = resolve(segment_map, args.ego, "--ego", None)
    obstacles = lane_obstacles(segment_map, args.obstacle, with_width=True)
    if args.target:
        target = resolve(segment_map, args.target, "--target", None)
    else:
        distance = args.target_distance or profile.target_distance
        target = target_past_obstacle(segment_map, args.obstacle[0], distance)
    return ego, obstacles, target


def _plot_plan(args: argparse.Namespace, segment_map, profile, result, ego, target) -> float:
    """Draw the candidates into --png when given; the time that took [ms]."""
    import time

    t1 = time.perf_counter()
    if args.png is not None:
        from dcpp_sumo.dcpp import odd
        from dcpp_sumo.report.plotting import plot_candidates

        scene_file = args.commonroad or args.net
        title = (
            f"{scene_file.parent.name}/{scene_file.name} — {profile.name}: "
            f"ego {ego.segment}:{ego.pos:g} → {target.segment}:{target.pos:g}"
        )
        plot_candidates(
            segment_map, odd.classify(segment_map, profile), result, args.png, title=title
        )
    return (time.perf_counter() - t1) * 1000.0


def _print_plan(args: argparse.Namespace, result, ego, target, load_ms, plot_ms) -> None:
    """The candidates table, the timing [ms] and the files written."""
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
        f"timing: load {load_ms:.0f} ms, prepare {t['prepare']:.0f} ms, "
        f"map update {t['map_update']:.0f} ms, phase I {t['phase1']:.0f} ms, "
        f"phase II {t['phase2']:.0f} ms, total {t['total']:.0f} ms"
        + (f", picture {plot_ms:.0f} ms" if args.png is not None else "")
    )
    print(args.out)
    if args.png is not None:
        print(args.png)


# --- CommonRoad (the optional extra): plan --commonroad ------------------------------------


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
    return r.segment_map, list(r.obstacles), r.road_users, r.start, r.ego, r.target
