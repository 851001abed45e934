"""The argument parser of ``dcpp-sumo``: one function per command or command group."""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path

from dcpp_sumo import __version__
from dcpp_sumo.cli import network_commands as net
from dcpp_sumo.cli import run_commands as runs
from dcpp_sumo.dcpp import vehicle_defaults as vd
from dcpp_sumo.study import strategies as registry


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
    _add_demo(sub)
    _add_run(sub)
    _add_console(sub)
    _add_sweep(sub)
    _add_report(sub)
    _add_operator(sub)
    _add_network(sub)
    _add_routes(sub)
    _add_plan(sub)
    _add_export(sub)
    return parser


def _bbox(text: str) -> tuple[float, float, float, float]:
    """``--bbox x0,y0,x1,y1`` [m] → the box, checked to be finite and not empty."""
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
    """NET, --additional and --off-road-width of the ``network`` actions."""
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


def _add_demo(sub) -> None:
    """The ``demo`` command."""
    demo = sub.add_parser(
        "demo",
        help="the bundled two_way_single scenario: network, candidates, the strategies in "
        "SUMO and their traffic-impact report",
    )
    demo.add_argument(
        "--out", type=Path, default=Path("runs/demo"), help="output folder (default runs/demo)"
    )
    demo.set_defaults(func=runs.cmd_demo)


def _add_run(sub) -> None:
    """The ``run`` command."""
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
    run.set_defaults(func=runs.cmd_run)


def _add_console(sub) -> None:
    """The ``console`` command."""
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
    console.set_defaults(func=runs.cmd_console)


def _add_sweep(sub) -> None:
    """The ``sweep`` command."""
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
    sweep.set_defaults(func=runs.cmd_sweep)


def _add_report(sub) -> None:
    """The ``report`` command."""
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
    report.set_defaults(func=runs.cmd_report)


def _add_operator(sub) -> None:
    """The ``operator fit`` command."""
    operator = sub.add_parser("operator", help="operator models: fit one to people's decisions")
    osub = operator.add_subparsers(dest="operator_command", required=True, metavar="ACTION")
    fit = osub.add_parser("fit", help="an [operator] table fitted to the human decisions of runs")
    fit.add_argument("runs", type=Path, nargs="+", metavar="RUN_DIR",
                     help="run folders, or folders of runs (a study's output)")  # fmt: skip
    fit.add_argument("--out", type=Path, required=True, help="the operator table to write (TOML)")
    fit.add_argument("--force", action="store_true", help="replace existing output files")
    fit.set_defaults(func=runs.cmd_operator_fit)


def _add_network(sub) -> None:
    """The ``network`` actions: info, convert, plot, prepare."""
    network = sub.add_parser(
        "network", help="SUMO network → segment map: info, convert, plot, prepare"
    )
    nsub = network.add_subparsers(dest="network_command", required=True, metavar="ACTION")

    info = nsub.add_parser("info", help="count segments by kind and attribute")
    _add_net_args(info)
    info.add_argument("--json", action="store_true", help="print a JSON object")
    info.set_defaults(func=net.cmd_info)

    conv = nsub.add_parser("convert", help="write segments.geojson (and a Lanelet2 .osm map)")
    _add_net_args(conv)
    conv.add_argument(
        "-o", "--output", type=Path, required=True, metavar="DIR", help="output folder"
    )
    conv.add_argument("--lanelet2", action="store_true", help="also write lanelet2.osm")
    conv.add_argument("--force", action="store_true", help="replace existing output files")
    conv.set_defaults(func=net.cmd_convert)

    plot = nsub.add_parser("plot", help="picture of the nominal (and extended) ODD")
    _add_net_args(plot)
    plot.add_argument(
        "--odd", type=Path, metavar="PROFILE", help="ODD profile (TOML): show O+ in yellow"
    )
    plot.add_argument("--out", type=Path, required=True, help="PNG file to write")
    plot.add_argument("--bbox", type=_bbox, metavar="x0,y0,x1,y1", help="view in net XY [m]")
    plot.add_argument("--force", action="store_true", help="replace an existing file")
    plot.set_defaults(func=net.cmd_plot)

    prep = nsub.add_parser(
        "prepare", help="add opposite-lane relations (netconvert --opposites.guess)"
    )
    prep.add_argument("net", type=Path, help="SUMO network")
    prep.add_argument("-o", "--output", type=Path, required=True, help="prepared .net.xml to write")
    prep.add_argument("--force", action="store_true", help="replace an existing file")
    prep.set_defaults(func=net.cmd_prepare)


def _add_routes(sub) -> None:
    """The ``routes`` command (Phase I)."""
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
    routes.set_defaults(func=net.cmd_routes)


def _add_plan(sub) -> None:
    """The ``plan`` command (FindPathCandidates)."""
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
    _add_plan_search(plan)
    plan.add_argument("--out", type=Path, required=True, help="candidates JSON to write")
    plan.add_argument("--png", type=Path, help="also draw the candidates into this PNG")
    plan.add_argument("--force", action="store_true", help="replace existing output files")
    plan.set_defaults(func=net.cmd_plan)


def _add_plan_search(plan: argparse.ArgumentParser) -> None:
    """The search of ``plan``: --seed, the ego's size and turning radius, the grid [m]."""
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


def _add_export(sub) -> None:
    """The ``export commonroad`` command (the optional CommonRoad extra)."""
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
    cr.set_defaults(func=runs.cmd_export_commonroad)
