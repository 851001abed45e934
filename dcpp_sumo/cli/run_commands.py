"""The commands of simulations and their results: ``demo``, ``run``, ``console``, ``sweep``,
``report``, ``operator fit`` and ``export commonroad``."""

from __future__ import annotations

import argparse
import functools
import sys
from pathlib import Path

from dcpp_sumo.errors import InputError
from dcpp_sumo.terminal import RunProgress, paired_table, rows_table


def cmd_demo(args: argparse.Namespace) -> int:
    from dcpp_sumo.demo import run_demo
    from dcpp_sumo.fileio import check_out_folder

    check_out_folder(args.out, "--out")
    return run_demo(args.out)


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


def cmd_export_commonroad(args: argparse.Namespace) -> int:
    from dcpp_sumo.commonroad.commands import export

    written = export(args.source, args.out, args.net, args.additional, args.force)
    for w in written:
        driven = w.meta["driven_rank"]
        print(f"{w.scenario}: {len(w.meta['candidates'])} candidate(s)"
              + (f", driven: {driven}" if driven else ""))  # fmt: skip
    print(f"{len(written)} scenario(s) in {args.out}")
    return 0
